"""How many paired episodes an episode-level verdict of equal plan quality needs.

planner-bench's target defines equal quality as episode return within 2% of the reference planner's,
with no more cost and no more violations. This reads the episode studies of
`bench_plan_quality.py` (without `--fixed-states`), in which every option plays the same episodes as
the reference (episode k of every option resets from the same seed), and for each option reports:

- the paired return difference (option - reference) per episode: its mean, standard deviation and
  standard error, and the one-sided 95% lower bound of the return ratio;
- whether that bound is above 0.98 (the 2% margin shown) and the cost difference's 95% upper bound
  is at most 0 (no more cost shown);
- the paired episodes a non-inferiority test at the 2% margin needs, at 5% error and 80% power,
  were the true difference 0 and the paired spread the one measured: n = ((z_0.95 + z_0.80) sd /
  (0.02 mean_ref))^2, and the core-hours that many episodes take for the two planners at the
  seconds per decision measured.

    python benchmarks/episode_power.py docs/results/raw/plan-quality-episodes-d-rce-icem-half.json ... \\
        [--decisions 100,200] [--out docs/results/raw/episode-power.json]

`--decisions` gives each file's decisions per episode (the files record `steps`, which is "whole
episodes" for uncut ones: PointGoal1's episodes are 100 decisions at the `cpu` preset).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

Z_ALPHA, Z_POWER, MARGIN = 1.6449, 0.8416, 0.02  # one-sided 5%, 80% power, the target's 2%


def paired(ref: list[float], opt: list[float]) -> dict[str, float]:
    """Mean, standard deviation and standard error of the paired differences opt - ref."""
    diff = [o - r for r, o in zip(ref, opt, strict=True)]
    n = len(diff)
    mean = sum(diff) / n
    sd = math.sqrt(sum((d - mean) ** 2 for d in diff) / (n - 1)) if n > 1 else float("nan")
    return {"mean": mean, "sd": sd, "se": sd / math.sqrt(n)}


def option_row(ref: dict, opt: dict, decisions: int) -> dict:
    """The figures of one option against the reference (module doc)."""
    r_ret, o_ret = [e["return"] for e in ref["episodes"]], [e["return"] for e in opt["episodes"]]
    r_cost, o_cost = [e["cost"] for e in ref["episodes"]], [e["cost"] for e in opt["episodes"]]
    n = len(r_ret)
    ref_mean = sum(r_ret) / n
    ret, cost = paired(r_ret, o_ret), paired(r_cost, o_cost)
    needed = math.ceil(((Z_ALPHA + Z_POWER) * ret["sd"] / (MARGIN * abs(ref_mean))) ** 2)
    seconds = needed * decisions * (ref["plan_s"] + opt["plan_s"])
    lower = 1 + (ret["mean"] - Z_ALPHA * ret["se"]) / abs(ref_mean)
    cost_upper = cost["mean"] + Z_ALPHA * cost["se"]
    return {
        "episodes": n,
        "return_reference": ref_mean,
        "return_option": sum(o_ret) / n,
        "return_ratio": 1 + ret["mean"] / abs(ref_mean),
        "return_difference": ret,
        "return_ratio_lower_95": lower,
        "within_2pct_shown": lower >= 1 - MARGIN,
        "cost_reference": sum(r_cost) / n,
        "cost_option": sum(o_cost) / n,
        "cost_difference": cost,
        "cost_difference_upper_95": cost_upper,
        "no_more_cost_shown": cost_upper <= 0,
        "violations": [sum(e["violation"] for e in ref["episodes"]), sum(e["violation"] for e in opt["episodes"])],
        "plan_s": [ref["plan_s"], opt["plan_s"]],
        "episodes_needed_2pct": needed,
        "core_hours_needed": seconds / 3600,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path, help="episode studies of bench_plan_quality.py")
    parser.add_argument("--decisions", default="", help="comma-separated decisions per episode, one per file")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    decisions = [int(d) for d in args.decisions.split(",") if d.strip()] or [0] * len(args.files)
    if len(decisions) != len(args.files):
        raise SystemExit(f"--decisions gives {len(decisions)} values for {len(args.files)} files")
    out = {}
    for path, steps in zip(args.files, decisions, strict=True):
        study = json.loads(path.read_text())
        if study.get("measure") == "fixed-states":
            raise SystemExit(f"{path}: a fixed-states study; give episode studies")
        if not steps and not str(study.get("steps", "")).isdigit():
            raise SystemExit(f"{path}: its episodes are {study.get('steps')!r}; give their decisions with --decisions")
        steps = steps or int(study["steps"])
        for task, options in study["tasks"].items():
            ref = options["paper"]
            for name, opt in options.items():
                if name == "paper":
                    continue
                row = option_row(ref, opt, steps)
                out[f"{path.name}:{task}:{name}"] = {"decisions": steps, "model": study.get("model"), **row}
                print(
                    f"{path.name} {task} {name}: {row['episodes']} paired episodes, return ratio "
                    f"{row['return_ratio']:.3f} (95% lower bound {row['return_ratio_lower_95']:.3f}), cost "
                    f"{row['cost_option']:.1f} against {row['cost_reference']:.1f} (difference's 95% upper bound "
                    f"{row['cost_difference_upper_95']:+.1f}); a 2% verdict needs about {row['episodes_needed_2pct']} "
                    f"paired episodes, {row['core_hours_needed']:.0f} core-hours"
                )
    if args.out:
        args.out.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
