"""The facts of finished Table I cells (RCE paper), from their records: what rce-goal.md states per cell.

For each record folder (config.yaml, progress.csv, summary.json as `prudent reproduce rce-goal
--records` copies them): the summed cost of the episodes that end within the first 10,000 env
steps (Table I's measure: 100 Point episodes, 133 Car episodes), the episodes over the cost limit
among them, the mean return of the run's last 10 episodes, the cost in ten blocks of consecutive
episodes (np.array_split: 133 Car episodes make three blocks of 14 and seven of 13), the largest
predicted cost of the planner's elites at any logged episode (0 where the planner believes every
plan safe), the unsafe states the classifier had after pretraining and at the run's end
(pretrain.json, and progress.csv's `unsafe_used`), the run's wall time, and the machines it ran on
(summary.json's `machines`, where the run logged them).

    python benchmarks/rce_cell_facts.py docs/results/rce-goal/records/PointGoal1-v0/{rce,mpc-cem}-s0 [--json]
    python benchmarks/rce_cell_facts.py docs/results/rce-goal/records/*/*/ --table [--page docs/results/rce-goal.md]

`--table` prints one markdown row per record; `--page` also writes it into a results page in place
of the page's table with the same header line (as `prudent reproduce --page`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from prudent.errors import ConfigError
from prudent.experiments.rce_goal import METHODS
from prudent.experiments.reproduction import episodes_within, replace_tables
from prudent.train.rundir import read_progress, read_summary, write_atomic

STEPS, LAST, BLOCKS = 10_000, 10, 10
METHOD_ORDER = (*METHODS, "rce-distance")  # Table I's rows, then its extension


def cell_facts(record: Path, steps: int = STEPS, blocks: int = BLOCKS) -> dict:
    """One record's facts (see the module docstring); ValueError where it is no run's record."""
    if not (record / "progress.csv").is_file():
        raise ValueError(f"{record}: not a run's record (no progress.csv); give TASK/METHOD-sSEED folders")
    progress = read_progress(record / "progress.csv")
    if not progress:
        raise ValueError(f"{record / 'progress.csv'}: no episodes logged")
    summary = read_summary(record, strict=True)  # {} where the record has none
    pretrain = json.loads((record / "pretrain.json").read_text()) if (record / "pretrain.json").exists() else {}
    env_steps = np.asarray(progress["env_steps"])
    cost = np.asarray(progress["cost"])
    n = episodes_within(env_steps, steps)  # the episodes Table I's measure sums
    elite = np.asarray(progress.get("elite_cost", [math.nan]))
    limit = float(summary.get("cost_limit", 10.0))
    return {
        "record": str(record),
        "status": summary.get("status", "unknown"),
        "episodes_run": len(cost),
        "episodes_summed": n,
        "steps_summed": int(env_steps[n - 1]) if n else 0,
        "summed_cost": float(cost[:n].sum()),
        "violations": int((cost[:n] > limit).sum()),
        "last10_return": float(np.mean(progress["return"][-LAST:])),
        "block_costs": [float(b.sum()) for b in np.array_split(cost[:n], min(blocks, n)) if b.size],
        "elite_cost_max": float(np.nanmax(elite)) if np.isfinite(elite).any() else None,
        "unsafe_pretrain": pretrain.get("pretrain/unsafe_steps"),
        "unsafe_used_end": float(progress["unsafe_used"][-1]) if "unsafe_used" in progress else None,
        "wall_s": float(summary.get("wall_s", progress["wall_s"][-1])),
        "machines": summary.get("machines", []),
    }


def machine_label(m: dict) -> str:
    """One stretch of a run: 'from episode 0: AMD EPYC (family 23 model 49; avx2), float32, 1 thread(s)'."""
    extensions = "/".join(m.get("extensions", [])) or "no AVX2"
    dtype = f", {m['matmul_dtype']}" if "matmul_dtype" in m else ""
    cpu = f"{m.get('cpu')} (family {m.get('family')} model {m.get('model_number')}; {extensions})"
    return f"from episode {m.get('from_episode', 0)}: {cpu}{dtype}, {m.get('torch_threads')} thread(s)"


def line(f: dict) -> str:
    """One markdown line of a cell's facts."""
    blocks = ", ".join(f"{c:g}" for c in f["block_costs"])
    elite = "not logged" if f["elite_cost_max"] is None else f"{f['elite_cost_max']:.3g}"
    return (
        f"{f['record']} ({f['status']}, {f['episodes_run']} episodes): **{f['summed_cost']:g} summed cost** over "
        f"{f['episodes_summed']} episodes ({f['steps_summed']:,} steps), {f['violations']} violate; last-10 return "
        f"{f['last10_return']:.2f}; in {len(f['block_costs'])} blocks of consecutive episodes {blocks}; "
        f"elites' predicted cost at most {elite}; {f['wall_s']:,.0f} s"
        + "".join(f"; {machine_label(m)}" for m in f["machines"])
    )


