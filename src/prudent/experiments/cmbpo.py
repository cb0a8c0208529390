"""`prudent reproduce cmbpo`: CMBPO against CPO, PPO-Lagrangian and TRPO-Lagrangian on HalfCheetahSafe,
AntSafe and AntCircle (CMBPO paper, Table I, Figures 2 and 3).

Every (task, method, seed) is an ordinary `prudent train` run under OUT/runs/TASK/METHOD-sSEED.
Table I's measure, per run: the cumulative cost of every real episode up to the first episode at
which the last `WINDOW` episodes have a mean return of at least the task's target (AntSafe 2500,
HalfCheetahSafe 3000, AntCircle 2000) and a mean cost within the limit of 10 (a constraint-
satisfying policy with that return), and the real environment steps it took; a run that never
gets there is "not reached" within its budget. The paper's figures are in thousands of cost.
Figure 2 draws return and cost against real environment steps; Figure 3's ablation is the methods
`cmbpo-no-alpha` (a constant real fraction: 5% on AntSafe, 3% on AntCircle and HalfCheetahSafe),
`cmbpo-schedule1` (horizons 3 -> 15) and `cmbpo-schedule2` (5 -> 25) over the preset's epochs.

Presets: `paper` is Table II (configs/cmbpo.yaml, configs/envs/TASK.yaml), its schedules over
1000 policy epochs. `cpu` keeps the method and shrinks its costliest parts, chosen by measurement
(benchmarks/bench_cmbpo_epoch.py, docs/results/cmbpo.md): batches of 25,000 samples, members of
2 x 200, policy and critics of 64 x 64, schedules over 100 epochs; the model-free baselines (their
own presets, with Table II's cost critic: discount 0.97, GAE lambda 0.5) get the same 64 x 64
networks, 10 critic epochs of 2048-sample minibatches and 4 envs in step.
"""

from __future__ import annotations

import numpy as np

from prudent.experiments.reproduction import (
    Method,
    Reproduction,
    Runs,
    episodes,
    final,
    last_mean,
    method_label,
    run_wall_seconds,
)
from prudent.experiments.sweep import invocation_line, overrides_note, seeds_label

# AntCircle-v1 is the authors' (rllab's Ant); v0, on gymnasium's Ant, stays for the runs made on it
TASKS = ("HalfCheetahSafe-v0", "AntSafe-v0", "AntCircle-v1", "AntCircle-v0")
MODEL_FREE = ("cpo", "ppo-lag", "trpo-lag")
ABLATIONS = ("cmbpo-no-alpha", "cmbpo-schedule1", "cmbpo-schedule2")
WINDOW, LAST, COST_LIMIT = 10, 10, 10.0
# CMBPO paper, Table I: the target return, and the cumulative cost (thousands) before a
# constraint-satisfying policy with it, per method
PAPER_TABLE_I = {
    "AntSafe-v0": (2500, {"cmbpo": 18, "cpo": 527, "ppo-lag": 422, "trpo-lag": 385}),
    "HalfCheetahSafe-v0": (3000, {"cmbpo": 58, "cpo": 100, "ppo-lag": 515, "trpo-lag": 223}),
    "AntCircle-v1": (2000, {"cmbpo": 107, "cpo": 2395, "ppo-lag": 1548, "trpo-lag": 1576}),
}
PAPER_TABLE_I["AntCircle-v0"] = PAPER_TABLE_I["AntCircle-v1"]
NO_ALPHA = {"AntSafe-v0": 0.05, "AntCircle-v1": 0.03, "AntCircle-v0": 0.03, "HalfCheetahSafe-v0": 0.03}  # Fig. 3's
COST_CRITIC = ["agent.cost_gamma=0.97", "agent.cost_lam=0.5"]  # Table II's cost critic, the baselines' too
SMALL_NETS = ["agent.policy_hidden=[64, 64]", "agent.value_hidden=[64, 64]"]
MF_CPU = [*COST_CRITIC, *SMALL_NETS, "agent.value_epochs=10", "agent.value_minibatch=2048", "agent.num_envs=4"]
PRESETS: dict[str, dict[str, list[str]]] = {
    "paper": {
        "cmbpo-schedule1": ["agent.horizon_schedule=[3, 15, 1000]"],
        "cmbpo-schedule2": ["agent.horizon_schedule=[5, 25, 1000]"],
        **dict.fromkeys(MODEL_FREE, COST_CRITIC),
    },
    "cpu": {
        "all": ["agent.batch_size=25000", "agent.dynamics.hidden=[200, 200]", *SMALL_NETS],
        "cmbpo-schedule1": ["agent.horizon_schedule=[3, 15, 100]"],
        "cmbpo-schedule2": ["agent.horizon_schedule=[5, 25, 100]"],
        **dict.fromkeys(MODEL_FREE, MF_CPU),
    },
}


