"""Why Eq. 12's real fraction sits at its floor: the uncertainty CMBPO's rollouts meet, three ways.

For each saved CMBPO run, its current model and policy from `--starts` archive states drawn
uniformly (as the calibration draws them), the per-step uncertainty D^E_KL (Eq. 11):
- uncut: the first h_0 steps of every rollout, nothing cut (how KL_0, and so d_m and d_H, were
  calibrated after the first fit);
- queried: the rollouts as training makes them, cut by Eq. 13 at d_H, every step the model was
  asked for (the estimate Eq. 12 now reads, as the authors' code averages it);
- kept: the same rollouts' kept steps alone (the estimate Eq. 12 read before).
Then the real fraction each would give, by Eq. 12 and by the authors' kl_ratio rule.

    python benchmarks/cmbpo_uncertainty.py runs/cmbpo/runs/HalfCheetahSafe-v0/cmbpo-s0 [RUN ...] \
        [--out docs/results/raw/cmbpo-uncertainty.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from prudent.agents.cmbpo import kl_ratio_fraction, real_fraction
from prudent.render import load_agent
from prudent.train.rundir import write_json


def uncertainty(run_dir: Path, starts: int, seed: int) -> dict:
    cfg, _env, agent, checkpoint, _ = load_agent(run_dir)
    if cfg.algo != "cmbpo" or not agent.limits:
        raise SystemExit(f"{run_dir}: not a CMBPO run past its first model fit")
    agent.generator.manual_seed(seed)
    start = agent.uniform_starts(starts)
    uncut = agent.rollout(start, step_limit=agent.cfg.initial_horizon)
    cut = agent.rollout(start)
    steps = uncut.kl[uncut.queried]
    means = {"uncut": uncut.mean_kl(), "queried": cut.mean_kl(), "kept": float(cut.kl[cut.valid].mean())}
    alpha0, floor = agent.cfg.alpha0, agent.cfg.min_real / agent.cfg.batch_size
    return {
        "run": str(run_dir),
        "episodes": int(checkpoint["loop"]["episode"]),
        "limits": agent.limits,
        "mean_kl": means,
        "uncut_quantiles": {q: float(steps.quantile(q)) for q in (0.5, 0.9, 0.99)} | {"max": float(steps.max())},
        "rollout_length": float(cut.lengths.float().mean()),
        "alpha_eq12": {k: real_fraction(v, agent.limits["kl_model_limit"], floor) for k, v in means.items()},
        "alpha_kl_ratio": {k: kl_ratio_fraction(v, agent.limits["kl0"], alpha0, floor) for k, v in means.items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--starts", type=int, default=5000, help="start states (the calibration's count)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = []
    for run in args.runs:
        row = uncertainty(run, args.starts, args.seed)
        rows.append(row)
        m, a, r = row["mean_kl"], row["alpha_eq12"], row["alpha_kl_ratio"]
        limits = row["limits"]
        print(f"{run} ({row['episodes']} episodes): KL_0 {limits['kl0']:.2f}, d_m {limits['kl_model_limit']:.2f}")
        for k in m:
            print(f"  {k:8s} mean KL {m[k]:7.3f}  alpha: Eq. 12 {a[k]:.3f}, kl_ratio {r[k]:.3f}")
        print(f"  uncut per-step KL quantiles {row['uncut_quantiles']}; rollout length {row['rollout_length']:.1f}")
    if args.out:
        write_json(args.out, rows)


if __name__ == "__main__":
    main()
