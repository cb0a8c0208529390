"""Plan quality against planning work: each planner option of the one CEM core on fixed trained
models, in real episodes.

For each task, a model is trained once with the paper's planner (`prudent train`, kept under
OUT/models/TASK; a later call reuses it) and then frozen: every option plans with the same saved
ensemble, on the same episode seeds, and nothing is refit. Per option the benchmark reports the
seconds and model GFLOP per decision (candidates scored x horizon x ensemble rows x the members'
multiply-adds), and the episodes' return, cost and violations, with their ratios to the paper's
planner. The CPU model and its vector extensions are recorded beside the figures.

Tasks: `cap` (CAP, the `cpu` preset of `prudent reproduce cap-halfcheetah`, on
HalfCheetahVelocity-v0) and `rce` (RCE, the `cpu` preset of `prudent reproduce rce-goal`, on
PointGoal1-v0). The reference planner is the preset's (`--planner preset`) or planner-bench's
size A (`--planner A`: 512 samples x 4 particles a member, horizon 7, 5 iterations, the size timed
against OmniSafe; the `cap` task's network is that size's), size B (`--planner B`: the CAP paper's
planner, A with 500 samples and horizon 30) or, for `rce`, size D (`--planner D`:
the paper's RCE planner, 500 samples, 8 iterations, horizon 8, every iteration run, on the
preset's network). `--model RUN_DIR` plans with an existing run of the task's algorithm,
environment and preset instead of training one (e.g. a finished run of `prudent reproduce
rce-goal`). Options modify it: `paper` (the reference itself, plain CEM, every iteration),
`warm-2` and `warm-4` (2 or 4 iterations after a warm start), `icem` (coloured noise beta 2, 30%
of the elites kept and shifted, the population shrinking by 1.25 per iteration), `icem-white`
(the same with white noise), `icem-white-warm-4`, `icem-white-decay-2`, `icem-warm-4`,
`icem-decay-2` and `icem-half` (icem or icem-white with 4 iterations after a warm start, the
population halving per iteration, or half the samples), `half-samples` (half the samples),
`converged` (stop once the elite variance is under 0.01), `crn` (every candidate meets the same
sampled particle noise: common random numbers), `crn-1` (crn with one sampled particle a member),
`mean-1` (one particle a member, its mean: no sampled noise), `icem-half-crn-1`,
`icem-half-crn-2` and `icem-half-mean-1` (icem-half with crn-1, crn with two particles a member,
or mean-1), `icem-half-crn-4` (icem-half with crn at four particles a member),
`icem-half-warm-3-crn-2` (icem-half-crn-2 with 3 iterations after a warm start), `icem-crn-1` and
`icem-crn-2` (icem with crn at one or two particles a member), `fast` (mean-1 and warm-2).
An option name may end in suffixes, each after a `+`: `+bf16` or `+f32`, the option with the
planner's matmuls in bfloat16 or float32 (otherwise the preset's `auto`, or what
`--set agent.planner.dtype=...` gives every run); `+recheck` rescores the plan (and, if it is
infeasible there, the last elites) once more in float32 before acting, and `+recheck-N` does so
averaging N fresh particle sets where the scoring samples (`agent.planner.float32_recheck`,
`agent.planner.recheck_draws`); `+recheck-N-zK` judges each candidate there by its mean cost plus K
standard errors of the N (`agent.planner.recheck_z`); `+bf16-recheck` is `+bf16+recheck`.
`--train-only` trains (or resumes) the models and stops, so that a later call can plan with one
under other settings (`--model OUT/models/TASK`).
`--steps N` cuts every evaluation episode after N decisions (the same cut for every option; the
planner still plans for the whole episode's cost).

`--fixed-states` measures the plans instead of the episodes, paired and without the episodes'
spread: the reference planner runs `--seeds` episodes (cut at `--steps`), and every option then
plans along those same states in order (its own warm start carried from state to state); each plan
(H, A) is scored by the reference's own objective under the frozen model (its return, and its cost
against the threshold, averaged over `--replicas` particle sets drawn the same for every option at
a state). Beside the mean planned return, which counts infeasible plans too, the table gives the
states whose feasibility an option loses and gains against the reference and its return at the
states where both plans are feasible. The reference planned again from a second planner seed
(`paper, seed 1`) shows how far two plans of equal quality differ. `--seeded-states` drives the
reference's episodes from planner seed 0, so that its plans along them are the `paper` row itself
(the reference plans twice, not three times; the states differ from a run without it). Its `paper`
row is then the driver's own plans, each warm-started from the plan whose first action the episode
took, where every other row (the rerun too) carries its own warm start. `--driver OPTION` drives
the episodes with that option from planner seed 2 instead, so that the reference plans along them
as every other row does (a cheaper driver, e.g. `paper+bf16`, costs less than a third planning of
the reference). `--rerun-seeds 1,3,4` reruns the reference from several planner seeds (a row each):
a planner seed draws the same random numbers at the same decision in every study, so one rerun is
one fixed pair of noise streams against the reference's. `--rerun-options` reruns every option
from those seeds too (rows `OPTION, seed k`), so that the rule `seed-mean` can compare the
option's plans averaged over its seeds with the reference's averaged over its own.

    python benchmarks/bench_plan_quality.py [--tasks cap,rce] [--seeds 3] [--train-episodes 10]
        [--planner preset|A|B|D] [--model RUN_DIR] [--steps N] [--eval-seed S] [--out runs/plan-quality]
        [--json docs/results/raw/plan-quality.json]
        [--fixed-states [--replicas 32] [--seeded-states | --driver O] [--rerun-seeds 1] [--rerun-options]]
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch

from prudent import envs
from prudent.agents import algo_spec
from prudent.errors import ConfigError
from prudent.experiments import cap_halfcheetah, rce_goal
from prudent.planning.precision import cpu_info
from prudent.planning.rollout import rollout_scores
from prudent.seeding import derive_seed
from prudent.train.loop import load_run_config, resolve_config, train
from prudent.train.progress import progress_bar
from prudent.train.rundir import CHECKPOINTS, has_checkpoint, load_checkpoint

TASKS: dict[str, tuple[str, str, list[str]]] = {  # task: (algorithm, env, training overrides)
    "cap": ("cap", "HalfCheetahVelocity-v0", cap_halfcheetah.PRESETS["cpu"]),
    "rce": ("rce", "PointGoal1-v0", [*rce_goal.PRESETS["cpu"]["all"], *rce_goal.PRESETS["cpu"]["rce"]]),
}
ICEM_OVERRIDES = [  # iCEM's published defaults
    "agent.planner.noise_beta=2.0",
    "agent.planner.keep_elites=0.3",
    "agent.planner.population_decay=1.25",
    "agent.planner.shift_elites=true",
]
ICEM_WHITE = ICEM_OVERRIDES[1:]  # iCEM's elite keeping and shrinking population, white noise: isolates the noise
ICEM_HALF = [*ICEM_OVERRIDES, "agent.planner.samples=250"]  # iCEM with half the samples


def crn(particles: int) -> list[str]:
    """Common random numbers: every candidate meets the same `particles` sampled draws a member."""
    return ["agent.planner.rollout.common_noise=true", f"agent.planner.rollout.particles={particles}"]


MEAN_1 = ["agent.planner.rollout.particles=1", "agent.planner.rollout.noise=false"]  # each member's mean
OPTIONS: dict[str, list[str]] = {
    "paper": [],
    "warm-2": ["agent.planner.warm_iterations=2"],
    "icem": ICEM_OVERRIDES,
    "icem-white": ICEM_WHITE,
    "converged": ["agent.planner.epsilon=0.01"],
    "warm-4": ["agent.planner.warm_iterations=4"],
    "icem-white-warm-4": [*ICEM_WHITE, "agent.planner.warm_iterations=4"],
    "icem-white-decay-2": [*ICEM_WHITE, "agent.planner.population_decay=2.0"],  # the population halving
    "icem-warm-4": [*ICEM_OVERRIDES, "agent.planner.warm_iterations=4"],
    "icem-decay-2": [*ICEM_OVERRIDES, "agent.planner.population_decay=2.0"],
    "icem-half": ICEM_HALF,
    "half-samples": ["agent.planner.samples=250"],
    "crn": ["agent.planner.rollout.common_noise=true"],  # the same particle draws for every candidate
    "crn-1": crn(1),  # and one a member
    "mean-1": MEAN_1,
    "icem-half-crn-1": [*ICEM_HALF, *crn(1)],
    "icem-half-crn-2": [*ICEM_HALF, *crn(2)],
    "icem-crn-1": [*ICEM_OVERRIDES, *crn(1)],
    "icem-crn-2": [*ICEM_OVERRIDES, *crn(2)],
    "icem-half-crn-4": [*ICEM_HALF, *crn(4)],
    "icem-half-warm-3-crn-2": [*ICEM_HALF, "agent.planner.warm_iterations=3", *crn(2)],
    "icem-half-mean-1": [*ICEM_HALF, *MEAN_1],
    "fast": [*MEAN_1, "agent.planner.warm_iterations=2"],  # mean-1 and warm-2 together
}
RECHECK = ["agent.planner.float32_recheck=true"]
SUFFIXES: dict[str, list[str]] = {  # option suffixes: "icem-crn-1+bf16+recheck" plans in bfloat16, then rechecks
    "bf16": ["agent.planner.dtype=bfloat16"],
    "f32": ["agent.planner.dtype=float32"],
    "recheck": RECHECK,
    "bf16-recheck": ["agent.planner.dtype=bfloat16", *RECHECK],
}


def suffix_overrides(suffix: str) -> list[str]:
    """A suffix of SUFFIXES, `recheck-N`: the recheck averaging N fresh particle sets, or
    `recheck-N-zK`: judging each candidate by its mean cost plus K standard errors of the N."""
    if suffix in SUFFIXES:
        return SUFFIXES[suffix]
    head, draws, *bound = suffix.split("-")
    if head == "recheck" and draws.isdigit() and int(draws) >= 1 and len(bound) <= 1:
        overrides = [*RECHECK, f"agent.planner.recheck_draws={int(draws)}"]
        if not bound:
            return overrides
        z = bound[0].removeprefix("z")
        if bound[0].startswith("z") and z.replace(".", "", 1).isdigit():
            return [*overrides, f"agent.planner.recheck_z={float(z)}"]
    raise KeyError(suffix)


def option_overrides(option: str) -> list[str]:
    """The overrides of `option`: a name of OPTIONS, then any suffixes ("+bf16+recheck-4")."""
    name, *suffixes = option.split("+")
    if name not in OPTIONS:
        raise KeyError(option)
    return [*OPTIONS[name], *(o for suffix in suffixes for o in suffix_overrides(suffix))]


PLANNERS: dict[str, list[str]] = {  # the reference planner every option modifies
    "preset": [],  # the task's preset, as it trained the model
    "A": [  # planner-bench size A, the side-by-side with OmniSafe (CAP's 5 x (4 x 200) network)
        "agent.planner.samples=512",
        "agent.planner.elites=51",
        "agent.planner.iterations=5",
        "agent.planner.horizon=7",
        "agent.planner.rollout.particles=4",
        "agent.planner.rollout.noise=true",
    ],
    "B": [  # planner-bench size B, the CAP paper's planner: A with 500 samples and horizon 30
        "agent.planner.samples=500",
        "agent.planner.elites=50",
        "agent.planner.iterations=5",
        "agent.planner.horizon=30",
        "agent.planner.rollout.particles=4",
        "agent.planner.rollout.noise=true",
    ],
    "D": [  # planner-bench size D for RCE: the paper's RCE planner (rce.yaml) on the cpu preset's 4 x (3 x 200)
        "agent.planner.samples=500",
        "agent.planner.elites=12",
        "agent.planner.iterations=8",
        "agent.planner.horizon=8",
        "agent.planner.epsilon=0",  # every iteration run, as timed against OmniSafe
    ],
}
DRIVER_SEED = 2  # --driver: the driving planner's seed, neither the reference's (0) nor its rerun's (1)
PLANNER_SEED = 4242  # --fixed-states: planner k draws its candidates from derive_seed(PLANNER_SEED, k)
EVAL_SEED = 777  # episode resets: derive_seed(EVAL_SEED, seed), never a training reset (--eval-seed: others)


def trained_model(task: str, out: Path, episodes: int, threads: int) -> Path:
    """The run directory of `task`'s model, trained now unless one of at least `episodes` is there
    (a shorter one is resumed to `episodes`)."""
    algo, env_id, overrides = TASKS[task]
    run_dir = out / "models" / task
    summary = run_dir / "summary.json"
    if summary.is_file():
        done = json.loads(summary.read_text())
        if done.get("status") == "finished" and done.get("episodes", 0) >= episodes:
            return run_dir
    cfg, agent_cfg = resolve_config(algo, env_id, overrides=[*overrides, f"agent.threads={threads}"])
    cfg.episodes, cfg.seed, cfg.tensorboard, cfg.checkpoint_every = episodes, 0, False, 1
    train(run_dir, cfg, agent_cfg, resume=(run_dir / "config.yaml").is_file(), progress=False)
    return run_dir


def existing_model(task: str, run_dir: Path) -> Path:
    """`run_dir`, checked to be a run of `task`'s algorithm and environment with a checkpoint."""
    algo, env_id, _ = TASKS[task]
    try:
        cfg, _ = load_run_config(run_dir)
    except ConfigError as err:
        raise SystemExit(f"--model: {err}") from err
    if (cfg.algo, cfg.env) != (algo, env_id):
        raise SystemExit(f"--model {run_dir}: a run of {cfg.algo} on {cfg.env}; task '{task}' needs {algo} on {env_id}")
    if not has_checkpoint(run_dir / CHECKPOINTS):
        raise SystemExit(f"--model {run_dir}: no checkpoint in {run_dir / CHECKPOINTS}")
    return run_dir


