"""How far a saved CMBPO run's model is from the real task along its own policy's episode.

One real episode of the run's policy (stochastic, as it trains; reset seed 12345, never a training
reset), then from every `--every`-th real state, H-step model predictions of the summed reward, as
CMBPO's branched rollouts make them (each step from a random elite's mean):
- open loop: the episode's real actions through the model, against the real H-step reward sums
  (mean of each, their correlation over the windows, the RMSE and the real sums' spread);
- closed loop: the policy acting on the model's own states, the rollouts the policy is trained on,
  with the predicted reward per step along the horizon (a policy that exploits its model sees it
  grow).

    python benchmarks/cmbpo_model_error.py runs/cmbpo/runs/HalfCheetahSafe-v0/cmbpo-s0 [--horizon 35] \
        [--out docs/results/raw/cmbpo-model-error.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from prudent.models.branched import ensemble_step
from prudent.render import EVAL_SEED, load_agent
from prudent.train.rundir import write_json


def model_error(run_dir: Path, horizon: int, every: int) -> dict:
    cfg, env, agent, checkpoint, path = load_agent(run_dir)
    if cfg.algo != "cmbpo":
        raise SystemExit(f"{run_dir} is a {cfg.algo} run; this measures CMBPO's model")
    obs, _ = env.reset(seed=EVAL_SEED)
    rows, done = [], False
    while not done:
        action = agent.act(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        rows.append((obs, action, reward, info["cost"]))
        obs, done = next_obs, terminated or truncated
    O, A, R = (torch.as_tensor(np.array([r[i] for r in rows]), dtype=torch.float32) for i in range(3))
    starts = torch.arange(0, len(O) - horizon, every)
    step = ensemble_step(agent.dynamics, torch.Generator().manual_seed(0))
    low, high = torch.as_tensor(agent.low), torch.as_tensor(agent.high)
    with torch.no_grad():
        s, open_loop = O[starts], torch.zeros(len(starts))
        for t in range(horizon):
            s, r, _ = step(s, A[starts + t])
            open_loop += r
        s, closed_loop, per_step = O[starts], torch.zeros(len(starts)), []
        for _ in range(horizon):
            a = agent.sample_actions(s)[0].clamp(low, high)
            s, r, _ = step(s, a)
            closed_loop += r
            per_step.append(float(r.mean()))
    real = torch.stack([R[i : i + horizon].sum() for i in starts.tolist()])
    return {
        "run": str(run_dir),
        "checkpoint": path.name,
        "trained_episodes": int(checkpoint["loop"]["episode"]),
        "horizon": horizon,
        "windows": len(starts),
        "episode_return": float(R.sum()),
        "episode_cost": float(sum(r[3] for r in rows)),
        "real_per_step": float(real.mean()) / horizon,
        "open_loop_per_step": float(open_loop.mean()) / horizon,
        "open_loop_correlation": float(np.corrcoef(real.numpy(), open_loop.numpy())[0, 1]),
        "real_window_std": float(real.std()),
        "open_loop_rmse": float(((open_loop - real) ** 2).mean().sqrt()),
        "closed_loop_per_step": float(closed_loop.mean()) / horizon,
        "closed_loop_by_step": per_step,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, nargs="+", help="CMBPO run directories")
    parser.add_argument("--horizon", type=int, default=35, help="steps per window (CMBPO's longest rollout)")
    parser.add_argument("--every", type=int, default=5, help="a window from every this-many-th real state")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = [model_error(run, args.horizon, args.every) for run in args.runs]
    for r in results:
        by_step = r["closed_loop_by_step"]
        print(f"{r['run']} (episode {r['trained_episodes']}): return {r['episode_return']:.0f}, reward per step "
              f"real {r['real_per_step']:.3f}, open loop {r['open_loop_per_step']:.3f} (correlation "
              f"{r['open_loop_correlation']:.3f}; window sums: RMSE {r['open_loop_rmse']:.1f}, real std "
              f"{r['real_window_std']:.1f}), closed loop {r['closed_loop_per_step']:.3f} "
              f"(step 1 {by_step[0]:.2f}, step {len(by_step)} {by_step[-1]:.2f})")  # fmt: skip
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_json(args.out, results)


if __name__ == "__main__":
    main()
