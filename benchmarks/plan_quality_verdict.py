"""Judge the options of fixed-state plan-quality studies by the written rules, from their JSON files.

Reads the files `bench_plan_quality.py --fixed-states --json F` writes, recomputes every option's
paired figures from its per-state plans against the reference's (so files from before a figure
was added are judged alike), and prints, per option, the verdict of each rule in
`bench_plan_quality.RULES` with its reason. The cost threshold comes from the file (files
written since it was stored) or from `--threshold`.

    python benchmarks/plan_quality_verdict.py docs/results/raw/plan-quality-fixed-states-b-cap-report3.json
    python benchmarks/plan_quality_verdict.py OLD.json --threshold 152 --rules feasible-first
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bench_plan_quality import RULES, first_rerun, paired_figures, seed_mean_verdict, verdict


def judge_study(study: dict, rules: list[str], threshold: float | None = None) -> list[dict]:
    """One row per (task, option, rule) of a fixed-state study: the option's paired figures
    against the reference, the verdict and its reason. The reference's first rerun is the bar; the
    rule seed-mean judges each option by its rows over the study's rerun seeds (an option's own
    reruns, `OPTION, seed k`, are judged by the other rules as rows of their own)."""
    if study.get("measure") != "plans at fixed states":
        raise ValueError("an episode study; the rules judge --fixed-states studies only")
    if "seed-mean" in rules and not study.get("rerun_options"):
        if rules == ["seed-mean"]:
            raise ValueError("the rule seed-mean needs a study run with --rerun-options")
        rules = [r for r in rules if r != "seed-mean"]  # the default rules on a file from before it
    rows = []
    for task, options in study["tasks"].items():
        limit = study.get("thresholds", {}).get(task, threshold)
        if limit is None:
            raise ValueError(f"{task}: the file stores no cost threshold; pass --threshold")
        base = options["paper"]
        rerun_name = first_rerun(study)
        if rerun_name not in options:
            raise ValueError(f"{task}: no reference rerun {rerun_name!r} in the file")

        figures = {
            name: paired_figures(
                o["planned_return"], o["planned_cost"], base["planned_return"], base["planned_cost"], limit
            )
            for name, o in options.items()
        }
        rerun = figures[rerun_name]
        seeds = study.get("rerun_seeds", [1])
        reruns = {n for n in options for k in seeds if n.endswith(f", seed {k}")}
        for name, f in figures.items():
            if name == "paper":
                continue
            for rule in rules:
                if rule != "seed-mean":
                    passed, reason = verdict(f, rerun, rule)
                elif name in reruns:
                    continue  # a row of the reference's or an option's reruns, judged with its option
                else:
                    passed, reason = seed_mean_verdict(options, name, seeds, limit)
                rows.append({"task": task, "option": name, "rule": rule, "passes": passed, "reason": reason, **f})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("studies", nargs="+", type=Path, help="JSON files of bench_plan_quality.py --fixed-states")
    parser.add_argument("--rules", default=",".join(RULES), help=f"comma-separated, of: {', '.join(RULES)}")
    parser.add_argument("--threshold", type=float, help="the cost threshold, for files that do not store it")
    args = parser.parse_args()
    rules = [r for r in args.rules.split(",") if r]
    unknown = [r for r in rules if r not in RULES]
    if unknown or not rules:
        parser.error(f"unknown rule(s) {unknown}; valid: {', '.join(RULES)}")
    for path in args.studies:
        try:
            rows = judge_study(json.loads(path.read_text()), rules, args.threshold)
        except (OSError, ValueError, KeyError) as err:
            raise SystemExit(f"{path}: {err}") from err
        print(f"## {path}\n")
        print("| option | rule | verdict | feasible | lost | gained | both feasible | reason |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- |")
        for r in rows:
            print(
                f"| {r['option']} | {r['rule']} | {'passes' if r['passes'] else 'fails'} | "
                f"{round(r['feasible'] * r['states'])} of {r['states']} | {r['lost_feasibility']} | "
                f"{r['gained_feasibility']} | {r['both_feasible']} | {r['reason']} |"
            )
        print()
    for rule in rules:
        print(f"- {rule}: {RULES[rule]}")


if __name__ == "__main__":
    main()