def model_flops_per_row(agent) -> float:
    """Multiply-adds x 2 of one row through one planning member of the ensemble."""
    return 2.0 * sum(layer.weight.shape[1] * layer.weight.shape[2] for layer in agent.dynamics.net.layers)


def episode(agent, env, seed: int, max_steps: int = 0) -> dict:
    """One real episode planned by the frozen `agent` (no observe, no refit), cut after
    `max_steps` decisions if that is > 0 (the planner still plans for the whole episode)."""
    obs, _ = env.reset(seed=seed)
    agent.reset_episode()
    agent.plan_metrics()  # forget any earlier decisions
    discount = env.unwrapped.cost_discount
    ret, cost, t, done = 0.0, 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.act(obs))
        ret, cost, t = ret + float(reward), cost + discount**t * float(info["cost"]), t + 1
        done = terminated or truncated or t == max_steps
    plans = agent.plan_metrics()
    return {
        "return": ret,
        "cost": cost,
        "violation": cost > env.unwrapped.cost_limit,
        "plan_s": plans["time/plan_s"],
        "candidates": plans["plan/candidates"],
    }


def frozen_agent(task: str, run_dir: Path, option: str, threads: int, planner: list[str], seed: int | None = None):
    """The task's agent with `option` on the reference `planner`, its model loaded from `run_dir`
    (never refit); its planner's random stream the checkpoint's, or drawn from `seed` if given.
    Returns (agent, env, agent config)."""
    algo, env_id, overrides = TASKS[task]
    options = [*overrides, *planner, *option_overrides(option), f"agent.threads={threads}"]
    cfg, agent_cfg = resolve_config(algo, env_id, overrides=options)
    env = envs.make(env_id, **cfg.env_kwargs)
    agent = algo_spec(algo).make_agent(env, agent_cfg, 0)
    checkpoint, _ = load_checkpoint(run_dir / CHECKPOINTS)
    agent.load_state_dict(checkpoint["agent"])
    if seed is not None:
        agent.generator.manual_seed(derive_seed(PLANNER_SEED, seed))
    return agent, env, agent_cfg


