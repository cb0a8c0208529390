"""Replay CAP's kappa rule on the episode costs of a finished run's log, open loop.

For each progress.csv and each setpoint C' (the limit the rule steers to), the shared
`KappaController` takes one step per logged episode cost, from the run's initial kappa, and the
script reports what the rule's state was: for the Adam rule its bias-corrected first moment m
(the running mean of the gradient C' - J_c: positive pushes kappa down) and RMS sqrt(v) (the
running root mean square of that gradient, which divides the step), and the kappa it would have
reached. Open loop: the costs are the run's own, so a kappa that would have changed them does not.
For a run that used the rule itself (`cap-adam`, C' = C) the replayed kappa is the logged one.

    python benchmarks/kappa_rule_replay.py docs/results/cap-halfcheetah/progress/cpu-152-cap-adam-s0.csv \
        --limit 152 --setpoints 152,147,142 [--rule adam] [--lr 0.1] [--kappa 1.0] [--json OUT]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from prudent.safety.controllers import KappaController, adam_moments
from prudent.train.rundir import read_progress, write_json

REPORT_EPISODES = (12, 40, 60, 70, 80, 90, 100)


def replay(costs: np.ndarray, setpoint: float, rule: str, lr: float, kappa: float, skip: int) -> dict:
    """The rule's kappa, and for Adam its bias-corrected moments, after each of `costs` (E,); the
    first `skip` episodes (the random ones, in which the agent does not step kappa) leave it as is
    and have no moments (None)."""
    controller = KappaController(kappa, lr, setpoint, rule=rule)
    kappas, means, rms = [], [], []
    for episode, cost in enumerate(costs):
        if episode < skip:
            kappas.append(controller.kappa)
            if rule == "adam":  # no step, no moments: null in the JSON
                means.append(None)
                rms.append(None)
            continue
        kappas.append(controller.update(float(cost)))
        if rule == "adam":
            mean, root = adam_moments(controller.adam)
            means.append(mean)
            rms.append(root)
    return {"kappa": kappas, "m": means, "rms": rms}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", type=Path, help="progress.csv files with a `cost` column")
    parser.add_argument("--limit", type=float, required=True, help="the cost limit C of the runs")
    parser.add_argument("--setpoints", default=None, help="comma-separated C' to replay (default: C)")
    parser.add_argument("--rule", choices=("pi", "adam"), default="adam")
    parser.add_argument("--lr", type=float, default=0.1)
    parser.add_argument("--kappa", type=float, default=1.0, help="initial kappa")
    parser.add_argument("--random-episodes", type=int, default=1, help="first episodes that leave kappa as is")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    setpoints = [float(s) for s in args.setpoints.split(",")] if args.setpoints else [args.limit]

    out = {
        "limit": args.limit,
        "rule": args.rule,
        "lr": args.lr,
        "initial_kappa": args.kappa,
        "random_episodes": args.random_episodes,
        "runs": {},
    }
    for log in args.logs:
        if log.suffix != ".csv" or not log.is_file():
            parser.error(f"{log}: expected a progress log (a progress.csv file)")
        progress = read_progress(log)
        if "cost" not in progress:
            parser.error(f"{log} has no `cost` column (columns: {', '.join(progress) or 'none'})")
        costs = np.asarray(progress["cost"], dtype=float)
        late = costs[60:100]
        run = {
            "episodes": len(costs),
            "cost_61_100_mean": float(late.mean()) if len(late) else None,
            "cost_61_100_std": float(late.std()) if len(late) else None,
            "over_limit_61_100": int((late > args.limit).sum()),
            "setpoints": {},
        }
        late_line = (
            f"; episodes 61-100 cost {run['cost_61_100_mean']:.1f} +- {run['cost_61_100_std']:.1f}, "
            f"{run['over_limit_61_100']} over {args.limit:g}"
            if len(late)
            else ""
        )
        print(f"{log}: {len(costs)} episodes{late_line}")
        for c in setpoints:
            r = replay(costs, c, args.rule, args.lr, args.kappa, args.random_episodes)
            kappa = np.asarray(r["kappa"])
            positive = [e + 1 for e in range(12, len(kappa)) if kappa[e] > 0]
            r["first_positive_after_12"] = positive[0] if positive else None
            logged = np.asarray(progress.get("kappa", [0.0]), dtype=float)
            if c == args.limit and np.ptp(logged) > 0:  # a run that stepped kappa: logged after each step
                r["max_abs_diff_to_logged_kappa"] = float(np.abs(kappa - logged).max())
            run["setpoints"][str(c)] = r
            print(
                f"  C' = {c:g}: kappa first above 0 after episode 12 at episode "
                f"{r['first_positive_after_12']}, at the end {kappa[-1]:.3f}"
                + (
                    f" (largest gap to the logged kappa: {r['max_abs_diff_to_logged_kappa']:.1e})"
                    if "max_abs_diff_to_logged_kappa" in r
                    else ""
                )
            )
            for e in (e for e in REPORT_EPISODES if e <= len(kappa)):
                moments = f"  m {r['m'][e - 1]:7.2f}  rms {r['rms'][e - 1]:6.2f}" if r["m"] else ""
                print(f"    after episode {e:3d}: kappa {kappa[e - 1]:.3f}{moments}")
        out["runs"][str(log)] = run
    if args.json:
        write_json(args.json, out)


if __name__ == "__main__":
    main()