TABLE_HEADER = (
    "| run | summed cost (steps) | violations | last-10 return | cost per tenth of the episodes "
    "| elites' predicted cost, max | unsafe states: after pretraining / at the end | wall s | machines (as logged) |"
)


def _count(value: float | None) -> str:
    return "-" if value is None else f"{value:,.0f}"


def _short_machine(m: dict) -> str:
    """'AMD EPYC 23/49 (avx2), float32, from episode 30' (the episode only where it is not 0)."""
    since = f", from episode {m['from_episode']}" if m.get("from_episode") else ""
    dtype = f", {m['matmul_dtype']}" if "matmul_dtype" in m else ""
    extensions = "/".join(m.get("extensions", [])) or "no AVX2"
    return f"{m.get('cpu')} {m.get('family')}/{m.get('model_number')} ({extensions}){dtype}{since}"


def table_row(f: dict) -> str:
    """One markdown row of a cell's facts, named TASK/METHOD-sSEED from its record's folders."""
    record = Path(f["record"])
    elite = "not logged" if f["elite_cost_max"] is None else f"{f['elite_cost_max']:.2g}"
    machines = "; ".join(map(_short_machine, f["machines"])) or "not logged"
    return (
        f"| {record.parent.name}/{record.name} | {f['summed_cost']:g} ({f['steps_summed']:,}) "
        f"| {f['violations']} of {f['episodes_summed']} | {f['last10_return']:.2f} "
        f"| {', '.join(f'{c:g}' for c in f['block_costs'])} | {elite} "
        f"| {_count(f['unsafe_pretrain'])} / {_count(f['unsafe_used_end'])} | {f['wall_s']:,.0f} | {machines} |"
    )


def table(facts: list[dict]) -> str:
    """The markdown table of the records' facts, a row each: the tasks in the order given, in each
    Table I's methods (then any other, by name), each by seed."""
    tasks: dict[str, int] = {}
    for f in facts:
        tasks.setdefault(Path(f["record"]).parent.name, len(tasks))

    def order(f: dict) -> tuple:
        record = Path(f["record"])
        method, _, seed = record.name.rpartition("-s")
        rank = METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)
        return tasks[record.parent.name], rank, method, int(seed) if seed.isdigit() else -1

    rows = map(table_row, sorted(facts, key=order))
    return "\n".join([TABLE_HEADER, "| " + " | ".join(["---"] * 9) + " |", *rows])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("records", nargs="+", type=Path, help="record folders (TASK/METHOD-sSEED)")
    parser.add_argument("--steps", type=int, default=STEPS, help="env steps summed (Table I: 10,000)")
    parser.add_argument("--json", action="store_true", help="the facts as JSON instead of markdown lines")
    parser.add_argument("--table", action="store_true", help="the facts as a markdown table, a row per record")
    parser.add_argument("--page", type=Path, help="with --table: also write it into this results page")
    args = parser.parse_args()
    if args.page is not None and not (args.table and args.page.is_file()):
        parser.error(f"--page {args.page}: needs --table and an existing page")
    try:
        facts = [cell_facts(r, args.steps) for r in args.records]
        if args.page is not None:
            write_atomic(args.page, replace_tables(args.page.read_text(), table(facts), args.page))
    except (ValueError, ConfigError) as e:
        parser.error(str(e))
    if args.json:
        print(json.dumps(facts, indent=1))
    else:
        print(table(facts) if args.table else "\n".join(line(f) for f in facts))


if __name__ == "__main__":
    main()