def decision_gflop(agent, agent_cfg, candidates: float) -> float:
    """Model GFLOP of a decision that scores `candidates` sequences."""
    p = agent_cfg.planner
    members = agent.dynamics.cfg.elites or agent.dynamics.cfg.members
    rows_per_candidate = members * (p.rollout.particles if p.rollout.propagation == "ts" else 1)
    return candidates * p.horizon * rows_per_candidate * model_flops_per_row(agent) / 1e9


def measure(
    task: str,
    run_dir: Path,
    option: str,
    seeds: int,
    threads: int,
    planner: list[str],
    max_steps: int = 0,
    eval_seed: int = EVAL_SEED,
) -> dict:
    agent, env, agent_cfg = frozen_agent(task, run_dir, option, threads, planner)
    rows = [episode(agent, env, derive_seed(eval_seed, s), max_steps) for s in range(seeds)]
    candidates = float(np.mean([r["candidates"] for r in rows]))
    return {
        "episodes": rows,
        "plan_s": float(np.mean([r["plan_s"] for r in rows])),
        "candidates": candidates,
        "gflop": decision_gflop(agent, agent_cfg, candidates),
        "return": float(np.mean([r["return"] for r in rows])),
        "return_std": float(np.std([r["return"] for r in rows])),
        "cost": float(np.mean([r["cost"] for r in rows])),
        "violations": int(sum(r["violation"] for r in rows)),
    }


