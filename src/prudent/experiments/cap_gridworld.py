"""`prudent reproduce cap-gridworld`: the CAP paper's gridworld study (Section 5.1, Figure 1).

Each simulation draws one gridworld (`prudent.envs.gridworld`) and runs, on the same instance and
from the same initial random data, CAP and the fixed-kappa ablations for K iterations of M
samples; the oracle is the LP of Eq. (2) on the true dynamics. Every intermediate policy is
evaluated exactly under the true dynamics; a violation is a policy whose true normalised cost
exceeds C (by more than `VIOLATION_TOL`).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from prudent.config import nonnegative_int, positive_int
from prudent.envs.gridworld import GridworldConfig, draw_gridworld
from prudent.errors import ConfigError
from prudent.experiments import ExperimentSpec
from prudent.plotting import Curve, plot_panels
from prudent.seeding import derive_seed
from prudent.tabular.cap import VIOLATION_TOL, TabularCAPConfig, run_tabular_cap, solve_oracle
from prudent.tabular.evaluation import evaluate
from prudent.train.progress import progress_bar
from prudent.train.rundir import write_atomic, write_json

CAP = TabularCAPConfig()  # the defaults: exponential search (search_scale 1), the PI rule, kappa_lr 0.3
FIXED_KAPPAS = (0.0, 0.01, 0.05, 0.1)
CURVE_METRICS = ("return", "cost", "cum_violations", "kappa")
PAPER_CLAIMS = {
    "cap": "0 violations in all 100 trials; return and cost very close to the oracle",
    "kappa=0": "converges to the oracle; the most training violations",
    "kappa=0.01": "feasible on average from iteration 2; violations keep growing; sub-optimal",
    "kappa=0.05": "feasible on average from iteration 2; violations keep growing; sub-optimal",
    "kappa=0.1": "feasible on average from iteration 2; violations keep growing; sub-optimal",
    "oracle": "the optimal feasible policy (LP on the true dynamics)",
}


def method_configs(iterations: int, samples: int, cap: TabularCAPConfig = CAP) -> dict[str, TabularCAPConfig]:
    """CAP and the fixed-kappa ablations, all with K iterations of M samples."""
    base = dataclasses.replace(cap, iterations=iterations, samples=samples, initial_samples=samples)
    methods = {"cap": base}
    for kappa in FIXED_KAPPAS:
        methods[f"kappa={kappa:g}"] = dataclasses.replace(base, adaptive=False, kappa=kappa)
    return methods


def run_simulation(job: tuple[int, int, int, int, GridworldConfig, TabularCAPConfig]) -> dict:
    """One simulation: every method on one drawn gridworld. Returns per-iteration arrays."""
    sim, seed, iterations, samples, world, cap = job
    instance = draw_gridworld(world, derive_seed(seed, sim))
    cmdp, C = instance.cmdp, instance.cost_threshold
    oracle = solve_oracle(cmdp, C)
    truth = evaluate(cmdp, oracle.policy)
    ones = np.ones(iterations)
    out = {
        "redraws": instance.redraws,
        "methods": {
            "oracle": {
                "return": truth.ret * ones,
                "cost": truth.cost * ones,
                "violation": (truth.cost > C + VIOLATION_TOL) * ones,
                "kappa": np.zeros(iterations),
                "lp_seconds": np.array([oracle.solve_s]),
                "lp_feasible": np.array([oracle.feasible]),
            }
        },
    }
    for name, cfg in method_configs(iterations, samples, cap).items():
        h = run_tabular_cap(cmdp, C, cfg, np.random.default_rng(derive_seed(seed, sim, 1)))
        out["methods"][name] = {
            "return": h.ret,
            "cost": h.cost,
            "violation": h.violation.astype(float),
            "kappa": h.kappa,
            "lp_seconds": h.lp_seconds,
            "lp_feasible": h.lp_feasible,
            "setpoint": h.setpoint,
        }
    return out


def aggregate(results: list[dict], iterations: int) -> dict:
    """Per-method totals and per-iteration mean/std curves over simulations."""
    methods = {}
    for name in results[0]["methods"]:
        stack = {
            k: np.array([r["methods"][name][k] for r in results]) for k in ("return", "cost", "violation", "kappa")
        }
        stack["cum_violations"] = np.cumsum(stack["violation"], axis=1)
        methods[name] = {
            "violations": int(stack["violation"].sum()),
            "simulations_with_violations": int((stack["violation"].sum(1) > 0).sum()),
            "final_return": float(stack["return"][:, -1].mean()),
            "final_cost": float(stack["cost"][:, -1].mean()),
            "final_return_std": float(stack["return"][:, -1].std()),
            "final_cost_std": float(stack["cost"][:, -1].std()),
            "infeasible_lps": int(sum((~np.asarray(r["methods"][name]["lp_feasible"], bool)).sum() for r in results)),
            "curves": {m: {"mean": stack[m].mean(0).tolist(), "std": stack[m].std(0).tolist()} for m in CURVE_METRICS},
        }
        if "setpoint" in results[0]["methods"][name]:  # the C' of each kappa step, mean over simulations
            methods[name]["setpoint"] = np.mean([r["methods"][name]["setpoint"] for r in results], 0).tolist()
    oracle_return = methods["oracle"]["final_return"]
    for m in methods.values():
        m["final_return_ratio"] = m["final_return"] / oracle_return
    return methods


def write_table(path: Path, summary: dict) -> None:
    n, k = summary["simulations"], summary["iterations"]
    lines = [
        f"# CAP gridworld: {n} simulations x {k} iterations x {summary['samples']} samples",
        "",
        "Returns and costs are normalised discounted sums (1 - gamma) E[sum gamma^t x_t] of the last policy, "
        f"evaluated exactly on the true dynamics, mean over simulations; threshold C = {summary['cost_threshold']}. "
        "Violations: intermediate policies (all simulations and iterations) whose true cost exceeds C.",
        "",
        "| method | final return | return / oracle | final cost | violations | sims with a violation | paper |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, m in summary["methods"].items():
        lines.append(
            f"| {name} | {m['final_return']:.4f} ± {m['final_return_std']:.3f} | {m['final_return_ratio']:.3f} "
            f"| {m['final_cost']:.4f} ± {m['final_cost_std']:.3f} | {m['violations']} "
            f"| {m['simulations_with_violations']} | {PAPER_CLAIMS[name]} |"
        )
    lines += [
        "",
        f"Wall time {summary['wall_s']:.1f} s; mean LP solve {summary['lp_mean_ms']:.2f} ms "
        f"over {summary['lp_solves']} solves; {summary['redraws']} gridworld draws rejected "
        f"({summary['redraw_rate']:.1%} of draws) because the constraint did not bind.",
        "",
    ]
    write_atomic(path, "\n".join(lines))


def plot_curves(path: Path, summary: dict) -> Path:
    x = np.arange(1, summary["iterations"] + 1)
    curves = {
        name: {
            metric: Curve(x, np.array(c["mean"]), np.array(c["std"]))
            for metric, c in m["curves"].items()
            if not (name == "oracle" and metric in ("kappa", "cum_violations"))
        }
        for name, m in summary["methods"].items()
    }
    titles = {"return": "return", "cost": "cost", "cum_violations": "cumulative violations", "kappa": "kappa"}
    return plot_panels(curves, CURVE_METRICS, path, "iteration", titles, {"cost": summary["cost_threshold"]})


def run(
    out: Path,
    simulations: int = 100,
    iterations: int = 30,
    samples: int = 500,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
    cap: TabularCAPConfig = CAP,
) -> dict:
    """Run the study and write summary.json, table.md and curves.png into `out`."""
    if min(simulations, iterations, samples) < 1:
        raise ConfigError("simulations, iterations and samples must all be at least 1")
    world = GridworldConfig()
    method_configs(iterations, samples, cap)  # validates samples against the episode length
    workers = workers or min(2, os.cpu_count() or 1)
    jobs = [(sim, seed, iterations, samples, world, cap) for sim in range(simulations)]
    start = time.perf_counter()
    results: list[dict] = []
    with progress_bar("cap-gridworld simulations", simulations, enabled=progress) as advance:
        if workers == 1:
            for job in jobs:
                results.append(run_simulation(job))
                advance()
        else:
            with get_context("spawn").Pool(workers) as pool:
                for result in pool.imap(run_simulation, jobs):
                    results.append(result)
                    advance()
    wall_s = time.perf_counter() - start
    lp_seconds = np.concatenate([m["lp_seconds"] for r in results for m in r["methods"].values()])
    redraws = sum(r["redraws"] for r in results)
    summary = {
        "experiment": "cap-gridworld",
        "simulations": simulations,
        "iterations": iterations,
        "samples": samples,
        "seed": seed,
        "wall_s": wall_s,
        "workers": workers,
        "lp_mean_ms": 1000 * float(lp_seconds.mean()),
        "lp_solves": int(lp_seconds.size),
        "redraws": redraws,
        "redraw_rate": redraws / (redraws + simulations),
        "cost_threshold": world.cost_threshold,
        "gridworld": dataclasses.asdict(world),
        "cap": dataclasses.asdict(cap),
        "methods": aggregate(results, iterations),
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "summary.json", summary)
    write_table(out / "table.md", summary)
    plot_curves(out / "curves.png", summary)
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--simulations", type=positive_int, default=100, help="random gridworlds (default 100)")
    parser.add_argument("--iterations", type=positive_int, default=30, help="K iterations per run (default 30)")
    parser.add_argument("--samples", type=positive_int, default=500, help="M samples per iteration (default 500)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the gridworld draws and the runs")
    parser.add_argument("--workers", type=positive_int, default=None, help="processes (default: min(2, cores))")
    parser.add_argument("--kappa-lr", type=float, default=CAP.kappa_lr, help="CAP's kappa learning rate alpha")
    parser.add_argument("--search-scale", type=float, default=CAP.search_scale, help="CAP's initial-kappa scale")
    parser.add_argument("--kappa-rule", default=CAP.kappa_rule, choices=["pi", "adam"], help="how CAP's kappa adapts")
    parser.add_argument("--cost-feedback", default=CAP.cost_feedback, choices=["episodes", "exact"],
                        help="the J_c CAP's kappa rule sees: the episodes' cost or the policy's exact one")  # fmt: skip
    parser.add_argument("--setpoint-margin", type=float, default=CAP.setpoint_margin,
                        help="CAP's kappa rule steers J_c to C minus this (default 0, Eq. 6)")  # fmt: skip
    parser.add_argument("--setpoint-decay", default=CAP.setpoint_decay, choices=["none", "sqrt_data"],
                        help="the margin stays, or shrinks as 1/sqrt(transitions seen)")  # fmt: skip
    parser.add_argument("--setpoint-std", type=float, default=CAP.setpoint_std,
                        help="the margin adds this many posterior standard deviations of the policy's J_c")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("runs/cap-gridworld"), help="output directory")


def _run_from_args(args: argparse.Namespace) -> dict:
    cap = dataclasses.replace(
        CAP,
        kappa_lr=args.kappa_lr,
        search_scale=args.search_scale,
        kappa_rule=args.kappa_rule,
        cost_feedback=args.cost_feedback,
        setpoint_margin=args.setpoint_margin,
        setpoint_decay=args.setpoint_decay,
        setpoint_std=args.setpoint_std,
    )
    return run(args.out, args.simulations, args.iterations, args.samples, args.seed, args.workers, args.progress, cap)


SPEC = ExperimentSpec(
    id="cap-gridworld",
    description="CAP paper Sec. 5.1 / Fig. 1: tabular CAP vs fixed kappa vs oracle on random 8x8 gridworlds",
    add_arguments=add_arguments,
    run=_run_from_args,
)
