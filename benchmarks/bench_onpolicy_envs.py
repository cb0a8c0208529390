"""Environment steps per second of an on-policy agent's training (acting, stepping and its updates
included) with 1, 4 and 8 vectorised environments, measured in one run.

    python benchmarks/bench_onpolicy_envs.py [--algo ppo-lag] [--env HalfCheetahVelocity-v0] [--episodes 8]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from prudent.planning.precision import cpu_info
from prudent.train.loop import resolve_config, train


def steps_per_second(algo: str, env_id: str, num_envs: int, episodes: int, threads: int) -> float:
    overrides = [f"agent.num_envs={num_envs}", f"episodes={episodes}", f"agent.threads={threads}", "tensorboard=false"]
    cfg, agent = resolve_config(algo, env_id, overrides=overrides)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        summary = train(Path(tmp) / "run", cfg, agent, progress=False)
        return summary["env_steps"] / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="ppo-lag")
    parser.add_argument("--env", default="HalfCheetahVelocity-v0")
    parser.add_argument("--episodes", type=int, default=8, help="finished episodes per measurement")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    rows = []
    for n in (1, 4, 8):
        rate = steps_per_second(args.algo, args.env, n, max(args.episodes, n), args.threads)
        rows.append({"num_envs": n, "env_steps_per_s": rate})
        print(f"{args.algo} on {args.env}, {n} env(s): {rate:8.0f} env steps/s", flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            json.dumps({"cpu": cpu_info(), "algo": args.algo, "env": args.env, "threads": args.threads, "rows": rows})
        )


if __name__ == "__main__":
    main()