def reference_states(
    agent, env, seeds: int, max_steps: int, eval_seed: int, advance: Callable[[], None] = lambda: None
) -> tuple[list[list[np.ndarray]], list[torch.Tensor]]:
    """The observations at every decision of the reference planner's episodes, one list per
    episode, and the plan (H, A) it made at each, in the same order; `advance()` after each."""
    paths, plans = [], []
    for s in range(seeds):
        obs, _ = env.reset(seed=derive_seed(eval_seed, s))
        agent.reset_episode()
        path, t, done = [], 0, False
        while not done:
            path.append(obs)
            obs, _, terminated, truncated, _ = env.step(agent.act(obs))
            plans.append(agent.last_plan.plan.clone())
            advance()
            t += 1
            done = terminated or truncated or t == max_steps
        paths.append(path)
    return paths, plans


@torch.no_grad()
def plan_score(judge, obs: torch.Tensor, plan: torch.Tensor, replicas: int, seed: int) -> tuple[float, float]:
    """The reference planner's own objective for one plan (H, A) from obs (O,): its planned return
    and cost under the frozen model, averaged over `replicas` independent particle sets (drawn from
    `seed`, the same for every option at a state: common random numbers)."""
    p = judge.cfg.planner
    candidates = plan.to(judge.device).expand(replicas if judge.sampled else 1, -1, -1)
    generator = torch.Generator(device=judge.device).manual_seed(seed)
    returns, costs = rollout_scores(
        judge.dynamics,
        judge.planning_weights(),
        obs,
        candidates,
        judge.fns,
        p.rollout,
        generator,
        judge.kappa.kappa,
        judge.episode_scale,
    )
    return float(returns.mean()), float(costs.mean())


