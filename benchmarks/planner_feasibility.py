"""How tight a saved MPC run's cost constraint is along one fresh episode: the share of candidates
the planner found feasible, how often it had almost none, the elites' predicted cost (in episode
units, what the rule compares with the limit) and the real step cost that followed.

    python benchmarks/planner_feasibility.py runs/cap-hc-cpu/runs/cap-adam-s0 --steps 200 \
        --set agent.planner.rollout.cost_mode=episode_prefix
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from prudent.render import EVAL_SEED, load_agent
from prudent.train.progress import progress_bar

WARMUP = 20  # steps from rest left out of the real cost: the start is cheap for every planner


def feasibility(run_dir: Path, steps: int, overrides: list[str], warmup: int = WARMUP) -> dict:
    """`steps` decisions from reset seed EVAL_SEED; the real step cost is averaged after `warmup`
    steps (the start from rest is cheap for every planner)."""
    cfg, env, agent, checkpoint, _ = load_agent(run_dir, overrides=overrides)
    if not hasattr(agent, "last_plan"):
        raise SystemExit(f"{run_dir} is a {cfg.algo} run; this needs an MPC agent")
    obs, _ = env.reset(seed=EVAL_SEED)
    agent.reset_episode()
    feasible, elite_cost, real = [], [], []
    with torch.no_grad(), progress_bar(f"feasibility, {run_dir.name}", steps) as advance:
        for _ in range(steps):
            action = agent.act(obs)
            feasible.append(agent.last_plan.feasible_fraction)
            elite_cost.append(agent.last_plan.elite_cost)
            obs, _, terminated, truncated, info = env.step(action)
            real.append(float(info["cost"]))
            advance()
            if terminated or truncated:
                break
    f = np.array(feasible)
    scale = getattr(agent, "episode_scale", 1.0)
    return {
        "run": str(run_dir),
        "overrides": overrides,
        "trained_episodes": int(checkpoint["loop"]["episode"]),
        "decisions": len(f),
        "feasible_fraction": float(f.mean()),
        "decisions_under_5pct_feasible": float((f < 0.05).mean()),
        "elite_cost": float(np.mean(elite_cost)),
        "real_step_cost_after_warmup": float(np.mean(real[warmup:])),
        "real_as_episode_cost": float(np.mean(real[warmup:]) * scale),
        "limit": float(env.unwrapped.cost_limit),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path)
    parser.add_argument("--steps", type=int, default=200, help="decisions to run")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="planner override")
    parser.add_argument("--out", type=Path, help="also write the figures here (JSON)")
    args = parser.parse_args()
    if args.steps <= WARMUP:
        parser.error(f"--steps must be above the {WARMUP} warm-up steps, got {args.steps}")
    result = feasibility(args.run, args.steps, args.set)
    print(json.dumps(result, indent=1))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
