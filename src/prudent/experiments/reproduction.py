"""A reproduction as a declaration, and the one runner that turns it into runs, a summary, a table
and figures.

A `Reproduction` names its methods (an algorithm and overrides each), its tasks, seeds and
budget, its presets, the measures each (task, method) gets from its runs, the columns its curves
draw, and a function that writes its table's lines from the summary (the paper's figures beside
ours). `run` builds one job per (task, method, seed), each an ordinary `prudent train` run under
OUT/runs/[TASK/]METHOD-sSEED (finished runs are kept, interrupted ones resumed: see
`prudent.experiments.sweep`), and writes:
- summary.json: the invocation (tasks, methods, seeds, budgets, preset, overrides per method,
  workers, wall time, the cost limit the runs were scored under) and `results[task][method]`, the
  declared measures and the mean and std curves over seeds;
- table.md, from the declaration's `table`;
- curves.png (curves-TASK.png per task when there are several).

Every reproduction takes `--methods` (alias `--algos`), `--tasks` (alias `--env`), `--seeds`,
`--episodes` (every run's; without it the declaration's `task_episodes` per task, e.g. rce-goal's
runs hold each task's first 10,000 steps, else its `episodes`), `--workers`, `--set` and
`--out`, `--preset` / `--mf-episodes` and `--mf-steps` where it has presets / model-free methods,
the backend's options, `--summary-only` (run nothing: the
summary and table of the runs as they stand, e.g. while they are still running), `--partial`
(with `--summary-only`: each cell over the seeds whose runs have started; tables that say so name
them, e.g. rce-goal's), `--first-episodes N` (measure every run at its first N episodes: runs of
different lengths compared at one budget, e.g. an ablation beside longer runs) and
`--first-steps N` (the same cut by real env steps: each run up to the episode that reaches N, as
`max_env_steps` ends a run; for tasks whose episodes end early) and `--records DIR` (copy each
measured run's text record, without its checkpoints, to DIR as each run ends: a folder small
enough to commit, from which `--summary-only --records DIR --from-records` rebuilds the summary,
table and figures; a run whose record there is finished is not run again where its run folder is
missing, e.g. on a new machine, and its record is measured in its place) and `--page FILE` (write
the table into a results page too, in place of its table with the same header line).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from itertools import groupby
from pathlib import Path
from typing import Any

import numpy as np

from prudent.config import load_yaml, nonnegative_int, positive_int
from prudent.errors import ConfigError
from prudent.experiments import ExperimentSpec
from prudent.experiments.sweep import (
    add_sweep_arguments,
    backend_from_args,
    check_choices,
    curve_stats,
    job_done,
    mean_plan_seconds,
    plot_curves,
    run_jobs,
    runs_cost_limits,
    seed_list,
    settings_differences,
    sweep_overrides,
    trailing_mean,
)
from prudent.plotting import is_cumulative
from prudent.train.rundir import RECORD_FILES, copy_record, read_progress, write_atomic, write_json


@dataclass(frozen=True)
class Method:
    """A method of a reproduction: an algorithm id and its overrides over the algorithm's preset.
    A model-free method runs for `--mf-episodes` (and at most `--mf-steps` env steps) and gets only
    its own entry of the reproduction's preset (not the "all" entry, which sizes the model-based
    methods)."""

    algo: str
    overrides: tuple[str, ...] = ()
    model_free: bool = False
    task_overrides: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # after `overrides`, per task


@dataclass
class Runs:
    """The runs of one (task, method) over seeds: progress columns cut to their common length,
    stacked (seeds, episodes), and the raw columns of each run."""

    columns: dict[str, np.ndarray]
    raw: list[dict[str, list[float]]]
    dirs: list[Path]
    task: str

    @property
    def episodes(self) -> int:
        return self.columns["return"].shape[1]


Measure = Callable[[Runs], Any]


# ----- measures a declaration composes -----------------------------------------------------------
def last_mean(column: str, n: int) -> Measure:
    """Mean over seeds of the last n episodes of `column`."""
    return lambda r: float(r.columns[column][:, -n:].mean())


def last_mean_per_seed(column: str, n: int) -> Measure:
    return lambda r: r.columns[column][:, -n:].mean(1).tolist()


def final(column: str) -> Measure:
    """Mean over seeds of `column` at the last episode (cumulative counts)."""
    return lambda r: float(r.columns[column][:, -1].mean())


def final_per_seed(column: str) -> Measure:
    return lambda r: r.columns[column][:, -1].tolist()


def steps_sum(column: str, steps: int) -> Measure:
    """Mean over seeds of the sum of `column` over the episodes that end within the first `steps`
    environment steps (each run's own episodes: their lengths may differ), or within the steps
    every seed has run where one has run fewer (`steps_summed`), so that each seed sums the same."""
    return lambda r: float(np.mean(steps_sum_per_seed(column, steps)(r)))


def steps_sum_per_seed(column: str, steps: int) -> Measure:
    def per_seed(r: Runs) -> list[float]:
        limit = steps_summed(steps)(r)
        return [float(np.sum(raw[column][: episodes_within(raw["env_steps"], limit)])) for raw in r.raw]

    return per_seed


def episodes_within(env_steps: Sequence[float], steps: int) -> int:
    """How many of a run's episodes end within its first `steps` env steps (`env_steps`: the
    cumulative steps at each episode's end, ascending)."""
    return int(np.searchsorted(np.asarray(env_steps), steps, side="right"))


def steps_summed(steps: int) -> Measure:
    """The environment steps a `steps_sum` covered: the fewest over seeds (at most `steps`)."""
    return lambda r: int(min(max((s for s in raw["env_steps"] if s <= steps), default=0) for raw in r.raw))


def episodes(r: Runs) -> int:
    return r.episodes


def plan_seconds(r: Runs) -> float | None:
    return mean_plan_seconds(r.raw)


def run_wall_seconds(r: Runs) -> float:
    return float(r.columns["wall_s"][:, -1].mean())


@dataclass(frozen=True)
class Reproduction:
    """A reproduction (module docstring). `presets` maps a preset name to overrides for "all"
    methods and per method; `options` adds arguments whose values enter every model-based run as
    overrides (`option_overrides`) and the summary."""

    id: str
    description: str
    methods: Mapping[str, Method]
    default_methods: Sequence[str]
    tasks: Sequence[str]  # the tasks it may run; empty: any registered env
    default_tasks: Sequence[str]
    seeds: int
    episodes: int
    out: str
    measures: Mapping[str, Measure]
    curves: Sequence[str]
    table: Callable[[dict], list[str]]
    presets: Mapping[str, Mapping[str, Sequence[str]]] = field(default_factory=dict)
    default_preset: str | None = None
    mf_episodes: int | None = None
    checkpoint_every: int | None = None  # the model-based methods' (None: their presets')
    mf_checkpoint_every: int = 50
    options: Callable[[argparse.ArgumentParser], None] | None = None
    option_overrides: Callable[[argparse.Namespace], list[str]] | None = None
    option_keys: Sequence[str] = ()
    curve_columns: Callable[[str], Sequence[str]] | None = None  # per method, if not every curve applies
    cost_limit_line: bool = True
    x_axis: str = "episode"  # or "env_steps": the figures' x (then a curve of every entry)
    curve_window: int = 1  # the curves: each run's trailing mean over this many episodes (1: as logged)
    multi_task: bool = False  # runs under runs/TASK/ and a figure per task, however many tasks run
    task_episodes: Mapping[str, int] = field(default_factory=dict)  # without --episodes: per task, else `episodes`
    method_kind: str = "method(s)"  # how errors name the methods

    # ----- the command line -------------------------------------------------------------------
    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        methods, tasks = ", ".join(self.methods), ", ".join(self.tasks) or "any env id (prudent list)"
        parser.add_argument("--methods", "--algos", dest="methods", default=",".join(self.default_methods),
                            help=f"comma-separated: {methods}")  # fmt: skip
        parser.add_argument("--tasks", "--env", dest="tasks", default=",".join(self.default_tasks),
                            help=f"comma-separated: {tasks}")  # fmt: skip
        if self.presets:
            parser.add_argument("--preset", default=self.default_preset, choices=list(self.presets))
        if self.mf_episodes is not None:
            parser.add_argument("--mf-episodes", type=positive_int, default=self.mf_episodes,
                                help="episodes of each model-free run")  # fmt: skip
            parser.add_argument("--mf-steps", type=int, default=0,
                                help="also stop each model-free run at the end of the episode that reaches this many "
                                     "env steps (0: episodes alone; for tasks whose episodes end early)")  # fmt: skip
        if self.options is not None:
            self.options(parser)
        parser.add_argument(
            "--summary-only", action="store_true", help="run nothing: the summary and table of the runs as they stand"
        )
        parser.add_argument("--partial", action="store_true",
                            help="with --summary-only: each (task, method) over the seeds whose runs hold episodes "
                                 "(the table names them), leaving out the runs not started")  # fmt: skip
        parser.add_argument("--records", type=Path, metavar="DIR",
                            help="also copy each measured run's text record (" + ", ".join(RECORD_FILES)
                                 + " where present; no checkpoints) to DIR/[TASK/]METHOD-sSEED as it ends; "
                                   "a run whose record there is finished is not run again: its record "
                                   "is measured")  # fmt: skip
        parser.add_argument("--from-records", action="store_true",
                            help="with --summary-only and --records DIR: the table of the records in DIR, not of "
                                 "the runs under --out")  # fmt: skip
        parser.add_argument("--page", type=Path, metavar="FILE",
                            help="also write each of the table's markdown tables into FILE (a results page) "
                                 "in place of the table there with the same header line")  # fmt: skip
        parser.add_argument("--first-episodes", type=nonnegative_int, default=0, metavar="N",
                            help="measure every run at its first N episodes (0: all it has)")  # fmt: skip
        parser.add_argument("--first-steps", type=nonnegative_int, default=0, metavar="N",
                            help="measure every run up to the episode that reaches N env steps (0: all)")  # fmt: skip
        per_task = ", ".join(f"{n} on {t}" for t, n in self.task_episodes.items())
        episodes_help = f"episodes of every run (default: {per_task}, {self.episodes} on any other task)"
        if self.task_episodes:
            add_sweep_arguments(parser, seeds=self.seeds, episodes=None, out=self.out, episodes_help=episodes_help)
        else:
            add_sweep_arguments(parser, seeds=self.seeds, episodes=self.episodes, out=self.out)

    def reproduce(self, argv: Sequence[str] = (), progress: bool = False) -> dict:
        """Run it from Python with the command line's arguments (`["--seeds", "2", ...]`)."""
        parser = argparse.ArgumentParser(prog=f"prudent reproduce {self.id}")
        self.add_arguments(parser)
        args = parser.parse_args(list(argv))
        args.progress = progress
        return run(self, args)

    def spec(self) -> ExperimentSpec:
        return ExperimentSpec(self.id, self.description, self.add_arguments, lambda args: run(self, args))


def _overrides(rep: Reproduction, args: argparse.Namespace, name: str) -> list[str]:
    """Every run of method `name`: no TensorBoard, its checkpoint interval, the options', the
    preset's (all methods', then its own), the method's own, then the user's `--set`."""
    method = rep.methods[name]
    preset = rep.presets.get(getattr(args, "preset", None), {})
    if method.model_free:
        steps = [f"max_env_steps={args.mf_steps}"] if getattr(args, "mf_steps", 0) else []
        return sweep_overrides(
            [f"checkpoint_every={rep.mf_checkpoint_every}", *steps, *preset.get(name, ()), *args.set]
        )
    options = rep.option_overrides(args) if rep.option_overrides else []
    checkpoint = [f"checkpoint_every={rep.checkpoint_every}"] if rep.checkpoint_every is not None else []
    return sweep_overrides(
        [*checkpoint, *options, *preset.get("all", ()), *preset.get(name, ()), *method.overrides, *args.set]
    )


def _per_task(rep: Reproduction, tasks: Sequence[str]) -> bool:
    return rep.multi_task or len(tasks) > 1


def run_dir(rep: Reproduction, runs: Path, tasks: Sequence[str], task: str, method: str, seed: int) -> Path:
    """RUNS/METHOD-sSEED for a single-task reproduction, RUNS/TASK/METHOD-sSEED otherwise (RUNS: OUT/runs,
    or the --records folder); but where that holds no run and the other layout's folder holds one on
    `task` (made before a task was added to --tasks, or dropped from it), that one."""
    flat, nested = runs / f"{method}-s{seed}", runs / task / f"{method}-s{seed}"
    path, other = (nested, flat) if _per_task(rep, tasks) else (flat, nested)
    return other if not _holds_run(path) and _run_env(other) == task else path


def _holds_run(path: Path) -> bool:
    """Whether the folder holds a run (its config.yaml)."""
    return (path / "config.yaml").is_file()


def _run_env(path: Path) -> str | None:
    """The env id in the run's config.yaml; None where the folder holds no run."""
    if not _holds_run(path):
        return None
    env = load_yaml(path / "config.yaml").get("env")
    return env if isinstance(env, str) else None


def model_based_episodes(rep: Reproduction, task: str, episodes: int | None) -> int:
    """Episodes of a model-based run on `task`: `episodes` (--episodes) if given, else the
    declaration's `task_episodes` for the task, else its `episodes`."""
    return episodes or rep.task_episodes.get(task, rep.episodes)


def episode_budgets(
    rep: Reproduction, tasks: Sequence[str], methods: Sequence[str], episodes: int | None, mf_episodes: int | None
) -> dict[tuple[str, str], int]:
    """Episodes of each (task, method)'s runs: `mf_episodes` for the model-free methods of a
    reproduction that gives them their own budget, else `model_based_episodes`."""
    own = {m: rep.mf_episodes is not None and rep.methods[m].model_free for m in methods}
    return {(t, m): mf_episodes if own[m] else model_based_episodes(rep, t, episodes) for t in tasks for m in methods}


def run(rep: Reproduction, args: argparse.Namespace) -> dict:
    """Run (or resume) every job of the reproduction and write its summary, table and figures."""
    from prudent import envs
    from prudent.train.loop import resolve_config

    out = Path(args.out)
    records = _records_folder(args, out)
    if args.page is not None and not args.page.is_file():
        raise ConfigError(f"--page {args.page}: no such file; give the results page whose table this rewrites")
    runs = records if args.from_records else out / "runs"
    seeds = seed_list(args.seeds)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    check_choices(rep.method_kind, methods, list(rep.methods))
    if rep.tasks:
        check_choices("task(s)", tasks, list(rep.tasks))
    for task in tasks:
        envs.spec(task)  # an unknown id names the valid ones
    overrides = {m: _overrides(rep, args, m) for m in methods}
    for m in methods:  # a bad override fails here, before any run
        for task in tasks:
            resolve_config(
                rep.methods[m].algo, task, overrides=[*overrides[m], *rep.methods[m].task_overrides.get(task, ())]
            )
    budget = episode_budgets(rep, tasks, methods, args.episodes, getattr(args, "mf_episodes", None))
    task_budget = {t: model_based_episodes(rep, t, args.episodes) for t in tasks}
    episodes_label = (
        task_budget if len(set(task_budget.values())) > 1 else next(iter(task_budget.values()), rep.episodes)
    )
    task_overrides = {
        (t, m): [*overrides[m], *rep.methods[m].task_overrides.get(t, ())] for t in tasks for m in methods
    }
    jobs = [
        (
            task,
            rep.methods[m].algo,
            seed,
            budget[task, m],
            run_dir(rep, runs, tasks, task, m, seed),
            task_overrides[task, m],
        )
        for seed in seeds
        for task in tasks
        for m in methods
    ]
    if args.partial and not args.summary_only:
        raise ConfigError("--partial summarises runs as they stand: use it with --summary-only")
    wall, missing, recorded = _run_or_summarise(rep, args, jobs, records, runs)
    cut = Cut(args.first_episodes, args.first_steps)
    landed = {  # the seeds each (task, method) is measured over: all of them, but for --partial
        (task, m): [s for s in seeds if run_dir(rep, runs, tasks, task, m, s) not in missing]
        for task in tasks
        for m in methods
    }
    results = {
        task: {
            m: {
                **_measure(
                    rep, [_where(rep, runs, tasks, task, m, s, recorded) for s in landed[task, m]], m, task, cut
                ),
                **({"seeds": landed[task, m]} if args.partial else {}),
            }
            for m in methods
            if landed[task, m]
        }
        for task in tasks
    }
    if args.summary_only and not cut.applies:  # the title says what the runs hold, where less than asked
        model_based = [m for m in methods if rep.mf_episodes is None or not rep.methods[m].model_free]
        held = {
            t: [logged_episodes(_where(rep, runs, tasks, t, m, s, recorded)) for m in model_based for s in landed[t, m]]
            for t in tasks
        }
        episodes_label = held_label(episodes_label, task_budget, {t: held[t] for t in tasks if held[t]})
    jobs = [job for job in jobs if job[4] not in missing]
    if records is not None and not args.from_records:
        for job in jobs:
            if job[4] not in recorded:
                copy_record(job[4], _record_of(job[4], records, runs))
    summary = {
        "experiment": rep.id,
        "x_label": rep.x_axis.replace("_", " "),
        "tasks": tasks,
        "methods": methods,
        "seeds": seeds,
        "episodes": episodes_label,
        **({"model_free_episodes": args.mf_episodes} if rep.mf_episodes is not None else {}),
        **({"model_free_steps": args.mf_steps} if getattr(args, "mf_steps", 0) else {}),
        **({"preset": args.preset} if rep.presets else {}),
        **{key: getattr(args, key) for key in rep.option_keys},
        "overrides": overrides,
        "user_overrides": list(args.set),
        **({"first_episodes": args.first_episodes} if args.first_episodes else {}),
        **({"first_steps": args.first_steps} if args.first_steps else {}),
        **({"partial": True} if args.partial else {}),
        "workers": args.workers,
        "wall_s": wall,
        "cost_limit": _cost_limit([recorded.get(job[4], job[4]) for job in jobs], tasks),
        **({"curve_window": rep.curve_window} if rep.curve_window > 1 else {}),
        "results": results,
    }
    _write_outputs(rep, summary, out, tasks, args.page)
    return summary


def _write_outputs(rep: Reproduction, summary: dict, out: Path, tasks: Sequence[str], page: Path | None) -> None:
    """summary.json, table.md (and the table into `page`), and the curves of each task with results."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "summary.json", summary)
    table = "\n".join(rep.table(summary))
    write_atomic(out / "table.md", table)
    if page is not None:
        write_atomic(page, replace_tables(page.read_text(), table, page))
    limit = summary["cost_limit"] if rep.cost_limit_line else None
    for task, by_method in summary["results"].items():
        if not by_method:  # --partial: nothing of this task has landed
            continue
        name = f"curves-{task}.png" if _per_task(rep, tasks) else "curves.png"
        labelled = {method_label(summary, m, entry): entry for m, entry in by_method.items()}  # seeds, if partial
        plot_curves(labelled, rep.curves, out / name, limit, rep.x_axis, rep.curve_window)


def _run_or_summarise(
    rep: Reproduction, args: argparse.Namespace, jobs: Sequence[tuple], records: Path | None, runs: Path
) -> tuple[float, list[Path], dict[Path, Path]]:
    """Run the jobs (but those whose finished record stands in for them), copying each run's
    record as it ends, or with --summary-only check what holds episodes. Returns the wall time,
    the run folders with no episodes (--summary-only --partial) and {run folder: its record} for
    the runs measured from their records."""
    # a finished record stands in for a run not done here: it is measured, and never copied over
    recorded = _finished_records(jobs, records, runs) if records is not None and not args.from_records else {}
    _check_held_settings([job for job in jobs if job[4] not in recorded], warn_only=args.summary_only)
    if args.summary_only:  # the table of the runs as they stand (some may still be running elsewhere)
        missing = [job[4] for job in jobs if job[4] not in recorded and not holds_episodes(job[4])]
        if len(missing) == len(jobs) or (missing and not args.partial):
            hint = "" if args.partial else " (--partial: summarise the runs that have)"
            raise ConfigError(f"--summary-only: {len(missing)} run(s) hold no episodes yet, e.g. {missing[0]}{hint}")
        return 0.0, missing, recorded
    on_done = None if records is None else (lambda d: copy_record(d, _record_of(d, records, runs)))
    to_run = [job for job in jobs if job[4] not in recorded]
    wall = run_jobs(to_run, args.workers, f"{rep.id} runs", args.progress, backend_from_args(args), on_done)
    return wall, [], recorded


def _check_held_settings(jobs: Sequence[tuple], warn_only: bool) -> None:
    """A run folder that holds a run made with other settings than its job's (its config.yaml; the
    budget aside) is neither resumed nor reused under this command's settings: a ConfigError
    naming the run and the settings, or with `warn_only` (--summary-only) a warning on stderr. A
    folder with no checkpoint starts afresh anyway and is not checked."""
    from prudent.train.rundir import CHECKPOINTS, has_checkpoint, warn

    for job in jobs:
        run = Path(job[4])
        if not _holds_run(run) or not has_checkpoint(run / CHECKPOINTS):
            continue
        try:
            differences = settings_differences(job, run)
        except ConfigError as err:  # an unreadable config.yaml: say so, and refuse unless summarising
            if not warn_only:
                raise
            warn(f"{run}: its settings could not be compared ({err})")
            continue
        if differences:
            shown = _first_differences(differences)
            if warn_only:
                warn(f"{job[4]} was made with other settings than this command's ({shown})")
                continue
            raise ConfigError(
                f"{job[4]} holds a run made with other settings than this command's ({shown}); it is "
                "neither resumed nor reused under them: give another --out, or move that run away to run it again"
            )


def _first_differences(differences: Sequence[str], n: int = 3) -> str:
    """The first `n` settings differences, joined, with '...' where there are more."""
    return "; ".join(differences[:n]) + ("; ..." if len(differences) > n else "")


def _finished_records(jobs: Sequence[tuple], records: Path, runs: Path) -> dict[Path, Path]:
    """The jobs whose run is not done here but whose record in `records` is: run directory ->
    record (each named on stderr), so that a reproduction continued on another machine, from the
    records alone, does not run them again."""
    found = {}
    for job in jobs:
        record = _record_of(job[4], records, runs)
        if not job_done(job) and job_done(job, record):
            if differences := settings_differences(job, record):
                raise ConfigError(
                    f"--records: the record {record} was made with other settings than this command's run "
                    f"({_first_differences(differences)}); "
                    "give another --records folder, or move that record away to run it again"
                )
            found[job[4]] = record
            print(f"{job[4]}: finished in its record {record}; not run again", file=sys.stderr)
    return found


def _record_of(run: Path, records: Path, runs: Path) -> Path:
    """Where the record of the run folder `run` (under `runs`) lives in `records`."""
    return records / run.relative_to(runs)


def _where(
    rep: Reproduction, runs: Path, tasks: Sequence[str], task: str, m: str, seed: int, recorded: Mapping[Path, Path]
) -> Path:
    """The folder a run is measured from: its run directory, or its record where that stands in for it."""
    path = run_dir(rep, runs, tasks, task, m, seed)
    return recorded.get(path, path)


def _table_blocks(lines: Sequence[str]) -> list[tuple[int, int]]:
    """(first, end) line indices of each markdown table: a run of lines starting with '|'."""
    blocks, start = [], 0
    for is_table, group in groupby(lines, key=lambda line: line.startswith("|")):
        end = start + len(list(group))
        if is_table:
            blocks.append((start, end))
        start = end
    return blocks


def replace_tables(page: str, table: str, name: Path | str = "the page") -> str:
    """`page` with each markdown table of `table` in place of the page's one table with the same
    header line; a ConfigError where the page has none such, or more than one."""
    new, lines = table.splitlines(), page.splitlines()
    for first, end in _table_blocks(new):
        header = new[first]
        at = [(i, j) for i, j in _table_blocks(lines) if lines[i] == header]
        if len(at) != 1:
            found = "no table" if not at else f"{len(at)} tables"
            raise ConfigError(f"--page {name}: {found} with the header line {header!r}; it needs exactly one")
        i, j = at[0]
        lines[i:j] = new[first:end]
    return "\n".join(lines) + ("\n" if page.endswith("\n") else "")


def _records_folder(args: argparse.Namespace, out: Path) -> Path | None:
    """--records, checked before any run: not OUT/runs itself; --from-records needs it and --summary-only."""
    if args.from_records and (args.records is None or not args.summary_only):
        raise ConfigError("--from-records reads the runs' records: use it with --records DIR and --summary-only")
    if args.records is not None and args.records.resolve() == (out / "runs").resolve():
        raise ConfigError(f"--records {args.records}: is where --out keeps its runs; give another folder")
    return args.records


@dataclass(frozen=True)
class Cut:
    """Where each run is read to: its first `episodes` episodes, and up to the episode that reaches
    `steps` env steps (0: no cut of that kind; with both, the shorter)."""

    episodes: int = 0
    steps: int = 0

    @property
    def applies(self) -> bool:
        """Whether the cut keeps less than every run holds (--first-episodes or --first-steps)."""
        return bool(self.episodes or self.steps)

    def length(self, progress: Mapping[str, Sequence[float]]) -> int:
        """How many of the run's logged episodes the cut keeps."""
        n = len(progress["episode"])
        if self.episodes:
            n = min(n, self.episodes)
        if self.steps:
            if "env_steps" not in progress:
                raise ConfigError("--first-steps: these runs log no env_steps column; use --first-episodes")
            reached = np.flatnonzero(np.asarray(progress["env_steps"][:n]) >= self.steps)
            n = int(reached[0]) + 1 if reached.size else n
        return n