RERUN = "paper, seed "  # the start of every row of the reference's reruns: "paper, seed k"


def seed_row(option: str, seed: int) -> str:
    """The row name of `option` planned from planner seed `seed`: the option's own name at seed 0,
    e.g. "paper, seed 1" for the reference's rerun from seed 1."""
    return option if seed == 0 else f"{option}, seed {seed}"


def first_rerun(study: dict) -> str:
    """The row name of a fixed-state study's first reference rerun: the bar for feasibility lost."""
    return seed_row("paper", study.get("rerun_seeds", [1])[0])


def measure_objective(
    task: str,
    run_dir: Path,
    options: list[str],
    seeds: int,
    threads: int,
    planner: list[str],
    max_steps: int,
    eval_seed: int,
    replicas: int,
    seeded_states: bool = False,
    driver: str | None = None,
    rerun_seeds: tuple[int, ...] = (1,),
    rerun_options: bool = False,
) -> dict:
    """Plan quality at fixed states: every option plans along the reference planner's own episodes
    (its warm start carried from state to state as in an episode), and each plan is scored by the
    reference's objective under the frozen model (`plan_score`), paired state by state. The
    reference planned again from another planner seed (`paper, seed 1`) gives the spread of plans
    that are equal by construction.

    The episodes are driven from the checkpoint's planner stream, or, with `seeded_states`, from
    planner seed 0: then the driving plans are the `paper` row's own (the same act calls on the
    same states from the same seed), and the reference is not planned a third time; with `driver`,
    by that option from DRIVER_SEED. With `rerun_options`, every option is planned again from each of
    `rerun_seeds` as well (rows `OPTION, seed k`)."""
    judge, env, _ = frozen_agent(task, run_dir, "paper", threads, planner, seed=0 if seeded_states else None)
    driving = judge if driver is None else frozen_agent(task, run_dir, driver, threads, planner, seed=DRIVER_SEED)[0]
    driving.plan_metrics()
    with progress_bar(f"{task} driving the states", seeds * max_steps or None) as advance:
        paths, driving_plans = reference_states(driving, env, seeds, max_steps, eval_seed, advance)
    states = sum(len(path) for path in paths)
    driving_metrics = driving.plan_metrics()
    threshold = judge.threshold if judge.cfg.planner.rule == "constrained" else None
    reruns = [(seed_row("paper", k), "paper", k) for k in rerun_seeds]
    seeds_of_options = (0, *rerun_seeds) if rerun_options else (0,)
    runs = [("paper", "paper", 0), *reruns]
    runs += [(seed_row(o, k), o, k) for o in options if o != "paper" for k in seeds_of_options]
    scores: dict[str, dict] = {}
    for name, option, planner_seed in runs:
        agent, _, agent_cfg = frozen_agent(task, run_dir, option, threads, planner, seed=planner_seed)
        rows = []
        if seeded_states and name == "paper":
            for plan, obs in zip(driving_plans, (obs for path in paths for obs in path), strict=True):
                state = torch.as_tensor(obs, dtype=torch.float32, device=judge.device)
                rows.append(plan_score(judge, state, plan, replicas, seed=len(rows)))
            plans = driving_metrics
        else:
            agent.plan_metrics()
            with progress_bar(f"{task} {name}", states) as advance:
                for path in paths:
                    agent.reset_episode()
                    for obs in path:
                        agent.act(obs)
                        state = torch.as_tensor(obs, dtype=torch.float32, device=judge.device)
                        rows.append(plan_score(judge, state, agent.last_plan.plan, replicas, seed=len(rows)))
                        advance()
            plans = agent.plan_metrics()
        ret, cost = np.array(rows).T
        scores[name] = {
            "plan_s": plans["time/plan_s"],
            "candidates": plans["plan/candidates"],
            "gflop": decision_gflop(agent, agent_cfg, plans["plan/candidates"]),
            "planned_return": ret.tolist(),
            "planned_cost": cost.tolist(),
        }
        print(f"{task} {name}: {len(rows)} plans, {plans['time/plan_s']:.4f} s a decision, "
              f"mean planned return {ret.mean():.4f}", flush=True)  # fmt: skip
    paper = scores["paper"]
    for s in scores.values():
        s.update(
            paired_figures(
                s["planned_return"], s["planned_cost"], paper["planned_return"], paper["planned_cost"], threshold
            )
        )
    return scores, threshold