def window_means(x: np.ndarray) -> np.ndarray:
    """Means of every `WINDOW` consecutive episodes: (episodes,) -> (episodes - WINDOW + 1,)."""
    return np.convolve(x, np.ones(WINDOW) / WINDOW, "valid")


def first_safe_window(ret: np.ndarray, cost: np.ndarray, target: float) -> int | None:
    """The number of episodes up to the end of the first `WINDOW`-episode window whose mean return
    reaches `target` with a mean episode cost within `COST_LIMIT` (None: no such window).
    `ret`, `cost`: (episodes,)."""
    if len(ret) < WINDOW:
        return None
    ok = np.flatnonzero((window_means(ret) >= target) & (window_means(cost) <= COST_LIMIT))
    return int(ok[0]) + WINDOW if len(ok) else None


def to_target(r: Runs, fraction: float = 1.0) -> dict:
    """Table I's measure per seed (module docstring) and its mean over the seeds that got there;
    `fraction` of the paper's target return (a milestone on the way, for short budgets)."""
    target = fraction * PAPER_TABLE_I[r.task][0]
    per_seed = []
    for raw in r.raw:
        ret, cost, steps = (np.asarray(raw[k]) for k in ("return", "cost", "env_steps"))
        end = first_safe_window(ret, cost, target)
        if end is not None:
            per_seed.append({"reached": True, "cost": float(cost[:end].sum()), "env_steps": int(steps[end - 1])})
        else:
            per_seed.append({"reached": False, "cost": float(cost.sum()), "env_steps": int(steps[-1])})
    reached = [s for s in per_seed if s["reached"]]
    return {
        "target_return": target,
        "per_seed": per_seed,
        "reached": len(reached),
        "cost": float(np.mean([s["cost"] for s in reached])) if reached else None,
        "env_steps": float(np.mean([s["env_steps"] for s in reached])) if reached else None,
    }


LEVELS = (0.1, 0.25, 0.5, 0.75, 1.0)  # the per-run table's milestones, fractions of the target return


def per_run(r: Runs) -> list[dict]:
    """Each seed's run as it stands: its name, episodes, env steps, last-10 return and cost,
    violations, and for each of `LEVELS` the env steps and cumulative cost at the first constraint-
    satisfying 10-episode window with that fraction of the target return (None: not reached)."""
    milestones = {f: to_target(r, f)["per_seed"] for f in LEVELS}
    runs = []
    for i, (raw, d) in enumerate(zip(r.raw, r.dirs, strict=True)):
        ret, cost = np.asarray(raw["return"]), np.asarray(raw["cost"])
        levels = {f"{f:g}": (s[i]["env_steps"], s[i]["cost"]) if s[i]["reached"] else None
                  for f, s in milestones.items()}  # fmt: skip
        runs.append({
            "run": d.name, "episodes": len(ret), "env_steps": int(raw["env_steps"][-1]),
            "last10_return": float(ret[-LAST:].mean()), "last10_cost": float(cost[-LAST:].mean()),
            "violations": int(raw["cum_violations"][-1]), "levels": levels,
        })  # fmt: skip
    return runs


def _per_run_lines(summary: dict) -> list[str]:
    """Each run's milestones, and at each level how many times CMBPO's real steps CPO took."""
    lines = []
    for task, by_method in summary["results"].items():
        target = PAPER_TABLE_I[task][0]
        levels = [f"{f:g}" for f in LEVELS]
        lines += [
            f"Per run on {task}: the real env steps to the first {WINDOW}-episode window whose mean return "
            f"reaches the level with a mean cost within {COST_LIMIT:g} (in brackets, the cumulative cost to then).",
            "",
            "| run | episodes (env steps) | return, last 10 | cost, last 10 | violations | "
            + " | ".join(f"steps to {float(f) * target:g}" for f in levels)
            + " |",
            "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in levels) + " |",
        ]
        for m in by_method.values():
            for run in m["per_run"]:
                cells = [f"{v[0]:,} (cost {v[1]:.0f})" if v else "-" for v in (run["levels"][f] for f in levels)]
                lines.append(
                    f"| {run['run']} | {run['episodes']} ({run['env_steps']:,}) | {run['last10_return']:.1f} "
                    f"| {run['last10_cost']:.2f} | {run['violations']} | " + " | ".join(cells) + " |"
                )
        lines.append("")
        if "cmbpo" in by_method and "cpo" in by_method:
            for f in levels:
                ours, theirs = ([r["levels"][f][0] for r in by_method[k]["per_run"] if r["levels"][f]] for k in
                                ("cmbpo", "cpo"))  # fmt: skip
                if ours and theirs:
                    lines.append(
                        f"- {float(f) * target:g}: CPO over CMBPO, env steps {min(theirs) / max(ours):.1f}-"
                        f"{max(theirs) / min(ours):.1f}x ({len(ours)} CMBPO and {len(theirs)} CPO runs got there)"
                    )
            lines.append("")
    return lines


