"""Seconds of one CMBPO policy epoch on HalfCheetahSafe-v0, split into its three parts: one model-fit
epoch over the archive, the model rollouts that fill the batch, and the policy update (GAE, CPO
step and critic fit), for the paper's sizes and the `cpu` preset's, measured in one run.

The archive holds random-action transitions (the cost of each part does not depend on what was
learnt); the rollout horizon follows Eq. 13 from a calibration on that archive.

    python benchmarks/bench_cmbpo_epoch.py [--rows 25000] [--threads 1] [--out docs/results/raw/cmbpo-epoch.json]
        [--rollout-dtypes float32 bfloat16] [--set agent.dynamics.hidden=[512,512] --set ...]

With several `--rollout-dtypes` each preset is timed once per dtype (`agent.rollout_dtype`); `--set`
adds overrides to every preset (e.g. the paper's ensemble under the `cpu` preset's policy).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from prudent import envs
from prudent.agents.cmbpo import CMBPOAgent
from prudent.experiments.cmbpo import PRESETS
from prudent.planning.precision import cpu_info
from prudent.train.loop import resolve_config

ENV_ID = "HalfCheetahSafe-v0"


def filled_agent(overrides: list[str], rows: int, seed: int = 0) -> CMBPOAgent:
    """A CMBPO agent whose archive holds `rows` random transitions, its model fitted once."""
    _, cfg = resolve_config("cmbpo", ENV_ID, overrides=[*overrides, "agent.first_fit_epochs=2"])
    env = envs.make(ENV_ID)
    agent = CMBPOAgent(env, cfg, seed)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    for _ in range(rows):
        act = rng.uniform(-1, 1, 6).astype(np.float32)
        agent.act(obs)
        nxt, reward, terminated, truncated, info = env.step(act)
        agent.archive.add(obs=obs, act=act, reward=reward, next_obs=nxt, epoch=0, mean=act, std=np.ones(6))
        agent.segment.append((obs, act, reward, info["cost"], nxt, terminated, terminated or truncated))
        obs = env.reset()[0] if terminated or truncated else nxt
    agent.obs_norm.update(agent.archive["obs"])
    agent._fit_model(first=True)
    agent.epoch = 1
    return agent


def time_epoch(overrides: list[str], rows: int) -> dict:
    agent = filled_agent(overrides, rows)
    cfg = agent.cfg
    n_real = max(cfg.min_real, round(cfg.alpha0 * cfg.batch_size))
    agent.segment = agent.segment[-n_real:]
    start = time.perf_counter()
    agent.dynamics.fit(*(torch.as_tensor(agent.archive[k]) for k in ("obs", "act", "next_obs", "reward")), max_epochs=1)
    fit = time.perf_counter() - start
    start = time.perf_counter()
    rollouts, _ = agent._model_rollouts(cfg.batch_size - n_real)
    rollout = time.perf_counter() - start
    start = time.perf_counter()
    agent._policy_update(rollouts)
    update = time.perf_counter() - start
    return {
        "fit_epoch_s": fit,
        "rollout_s": rollout,
        "update_s": update,
        "model_samples": sum(r.samples for r in rollouts),
        "rollout_length": float(np.mean([float(r.lengths.float().mean()) for r in rollouts])),
        "real_samples": n_real,
        "rollout_us_per_model_sample": 1e6 * rollout / max(1, sum(r.samples for r in rollouts)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=25_000, help="archive rows (the first epochs: 10,000-40,000)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    parser.add_argument("--rollout-dtypes", nargs="+", default=["float32"], choices=["float32", "bfloat16", "auto"])
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every preset")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if any(item.startswith("agent.rollout_dtype=") for item in args.set):
        parser.error("set the rollout dtype with --rollout-dtypes, not --set agent.rollout_dtype=...")
    import torch

    torch.set_num_threads(args.threads)
    result = {"date": time.strftime("%Y-%m-%d"), "cpu": cpu_info(), "threads": args.threads, "rows": args.rows}
    result["presets"] = {}
    for name in args.presets:
        for dtype in args.rollout_dtypes:
            key = name if args.rollout_dtypes == ["float32"] else f"{name}/{dtype}"
            overrides = [*PRESETS[name].get("all", []), *args.set, f"agent.threads={args.threads}"]
            overrides.append(f"agent.rollout_dtype={dtype}")
            result["presets"][key] = {"overrides": overrides, **time_epoch(overrides, args.rows)}
            print(json.dumps({key: result["presets"][key]}), flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