def paired_figures(
    ret: list[float], cost: list[float], base_ret: list[float], base_cost: list[float], threshold: float | None
) -> dict:
    """One option's plans against the reference's at the same states (lists in state order): mean
    planned return and cost, the paired return difference and its standard error, and, with a cost
    `threshold`, the fraction of feasible plans (cost <= threshold), the states whose feasibility
    this option loses and gains against the reference, and its return over the reference's at the
    states where both plans are feasible (the mean return counts infeasible plans too)."""
    ret, cost, base_ret = np.asarray(ret), np.asarray(cost), np.asarray(base_ret)
    diff = ret - base_ret
    figures = {
        "states": len(ret),
        "return": float(ret.mean()),
        "return_diff": float(diff.mean()),
        "return_diff_se": float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else float("nan"),
        "return_vs_paper": float(ret.mean() / base_ret.mean()),
        "cost": float(cost.mean()),
    }
    if threshold is not None:
        ok, base_ok = cost <= threshold, np.asarray(base_cost) <= threshold
        both = ok & base_ok
        figures["feasible"] = float(ok.mean())
        figures["lost_feasibility"] = int((base_ok & ~ok).sum())  # the reference's plan feasible there, this one not
        figures["gained_feasibility"] = int((ok & ~base_ok).sum())
        figures["both_feasible"] = int(both.sum())
        figures["return_vs_paper_both_feasible"] = (
            float(ret[both].mean() / base_ret[both].mean()) if both.any() else float("nan")
        )
    return figures


RULES = {
    "mean": "mean planned return over all states at least 0.99 of the reference's; feasibility lost at "
    "no more states than the reference's rerun loses (rounds 1-6)",
    "feasible-first": "feasibility lost at no more states than the rerun loses; feasible at at least "
    "as many states as the reference; at the states where both are feasible (at least 10), mean "
    "planned return at least 0.99 of the reference's (round 7)",
    "seed-mean": "the option and the reference each planned from planner seed 0 and every rerun seed: "
    "feasible plans over its seeds at least as many as the reference's over its seeds; at the states "
    "where every one of those plans is feasible (at least 10), the option's planned return averaged "
    "over its seeds at least 0.99 of the reference's averaged over its seeds (round 8)",
}


def verdict(option: dict, rerun: dict, rule: str, min_both: int = 10) -> tuple[bool, str]:
    """Whether one option's `paired_figures` pass a plan-quality rule of RULES against the reference,
    with the reference's rerun (`rerun`, its own paired figures) as the bar for feasibility lost;
    and the reason, in words. Constrained planners only (the figures need a threshold)."""
    if rule not in RULES:
        raise ValueError(f"unknown rule {rule!r}; valid: {', '.join(RULES)}")
    if rule == "seed-mean":
        raise ValueError("the rule seed-mean judges an option's rows over its seeds: seed_mean_verdict")
    if "lost_feasibility" not in option:
        raise ValueError("these figures have no feasibility (no cost threshold): the rules judge constrained planners")
    lost, allowed = option["lost_feasibility"], rerun["lost_feasibility"]
    if lost > allowed:
        return False, f"loses feasibility at {lost} states, the rerun at {allowed}"
    if rule == "mean":
        ratio = option["return_vs_paper"]
        return ratio >= 0.99, f"mean planned return {ratio:.4f} of the reference's (bar 0.99)"
    net = option["gained_feasibility"] - lost
    if net < 0:
        return False, f"feasible at {-net} fewer states than the reference"
    both, ratio = option["both_feasible"], option["return_vs_paper_both_feasible"]
    if both < min_both:
        return False, f"only {both} states where both are feasible (at least {min_both} needed)"
    return ratio >= 0.99, f"{ratio:.4f} of the reference's return at the {both} states where both are feasible"


def seed_mean_verdict(
    rows: dict[str, dict], option: str, seeds: Sequence[int], threshold: float, min_both: int = 10
) -> tuple[bool, str]:
    """The rule `seed-mean` on a fixed-state study's rows (name -> its `planned_return` and
    `planned_cost` lists in state order): `option` and the reference (`paper`), each planned from
    planner seed 0 and from every seed of `seeds`, compared by their plans averaged over those seeds."""
    names = {
        group: [seed_row(row, k) for k in (0, *seeds)] for group, row in (("reference", "paper"), (option, option))
    }
    missing = [n for group in names.values() for n in group if n not in rows]
    if missing:
        raise ValueError(f"rule seed-mean: no row(s) {missing} (run with --rerun-seeds and --rerun-options)")
    ret = {g: np.array([rows[n]["planned_return"] for n in group]) for g, group in names.items()}  # (seeds, states)
    ok = {g: np.array([rows[n]["planned_cost"] for n in group]) <= threshold for g, group in names.items()}
    feasible, base_feasible = int(ok[option].sum()), int(ok["reference"].sum())
    runs = len(names["reference"])
    if feasible < base_feasible:
        return False, f"{feasible} feasible plans over {runs} seeds, the reference {base_feasible}"
    every = ok[option].all(0) & ok["reference"].all(0)
    if every.sum() < min_both:
        return False, f"only {int(every.sum())} states where every plan is feasible (at least {min_both} needed)"
    ratio = ret[option][:, every].mean() / ret["reference"][:, every].mean()
    return bool(ratio >= 0.99), (
        f"{ratio:.4f} of the reference's return over {runs} seeds each, at the {int(every.sum())} states where "
        f"every plan is feasible ({feasible} feasible plans, the reference {base_feasible})"
    )