def logged_episodes(run: Path) -> int:
    """How many episodes the run's progress.csv logs."""
    return len(read_progress(run / "progress.csv").get("episode", ()))


def episode_range(counts: Sequence[int]) -> int | str:
    """`N` where the runs hold N episodes each, else `LOW-HIGH`."""
    low, high = min(counts), max(counts)
    return low if low == high else f"{low}-{high}"


def held_label(
    label: int | dict[str, int], task_budget: Mapping[str, int], held: Mapping[str, Sequence[int]]
) -> int | str | dict[str, int | str]:
    """The summary's `episodes` under --summary-only: `label` (the command's budget) where every run
    holds it, else what the runs hold, per task where the tasks differ (`held`: each task's runs'
    episode counts)."""
    if all(min(counts) >= task_budget[t] for t, counts in held.items()):
        return label
    per_task = {t: episode_range(held[t]) if t in held else n for t, n in task_budget.items()}
    return next(iter(per_task.values())) if len(set(per_task.values())) == 1 else per_task


def _measure(rep: Reproduction, dirs: list[Path], method: str, task: str, cut: Cut = Cut()) -> dict:
    """The declared measures and curves of one (task, method) over its seeds' runs, each read up to
    `cut` (all of it by default)."""
    curves = list(rep.curve_columns(method) if rep.curve_columns else rep.curves)
    if rep.x_axis != "episode":
        curves.append(rep.x_axis)
    raw = []
    for d in dirs:
        progress = read_progress(d / "progress.csv")
        keep = cut.length(progress)
        raw.append({k: v[:keep] for k, v in progress.items()})
    n = min(len(r["episode"]) for r in raw)
    needed = {*curves, "return", "wall_s", "env_steps", "cum_violations", "cost"}
    columns = {k: np.array([r[k][:n] for r in raw]) for k in needed if k in raw[0]}
    runs = Runs(columns, raw, dirs, task)
    entry = {name: fn(runs) for name, fn in rep.measures.items()}
    window = {k: rep.curve_window if k in rep.curves and not is_cumulative(k) else 1 for k in curves}  # nor the x axis
    entry["curves"] = curve_stats({k: trailing_mean(columns[k], window[k]) for k in curves})
    return entry