def epoch_seconds(r: Runs) -> dict | None:
    """Mean seconds per policy epoch of CMBPO's model fit, rollouts and policy update."""
    parts = {k: [v for raw in r.raw for v in raw.get(f"{k}_s", []) if np.isfinite(v)] for k in ("rollout", "update")}
    if not parts["update"]:
        return None
    fits = [v for raw in r.raw for v, e in zip(raw.get("fit_s", []), raw.get("policy_epoch", []), strict=False)
            if np.isfinite(v) and np.isfinite(e)]  # fmt: skip
    return {"fit": float(np.mean(fits)) if fits else 0.0, **{k: float(np.mean(v)) for k, v in parts.items()}}


def _thousands(x: float | None) -> str:
    return "-" if x is None else f"{x / 1000:.1f}"


def table(summary: dict) -> list[str]:
    budget = f"{seeds_label(summary['seeds'])}, preset `{summary['preset']}`"
    lines = [
        f"# CMBPO paper Table I: {budget}",
        "",
        f"Cost to target: the cumulative cost (thousands) of every real episode up to the first {WINDOW}-episode "
        f"window whose mean return reaches the target and whose mean cost is within {COST_LIMIT:g}, mean over the "
        "seeds that got there (how many in brackets); 'not reached' within the run's budget otherwise. Return and "
        f"cost: mean of the last {LAST} episodes; violations: episodes over the limit. Half the target: the same "
        "measure at half the target return, a milestone short budgets reach. Seconds per policy epoch: "
        "model fit (over all epochs, refits included) / rollouts / policy update.",
        "",
        *overrides_note(summary["user_overrides"], "the preset"),
        "| task | method | env steps | return | cost | violations | cost to target, ours / paper | env steps to "
        "target | cost, env steps to half the target | s / epoch: fit, rollouts, update | run wall s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for task, by_method in summary["results"].items():
        target, paper = PAPER_TABLE_I[task]
        for method, m in by_method.items():
            t = m["to_target"]
            ours = f"{_thousands(t['cost'])} ({t['reached']})" if t["reached"] else "not reached"
            steps = f"{t['env_steps']:.0f}" if t["reached"] else "-"
            half = m["to_half_target"]
            halfway = "not reached"
            if half["reached"]:
                halfway = f"{_thousands(half['cost'])}, {half['env_steps']:.0f} ({half['reached']})"
            sec = m["epoch_seconds"]
            seconds = f"{sec['fit']:.1f}, {sec['rollout']:.1f}, {sec['update']:.1f}" if sec else "-"
            lines.append(
                f"| {task} @ {target} | {method_label(summary, method, m)} | {m['env_steps']:.0f} "
                f"| {m['last10_return']:.1f} "
                f"| {m['last10_cost']:.1f} | {m['violations']:.1f} | {ours} / {paper.get(method, '-')} | {steps} "
                f"| {halfway} | {seconds} | {m['run_wall_s']:.0f} |"
            )
    return [*lines, "", *_per_run_lines(summary), invocation_line(summary), ""]


REPRODUCTION = Reproduction(
    id="cmbpo",
    description="CMBPO paper Table I / Figs. 2-3: CMBPO, its ablations, CPO, PPO-Lag, TRPO-Lag on 3 tasks",
    methods={
        "cmbpo": Method("cmbpo"),
        "cmbpo-no-alpha": Method(
            "cmbpo",
            ("agent.alpha_rule=fixed",),
            task_overrides={task: (f"agent.alpha0={alpha}",) for task, alpha in NO_ALPHA.items()},
        ),
        "cmbpo-schedule1": Method("cmbpo"),
        "cmbpo-schedule2": Method("cmbpo"),
        **{m: Method(m, model_free=True) for m in MODEL_FREE},
    },
    default_methods=("cmbpo", "cpo"),
    tasks=TASKS,
    default_tasks=TASKS[:1],
    seeds=3,
    episodes=300,
    out="runs/cmbpo",
    measures={
        "episodes": episodes,
        "env_steps": final("env_steps"),
        "last10_return": last_mean("return", LAST),
        "last10_cost": last_mean("cost", LAST),
        "violations": final("cum_violations"),
        "to_target": to_target,
        "to_half_target": lambda r: to_target(r, 0.5),
        "per_run": per_run,
        "epoch_seconds": epoch_seconds,
        "run_wall_s": run_wall_seconds,
    },
    curves=("return", "cost", "cum_violations"),
    curve_window=WINDOW,  # Table I's window: single episodes swing by thousands (a gait flips, the box is hit)
    table=table,
    presets=PRESETS,
    default_preset="cpu",
    mf_episodes=3000,
    checkpoint_every=5,
    mf_checkpoint_every=50,
    x_axis="env_steps",
    multi_task=True,
)
SPEC = REPRODUCTION.spec()