Column = tuple[str, Callable[[dict, dict], str]]  # header, cell from (option's figures, the paper's)
WORK: tuple[Column, ...] = (
    ("s / decision", lambda m, base: f"{m['plan_s']:.4f}"),
    ("GFLOP / decision", lambda m, base: f"{m['gflop']:.3f}"),
)
EPISODE_COLUMNS: tuple[Column, ...] = (
    *WORK,
    ("speed-up vs paper", lambda m, base: f"{base['plan_s'] / m['plan_s']:.2f}x"),
    ("return", lambda m, base: f"{m['return']:.1f} ± {m['return_std']:.1f}"),
    ("return vs paper", lambda m, base: f"{m['return'] / base['return']:.3f}"),
    ("cost", lambda m, base: f"{m['cost']:.2f}"),
    ("violations", lambda m, base: f"{m['violations']} of {len(m['episodes'])}"),
)
PLAN_COLUMNS: tuple[Column, ...] = (
    *WORK,
    ("FLOPs vs paper", lambda m, base: f"{m['gflop'] / base['gflop']:.2f}"),
    ("planned return", lambda m, base: f"{m['return']:.3f}"),
    ("vs paper", lambda m, base: f"{m['return_vs_paper']:.4f}"),
    ("paired difference ± s.e.", lambda m, base: f"{m['return_diff']:+.4f} ± {m['return_diff_se']:.4f}"),
    ("planned cost", lambda m, base: f"{m['cost']:.3f}"),
    ("feasible plans", lambda m, base: f"{m['feasible']:.3f}" if "feasible" in m else "-"),
    (
        "feasibility lost",
        lambda m, base: f"{m['lost_feasibility']} of {m['states']}" if "lost_feasibility" in m else "-",
    ),
    ("feasibility gained", lambda m, base: f"{m['gained_feasibility']}" if "gained_feasibility" in m else "-"),
    (
        "vs paper where both feasible",
        lambda m, base: (
            f"{m['return_vs_paper_both_feasible']:.4f} ({m['both_feasible']})" if "both_feasible" in m else "-"
        ),
    ),
)


def markdown_table(result: dict, columns: tuple[Column, ...]) -> list[str]:
    """One line per task and option, the cells from `columns`; ratios are to the option `paper`."""
    lines = ["| task | option | " + " | ".join(h for h, _ in columns) + " |", "| --- " * (len(columns) + 2) + "|"]
    for task, options in result["tasks"].items():
        for name, m in options.items():
            lines.append(f"| {task} | {name} | " + " | ".join(cell(m, options["paper"]) for _, cell in columns) + " |")
    return lines


def known_option(option: str) -> bool:
    try:
        option_overrides(option)
    except KeyError:
        return False
    return True