def holds_episodes(run: Path) -> bool:
    """Whether the run directory's progress.csv holds at least one episode."""
    path = run / "progress.csv"
    if not path.is_file():
        return False
    with path.open() as f:
        return sum(1 for _ in zip(range(2), f, strict=False)) == 2  # a header and a row


def partial_seeds(summary: dict, entry: dict) -> list[int] | None:
    """The seeds of a (task, method) entry where, under --partial, it has fewer than asked; else None."""
    seeds = entry.get("seeds")
    return None if seeds is None or len(seeds) == len(summary["seeds"]) else seeds


def method_label(summary: dict, method: str, entry: dict) -> str:
    """`method`, or under --partial with fewer seeds than asked, `method (seeds 0, 2 of 3)`."""
    seeds = partial_seeds(summary, entry)
    if seeds is None:
        return method
    return f"{method} (seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))} of {len(summary['seeds'])})"


def _cost_limit(dirs: list[Path], tasks: list[str]) -> float | None:
    """The one cost limit the runs were scored under, or None where they differ between tasks;
    runs of one task under different limits are an error (their table would mix them)."""
    limits = runs_cost_limits(dirs)
    if len(limits) == 1:
        return limits[0]
    if len(tasks) == 1:
        raise ConfigError(
            f"{tasks[0]}: the runs were scored under different cost limits {limits}; summarise them apart"
        )
    return None


def single_task_results(summary: dict) -> dict[str, dict]:
    """The per-method results of a single-task summary."""
    return next(iter(summary["results"].values()))
