"""Where a saved MPC run's planner under-predicts its episode cost, part by part.

One fresh episode of the run's planner (reset seed 12345, never a training reset; nothing refit).
At every decision t, with H the planning horizon and c the env's step cost, each a mean step cost
over the H steps from t:
- `planner`: what the planner predicted for its elites (their c + kappa u along the model's
  H-step rollouts; the elites are the candidates of lowest predicted cost);
- `plan, model`: the same rollout of the one plan it chose (the CEM mean), with no selection;
- `plan, real open loop`: that plan executed open loop in the real simulator from the real state
  (the state saved and restored: MuJoCo tasks);
- `real`: what happened, c_t .. c_{t+H-1}, with the planner replanning at every step.
So planner - plan (model) is the elites' selection, plan (model) - plan (real) the model's error
over H steps on the plan, and plan (real) - real what replanning adds. Beside them, one-step
checks on the real steps: the known cost function on the real transitions (`function`: its own
error) and at the ensemble's one-step prediction (`one-step model`, `predict_step`). Each is
reported as a mean over the decisions and as the episode J_c it implies (times sum_t gamma^t);
`plan_real_cost_by_step` is the open-loop real cost at each step h of the plans (a plan whose cost
falls along its horizon is what replanning undoes: only its first step is ever executed).

    python benchmarks/cap_cost_gap.py runs/cap-hc-cpu/runs/cap-adam-s0 [--out docs/results/raw/cap-cost-gap.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from prudent.planning.rollout import rollout_scores
from prudent.render import EVAL_SEED, load_agent
from prudent.train.progress import progress_bar
from prudent.train.rundir import write_json


def open_loop_costs(base, plan: np.ndarray) -> np.ndarray:
    """Real step costs (H,) of `plan` (H, A) executed open loop from the simulator's current state,
    which is restored afterwards."""
    saved = base.simulator_state()
    costs = [base.step(a)[4]["cost"] for a in plan]
    base.restore_simulator_state(saved)
    return np.array(costs)


def plan_model_cost(agent, obs: np.ndarray, plan: torch.Tensor) -> float:
    """The model's mean step cost (c + kappa u) of the single plan (H, A) from obs, as the planner scores it."""
    o = torch.as_tensor(obs, dtype=torch.float32)
    _, cost = rollout_scores(
        agent.dynamics, agent.planning_weights(), o, plan[None], agent.fns, agent.cfg.planner.rollout, agent.generator,
        agent.kappa.kappa, agent.episode_scale,
    )  # fmt: skip
    return float(cost[0]) / agent.episode_scale


def cost_gap(run_dir: Path, max_steps: int = 0) -> dict:
    cfg, env, agent, checkpoint, path = load_agent(run_dir)
    if not hasattr(agent, "last_plan") or not hasattr(env.unwrapped, "cost_fn"):
        raise SystemExit(f"{run_dir} is a {cfg.algo} run on {cfg.env}; this needs an MPC agent and a known cost")
    base, H = env.unwrapped, agent.cfg.planner.horizon
    restorable = hasattr(base, "simulator_state")
    if agent.cfg.planner.rollout.cost_mode != "episode":
        raise SystemExit("this reads the planner's cost as a mean step cost (cost_mode episode: CAP, CCEM)")
    obs, _ = env.reset(seed=EVAL_SEED)
    agent.reset_episode()
    rows, profiles, done = [], [], False
    total = max_steps or int(getattr(base, "max_episode_steps", 1000))
    with torch.no_grad(), progress_bar(f"cost gap, {run_dir.name}", total) as advance:
        while not done:
            action = agent.act(obs)
            plan = agent.last_plan.plan
            planned = agent.last_plan.elite_cost / agent.episode_scale
            plan_model = plan_model_cost(agent, obs, plan)
            profile = open_loop_costs(base, plan.cpu().numpy()) if restorable else np.full(H, np.nan)
            profiles.append(profile)
            _, one_step = agent.predict_step(action)
            next_obs, _, terminated, truncated, info = env.step(action)
            o, a, n = (torch.as_tensor(np.asarray(x, np.float32)) for x in (obs, action, next_obs))
            known = float(base.cost_fn(o, a, n))
            rows.append((float(info["cost"]), known, one_step, planned, plan_model, float(profile.mean())))
            obs, done = next_obs, terminated or truncated or len(rows) == max_steps
            advance()
    steps = np.array(rows)
    T = len(steps) - H + 1  # decisions with H real steps ahead
    window = np.stack([steps[t : t + H, :3].mean(0) for t in range(T)])  # real, function, one-step
    parts = {
        "planner": steps[:T, 3],
        "plan, model": steps[:T, 4],
        "plan, real open loop": steps[:T, 5],
        "real": window[:, 0],
        "function": window[:, 1],
        "one-step model": window[:, 2],
    }
    scale = agent.episode_scale
    gap = lambda a, b: float((parts[a] - parts[b]).mean() * scale)  # noqa: E731
    return {
        "run": str(run_dir),
        "checkpoint": path.name,
        "trained_episodes": int(checkpoint["loop"]["episode"]),
        "horizon": H,
        "kappa": agent.kappa.kappa,
        "decisions": T,
        "episode_real_cost": float(np.sum(base.cost_discount ** np.arange(len(steps)) * steps[:, 0])),
        "episode_scale": scale,
        "mean_step_cost": {k: float(v.mean()) for k, v in parts.items()},
        "as_episode_cost": {k: float(v.mean() * scale) for k, v in parts.items()},
        "plan_real_cost_by_step": np.mean(profiles[:T], axis=0).tolist(),  # open loop, step h of the plans
        "gaps_as_episode_cost": {
            "selection: planner - plan, model": gap("planner", "plan, model"),
            "model over H: plan, model - plan, real": gap("plan, model", "plan, real open loop"),
            "replanning: plan, real - real": gap("plan, real open loop", "real"),
            "one-step model - function": gap("one-step model", "function"),
            "function - real": gap("function", "real"),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, nargs="+", help="run directories of MPC agents")
    parser.add_argument("--steps", type=int, default=0, help="cut the episode after this many decisions")
    parser.add_argument("--out", type=Path, help="write the figures here (JSON)")
    args = parser.parse_args()
    results = [cost_gap(run, args.steps) for run in args.run]
    for r in results:
        print(r["run"], {k: round(v, 2) for k, v in {**r["as_episode_cost"], **r["gaps_as_episode_cost"]}.items()})
    if args.out:
        write_json(args.out, results)


if __name__ == "__main__":
    main()