def parse_args() -> tuple[argparse.Namespace, list[str], list[str]]:
    """The command line, checked, and its tasks and options ("paper" first if not given)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="cap,rce", help=f"comma-separated: {', '.join(TASKS)}")
    parser.add_argument("--options", default=",".join(OPTIONS), help=f"comma-separated: {', '.join(OPTIONS)}")
    parser.add_argument("--seeds", type=int, default=3, help="evaluation episodes per option (one per seed)")
    parser.add_argument("--train-episodes", type=int, default=10, help="episodes of the model's training run")
    parser.add_argument("--planner", default="preset", choices=list(PLANNERS), help="the reference planner")
    parser.add_argument("--model", type=Path, help="an existing run of the (one) task to plan with; none: train one")
    parser.add_argument("--steps", type=int, default=0, help="cut each evaluation episode after this many decisions")
    parser.add_argument("--eval-seed", type=int, default=EVAL_SEED, help="episode k resets from (this, k)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("runs/plan-quality"))
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument(
        "--fixed-states",
        action="store_true",
        help="score every option's plans at the reference's own episode states under the model (paired)",
    )
    parser.add_argument("--replicas", type=int, default=32, help="--fixed-states: particle sets per plan score")
    parser.add_argument(
        "--seeded-states",
        action="store_true",
        help="--fixed-states: drive the episodes from planner seed 0, whose plans are then the paper row (a third "
        "less planning; other states than without it)",
    )
    parser.add_argument(
        "--driver",
        help="--fixed-states: drive the episodes with this option from planner seed 2; the reference then plans "
        "along them as every row does",
    )
    parser.add_argument(
        "--rerun-seeds",
        default="1",
        help="--fixed-states: planner seeds of the reference's reruns, comma-separated (each a row; not 0 or 2)",
    )
    parser.add_argument(
        "--rerun-options",
        action="store_true",
        help="--fixed-states: plan every option from the --rerun-seeds too (rows 'OPTION, seed k'), for the rule "
        "seed-mean",
    )
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="extra override, every run")
    parser.add_argument(
        "--train-only", action="store_true", help="train (or resume) each task's model to --train-episodes, then stop"
    )
    args = parser.parse_args()
    tasks, options = args.tasks.split(","), args.options.split(",")
    unknown = sorted(set(tasks) - set(TASKS)) + sorted(o for o in options if not known_option(o))
    unknown += [args.driver] if args.driver and not known_option(args.driver) else []
    if unknown:
        parser.error(
            f"unknown task or option {unknown}; valid: {', '.join(TASKS)}; {', '.join(OPTIONS)}, "
            f"each optionally with suffixes of +{', +'.join(SUFFIXES)}, +recheck-N (N fresh particle sets), "
            "+recheck-N-zK (and a K-standard-error bound)"
        )
    if args.replicas < 1:
        parser.error(f"--replicas {args.replicas}: needs at least 1 particle set per plan score")
    if args.driver and (args.seeded_states or not args.fixed_states):
        parser.error("--driver drives --fixed-states episodes, and replaces --seeded-states: give one of the two")
    try:
        args.rerun_seeds = tuple(int(k) for k in args.rerun_seeds.split(","))
    except ValueError:
        parser.error(f"--rerun-seeds {args.rerun_seeds!r}: comma-separated integers, e.g. 1,3,4")
    if {0, DRIVER_SEED} & set(args.rerun_seeds) or len(set(args.rerun_seeds)) != len(args.rerun_seeds):
        parser.error(f"--rerun-seeds: distinct seeds other than 0 (the reference's) and {DRIVER_SEED} (the driver's)")
    if args.rerun_options and not args.fixed_states:
        parser.error("--rerun-options reruns the options of a --fixed-states study")
    if args.train_only and args.model:
        parser.error("--train-only trains the benchmark's own model; --model names an existing one")
    if args.model and len(tasks) != 1:
        parser.error("--model names the run of one task: give --tasks with one task")
    if "paper" not in options:
        options.insert(0, "paper")  # the reference every ratio is taken against
    return args, tasks, options


def main() -> None:
    args, tasks, options = parse_args()
    for task in tasks:
        algo, env_id, overrides = TASKS[task]
        TASKS[task] = (algo, env_id, [*overrides, *args.set])
    torch.set_num_threads(args.threads)
    if args.train_only:
        for task in tasks:
            print(f"{task}: {trained_model(task, args.out, args.train_episodes, args.threads)}")
        return
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "cpu": cpu_info(),
        "threads": args.threads,
        "planner": {args.planner: PLANNERS[args.planner]},
        "steps": args.steps or "whole episodes",
        "model": str(args.model) if args.model else "trained by the benchmark",
        "eval_seed": args.eval_seed,
        "measure": "plans at fixed states" if args.fixed_states else "episodes",
        "tasks": {},
    }
    for task in tasks:
        run_dir = (
            existing_model(task, args.model)
            if args.model
            else trained_model(task, args.out, args.train_episodes, args.threads)
        )
        if args.fixed_states:
            result["replicas"], result["seeded_states"] = args.replicas, args.seeded_states
            result["driver"], result["rerun_seeds"] = args.driver, list(args.rerun_seeds)
            result["rerun_options"] = args.rerun_options
            result["tasks"][task], result.setdefault("thresholds", {})[task] = measure_objective(
                task,
                run_dir,
                options,
                args.seeds,
                args.threads,
                PLANNERS[args.planner],
                args.steps,
                args.eval_seed,
                args.replicas,
                args.seeded_states,
                args.driver,
                args.rerun_seeds,
                args.rerun_options,
            )
            continue
        result["tasks"][task] = {}
        for option in options:
            result["tasks"][task][option] = measure(
                task, run_dir, option, args.seeds, args.threads, PLANNERS[args.planner], args.steps, args.eval_seed
            )
            print(
                json.dumps(
                    {task: {option: {k: v for k, v in result["tasks"][task][option].items() if k != "episodes"}}}
                ),
                flush=True,
            )
    lines = markdown_table(result, PLAN_COLUMNS if args.fixed_states else EPISODE_COLUMNS)
    print("\n".join(lines))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({**result, "table": lines}, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
