"""Plot fixed-state plan-quality studies: each option's planned return against its planning work.

Reads the JSON files written by `bench_plan_quality.py --fixed-states --json F` and draws one panel
per file: x is the option's model FLOPs per decision over the reference planner's (log scale), y
its mean planned return over the reference's, both from the same run. A filled marker keeps
feasibility at least as well as the reference's rerun (lost at no more states); an open one does
not (constrained planners only). The shaded band is the rule's -1% of the reference's return.

    python benchmarks/plot_plan_quality.py docs/results/raw/plan-quality-fixed-states-a-cap.json \
        docs/results/raw/plan-quality-fixed-states-b-cap.json --out docs/results/plan-quality-fixed-states.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from bench_plan_quality import RERUN, first_rerun


def study_points(path: Path) -> tuple[str, list[dict]]:
    """The panel title and one point per option (the reference's rerun included) of one study file."""
    try:
        study = json.loads(path.read_text())
        (planner,) = study["planner"]
        ((task, options),) = study["tasks"].items()
        base = options["paper"]
    except (OSError, ValueError, KeyError) as err:
        raise SystemExit(f"{path}: not a one-task study of bench_plan_quality.py --fixed-states ({err!r})") from err
    if "return_vs_paper" not in base:
        raise SystemExit(f"{path}: an episode study; this plots --fixed-states studies only")
    allowed = options[first_rerun(study)].get("lost_feasibility")  # the bar: the first rerun's lost states
    points = []
    for name, m in options.items():
        if name == "paper":
            continue
        lost = m.get("lost_feasibility")
        points.append(
            {
                "name": name,
                "flops": m["gflop"] / base["gflop"],
                "return": m["return_vs_paper"],
                "speed_up": base["plan_s"] / m["plan_s"],
                "keeps_feasibility": lost is None or allowed is None or lost <= allowed,
            }
        )
    model = Path(study["model"]).name
    title = (
        f"{task}, size {planner}, model {model}: {base['states']} states from {study['eval_seed']} ({study['date']})"
    )
    return title, points


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", type=Path, nargs="+", help="JSON files of bench_plan_quality.py --fixed-states")
    parser.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    parser.add_argument("--columns", type=int, default=4, help="panels per row")
    args = parser.parse_args()
    if args.columns < 1:
        parser.error(f"--columns must be at least 1, got {args.columns}")
    panels = [study_points(p) for p in args.studies]
    cols = min(args.columns, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.2 * rows), squeeze=False)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax, (title, points) in zip(axes.flat, panels, strict=False):
        ax.axhspan(0.99, 1.0, color="0.9", label="within -1% of the reference")
        ax.axhline(1.0, color="0.5", lw=0.8)
        ax.axvline(1.0, color="0.5", lw=0.8)
        for p in points:
            rerun = p["name"].startswith(RERUN)
            ax.scatter(
                p["flops"],
                p["return"],
                s=40,
                marker="s" if rerun else "o",
                facecolors=("C1" if rerun else "C0") if p["keeps_feasibility"] else "none",
                edgecolors="C1" if rerun else "C0",
            )
            label = "reference, rerun" if rerun else f"{p['name']} ({p['speed_up']:.1f}x)"
            ax.annotate(label, (p["flops"], p["return"]), xytext=(4, 3), textcoords="offset points", fontsize=7)
        ax.set_xscale("log")
        ax.set_xlabel("model FLOPs per decision / the reference's")
        ax.set_ylabel("mean planned return / the reference's")
        ax.set_title(title, fontsize=9)
    axes[0][0].legend(loc="best", fontsize=7)
    fig.suptitle("Plan quality at fixed states (open: feasibility lost at more states than a rerun)", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
