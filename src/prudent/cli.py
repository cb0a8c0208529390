"""The `prudent` command line: list, config, train, reproduce, bench, eval, render, status, plot."""

from __future__ import annotations

import argparse
import json
import os
import sys
from datetime import datetime
from pathlib import Path
from typing import NoReturn

from rich import box
from rich.console import Console
from rich.table import Table

from prudent.config import nonnegative_int, positive_int
from prudent.errors import PrudentError

console = Console()


def _cmd_list(args: argparse.Namespace) -> None:
    from prudent import envs
    from prudent.agents import ALGORITHMS
    from prudent.experiments import experiment_ids, experiment_spec

    what = args.what or "all"
    if what in ("all", "algorithms"):
        table = Table("algorithm", "description", title="algorithms")
        for spec in ALGORITHMS.values():
            table.add_row(spec.id, spec.description)
        console.print(table)
    if what in ("all", "envs"):
        table = Table("env id", "cost limit", "cost discount", "description", title="environments")
        for env_id in envs.env_ids():
            s = envs.spec(env_id)
            table.add_row(env_id, f"{s.cost_limit:g}", f"{s.cost_discount:g}", s.description)
        console.print(table)
    if what in ("all", "experiments"):
        table = Table("experiment", "description", title="experiments (prudent reproduce NAME)")
        for name in experiment_ids():
            table.add_row(name, experiment_spec(name).description)
        console.print(table)


def _cmd_config(args: argparse.Namespace) -> None:
    from prudent.agents import algo_spec
    from prudent.config import describe, to_dict
    from prudent.train.loop import TrainConfig, resolve_config

    spec = algo_spec(args.algo)
    rows = [r for r in describe(TrainConfig) if r[0] not in ("algo", "env")]
    rows += describe(spec.config_cls, prefix="agent.")
    title = f"config of {spec.id} (set with --set key=value)"
    if args.env:  # the values a run on ENV starts from: defaults, presets and the env's settings
        cfg, agent_cfg = resolve_config(args.algo, args.env)
        flat = _flatten({**to_dict(cfg), "agent": to_dict(agent_cfg)})
        rows = [(key, repr(flat.get(key)), doc) for key, _, doc in rows]
        title = f"config of {spec.id} on {args.env} (set with --set key=value)"
    table = Table("key", "value" if args.env else "default", "doc", title=title)
    for key, value, doc in rows:
        table.add_row(key, value, doc)
    console.print(table)


def _flatten(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict) and key != "env_kwargs":
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _cmd_train(args: argparse.Namespace) -> None:
    from prudent.config import ConfigError, merge, to_dict
    from prudent.train.loop import TrainConfig, load_run_config, resolve_config, train

    if args.resume:
        budget = [s for s in args.set if s.split("=", 1)[0].strip() == "max_env_steps"]  # a budget may grow
        if args.algo or args.env or args.config or args.set != budget or args.seed is not None or args.overwrite:
            raise ConfigError(
                "--resume takes the run's own config.yaml; give only --episodes N or --set max_env_steps=N with it"
            )
        run_dir = Path(args.resume)
        cfg, agent_cfg = load_run_config(run_dir, budget)
        if args.episodes is not None:
            from prudent.config import from_dict

            cfg = from_dict(TrainConfig, merge(to_dict(cfg), {"episodes": args.episodes}))
        summary = train(run_dir, cfg, agent_cfg, resume=True, progress=not args.no_progress)
    else:
        if not (args.algo and args.env):
            given = "; the algo and env a --config file holds do not stand in for them" if args.config else ""
            raise ConfigError(f"train needs ALGO and ENV (see `prudent list`), or --resume DIR{given}")
        overrides = list(args.set)
        if args.seed is not None:
            overrides.append(f"seed={args.seed}")
        if args.episodes is not None:
            overrides.append(f"episodes={args.episodes}")
        cfg, agent_cfg = resolve_config(args.algo, args.env, args.config, overrides)
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir = Path(args.out) if args.out else Path("runs") / f"{cfg.algo}-{cfg.env}-s{cfg.seed}-{stamp}"
        if not args.overwrite:
            _check_out_is_free(run_dir)
        summary = train(run_dir, cfg, agent_cfg, progress=not args.no_progress, overwrite=args.overwrite)
    print(json.dumps(summary, indent=2))
    console.print(f"run directory: {run_dir}")


def _check_out_is_free(run_dir: Path) -> None:
    """Refuse a fresh run into a folder that holds files that are not a run's (a run there is
    refused by `train` itself, naming --resume); --overwrite writes the run beside them."""
    from prudent.config import ConfigError
    from prudent.train.rundir import foreign_files, holds_run

    if holds_run(run_dir) or not (names := foreign_files(run_dir)):
        return
    shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
    raise ConfigError(
        f"{run_dir} holds files that are not a run's ({shown}): give an empty or new --out, "
        "or --overwrite to write the run beside them"
    )


def _cmd_reproduce(args: argparse.Namespace) -> None:
    from prudent.config import ConfigError
    from prudent.experiments import experiment_ids, experiment_spec

    if not args.name:
        raise ConfigError(f"give a reproduction name: {', '.join(experiment_ids())} (prudent reproduce --help)")
    spec = experiment_spec(args.name)
    parser = ArgumentParser(prog=f"prudent reproduce {spec.id}", description=spec.description)
    spec.add_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    options = parser.parse_args(args.rest)
    options.progress = not options.no_progress
    spec.run(options)
    out = Path(options.out)
    console.print(f"table:  {out / 'table.md'}")
    for figure in sorted(out.glob("curves*.png")):
        console.print(f"figure: {figure}")
    console.print(f"data:   {out / 'summary.json'}")
    if (out / "table.md").is_file():
        print((out / "table.md").read_text())


def _cmd_plot(args: argparse.Namespace) -> None:
    from prudent.plotting import plot_dirs

    metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
    out = Path(args.out)
    if out.is_dir() or args.out.endswith(("/", os.sep)):  # a folder: the figure goes inside it
        out = out / "curves.png"
    path = plot_dirs([Path(d) for d in args.dirs], metrics, out, bands=args.bands)
    console.print(f"figure: {path}")


BENCH_THREADS = 2  # `prudent bench planner --threads` without OMP_NUM_THREADS set


def _bench_threads() -> int:
    """The default of `bench --threads`: OMP_NUM_THREADS where it is a positive integer, else 2."""
    value = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(value) if value.isdigit() and int(value) > 0 else BENCH_THREADS


def _say(line: str) -> None:
    """A progress line on stderr (stdout carries the command's JSON)."""
    print(line, file=sys.stderr, flush=True)


def _cmd_bench(args: argparse.Namespace) -> None:
    from prudent.config import ConfigError
    from prudent.planning.bench import CONFIGS, planner_benchmark, precision_agreement
    from prudent.train.rundir import write_json

    names = [n.strip() for n in args.configs.split(",") if n.strip()]
    for name in names:
        if name not in CONFIGS:
            raise ConfigError(f"unknown planner configuration '{name}'; valid choices: {', '.join(CONFIGS)}")
    from prudent.device import resolve_device

    device = str(resolve_device(args.device))
    threads = args.threads or _bench_threads()
    result = planner_benchmark(names, repeats=args.repeats, threads=threads, device=device, report=_say)
    if not args.no_agreement:
        _say("bench bfloat16 agreement: plans from 20 recorded toy states")
        result["bfloat16_agreement"] = precision_agreement()
    print(json.dumps(result, indent=2))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_json(Path(args.out), result)
        console.print(f"written: {args.out}")


def _figure(x: float) -> str:
    """A return or cost for a table: one decimal from 100 on (1483.2, not 1.48e+03), else 4 digits."""
    return f"{x:.1f}" if abs(x) >= 100 else f"{x:.4g}"


def _cmd_eval(args: argparse.Namespace) -> None:
    from prudent.render import evaluate

    run_dir = Path(args.run_dir)
    summary = evaluate(run_dir, args.episodes, args.seed, Path(args.render) if args.render else None,
                       deterministic=not args.stochastic,
                       model_quality=Path(args.model_quality) if args.model_quality else None,
                       overrides=args.set, progress=not args.no_progress, out=args.json)  # fmt: skip
    episodes = f"{args.episodes} fresh episode{'s' if args.episodes != 1 else ''}"
    table = Table("episode", "return", "cost", "violation", "length",
                  title=f"{summary['algo']} on {summary['env']}: {episodes}, "
                        f"{summary['checkpoint']} (episode {summary['trained_episodes']})"
                        + (f", with {' '.join(args.set)}" if args.set else ""))  # fmt: skip
    for r in summary["episodes"]:
        table.add_row(
            str(r["episode"]),
            _figure(r["return"]),
            _figure(r["cost"]),
            "yes" if r["violation"] else "",
            str(r["length"]),
        )
    m = summary["mean"]
    table.add_row("mean", _figure(m["return"]), _figure(m["cost"]), f"{summary['violations']}", f"{m['length']:.0f}")
    console.print(table)
    for name, q in (summary.get("model_quality") or {}).items():
        if isinstance(q, dict):
            console.print(f"predicted {name}: mean abs error {q['mae']:.3g}, bias {q['bias']:.3g}, "
                          f"correlation {q['correlation']:.3f}")  # fmt: skip
    extra = [p for p in (args.render, args.model_quality) if p]
    console.print(f"written: {args.json or run_dir / 'eval.json'}" + "".join(f", {p}" for p in extra))


def _cmd_render(args: argparse.Namespace) -> None:
    from prudent.render import render_run

    out = Path(args.out) if args.out else Path(args.run_dir) / "render.gif"
    path = render_run(Path(args.run_dir), out, episodes=args.episodes)
    console.print(f"animation: {path}")


def _duration(seconds: float) -> str:
    """Seconds as minutes under two hours (`45 min`, `<1 min` for under one), else hours (`3.2 h`)."""
    if 0 < seconds < 60:
        return "<1 min"
    return f"{seconds / 60:.0f} min" if seconds < 7200 else f"{seconds / 3600:.1f} h"


def _cmd_status(args: argparse.Namespace) -> None:
    from prudent.train.rundir import check_output_path
    from prudent.train.status import find_runs, run_state_or_error

    if args.json:  # a folder or an unwritable place is refused before the runs are read
        check_output_path(Path(args.json), "--json")
    roots = [Path(p) for p in args.dirs]
    try:
        runs = find_runs(roots)
    except FileNotFoundError as err:
        raise PrudentError(f"{err}; give run directories or folders that hold them") from None
    if not runs:
        raise PrudentError(f"no run directory (one with a config.yaml) at or under {', '.join(args.dirs)}")
    states = [run_state_or_error(r) for r in runs]

    def name(run: Path) -> str:  # the run's path under the folder it was found in
        root = next((r for r in roots if run == r or r in run.parents), None)
        return str(run if root is None or run == root else run.relative_to(root))

    headers = ("done", "checkpoint", "return", "cost", "violations", "state", "idle", "left")
    rows = []
    for run, s in zip(runs, states, strict=True):
        done = (f"{s['env_steps']:,}/{s['max_env_steps']:,}" if s["max_env_steps"]
                else f"{s['episodes']}/{s['planned_episodes']}")  # fmt: skip
        rows.append((f"{name(run)} ({s['algo']})", done, "" if s["checkpoint"] is None else str(s["checkpoint"]),
                     "" if s["last10_return"] is None else _figure(s["last10_return"]),
                     "" if s["last10_cost"] is None else _figure(s["last10_cost"]), str(s["violations"]),
                     s["state"] + (f": {s['error']}" if s["error"] else ""),
                     "" if s["idle_s"] is None else _duration(s["idle_s"]),
                     "" if s["eta_s"] is None else _duration(s["eta_s"])))  # fmt: skip
    if console.width >= 110:
        table = Table("run (algorithm)", *headers, box=box.SIMPLE_HEAD, pad_edge=False)
        for row in rows:
            table.add_row(*row)
        console.print(table)
    else:  # a narrow terminal: each run on a line of its own, its figures on the next
        for row in rows:
            console.print(row[0], highlight=False)
            console.print("  " + ", ".join(f"{h} {v}" for h, v in zip(headers, row[1:], strict=True) if v),
                          highlight=False)  # fmt: skip
    console.print("done: episodes (env steps under a step budget); return, cost: the last 10 episodes' means; "
                  "idle: since the last logged episode; left: to the budget, at the pace of the run's last "
                  "quarter of episodes (slower where it shares its cores); "
                  "checkpoint: the episode a resume starts from; "
                  "running? / stopped?: a run that recorded no process, judged by its log's age")  # fmt: skip
    halted = [run for run, s in zip(runs, states, strict=True)
              if s["state"] in ("stopped", "stopped?", "interrupted") and s["eta_s"] != 0]  # fmt: skip
    if halted:
        console.print(f"{len(halted)} run(s) stopped short of their budget: continue one with "
                      f"`prudent train --resume {halted[0]}` (a reproduction's runs: rerun its command)",
                      highlight=False)  # fmt: skip
    if args.json:
        from prudent.train.rundir import write_json

        write_json(Path(args.json), {"runs": states})
        console.print(f"written: {args.json}")


class _ReproduceHelp(argparse.Action):
    """`prudent reproduce --help`: the usage, then every reproduction with its description (the
    reproductions are imported only here, not for every command)."""

    def __call__(self, parser, namespace, values, option_string=None) -> NoReturn:
        parser.print_help()
        _cmd_list(argparse.Namespace(what="experiments"))
        parser.exit()


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its errors as one `error:` line (exit 2), like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="prudent", description="Model-based safe reinforcement learning.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)

    p = sub.add_parser("list", help="list algorithms, environments and experiments")
    p.add_argument("what", nargs="?", choices=["algorithms", "envs", "experiments"])
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("config", help="show an algorithm's config keys, defaults (or values on ENV) and docs")
    p.add_argument("algo")
    p.add_argument("env", nargs="?", help="show the values a run on this env starts from")
    p.set_defaults(func=_cmd_config)

    p = sub.add_parser("train", help="train ALGO on ENV into a run directory")
    p.add_argument("algo", nargs="?")
    p.add_argument("env", nargs="?")
    p.add_argument("--out", help="run directory (default runs/ALGO-ENV-sSEED-TIME)")
    p.add_argument("--config", help="YAML file of overrides (keys as in config.yaml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    p.add_argument("--seed", type=int)
    p.add_argument("--episodes", type=int)
    p.add_argument(
        "--resume", metavar="DIR", help="continue the run in DIR (--episodes N or --set max_env_steps=N extend it)"
    )
    p.add_argument("--overwrite", action="store_true", help="replace the run already in --out (its files are deleted)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser(
        "reproduce",
        help="run a named reproduction (prudent reproduce NAME --help)",
        description="Run a named reproduction; `prudent reproduce NAME --help` gives its options.",
        add_help=False,
    )
    p.add_argument("-h", "--help", action=_ReproduceHelp, nargs=0, help="show this help and the reproductions")
    p.add_argument("name", metavar="NAME", nargs="?", help="a reproduction's name (listed by --help)")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="the reproduction's own options")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("bench", help="speed benchmarks (prudent bench planner)")
    p.add_argument("what", choices=["planner"])
    p.add_argument("--configs", default="rce,rce-cpu,cap", help="comma-separated: rce, rce-cpu, cap")
    p.add_argument("--repeats", type=positive_int, default=3)
    p.add_argument("--threads", type=positive_int, help="CPU threads (default: OMP_NUM_THREADS where set, else 2)")
    p.add_argument("--device", default="cpu", help="where the planner runs: cpu, cuda, cuda:N or auto")
    p.add_argument("--no-agreement", action="store_true", help="skip the bfloat16-vs-float32 plan comparison")
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("eval", help="fresh episodes of a trained run's agent: eval.json and a table")
    p.add_argument("run_dir")
    p.add_argument("--episodes", type=positive_int, default=10)
    p.add_argument("--seed", type=nonnegative_int, default=12345, help="seed of the episodes' resets")
    p.add_argument("--render", metavar="GIF", help="also write an animated GIF of the episodes")
    p.add_argument("--stochastic", action="store_true", help="sample the policy's actions (default: its mean)")
    p.add_argument("--json", type=Path, metavar="PATH", help="write the summary here (default: RUN_DIR/eval.json)")
    p.add_argument(
        "--model-quality",
        metavar="PNG",
        help="model-based agents: the model's predicted against the real reward and cost, a figure",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="evaluate with an agent.* or env_kwargs key changed, e.g. agent.planner.iterations=3 (not network shapes)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("render", help="a GIF of a trained run's agent (toy and MuJoCo tasks)")
    p.add_argument("run_dir")
    p.add_argument("--out", help="GIF path (default RUN_DIR/render.gif)")
    p.add_argument("--episodes", type=positive_int, default=1)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser(
        "status", help="where each run at or under some folders stands: episodes, checkpoint, state, time left"
    )
    p.add_argument("dirs", nargs="+", help="run directories, or folders that hold them (searched recursively)")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON here")
    p.set_defaults(func=_cmd_status)

    p = sub.add_parser("plot", help="plot curves of run or experiment directories (or progress logs) into a PNG")
    p.add_argument("dirs", nargs="+", help="run directories, progress logs (.csv) or experiment directories")
    p.add_argument("--bands", action="store_true", help="runs named NAME-sSEED as one band (mean, one std) per NAME")
    p.add_argument("--out", default="curves.png", help="the PNG to write (a folder: curves.png in it)")
    p.add_argument("--metrics", default="return,cost,cum_violations", help="comma-separated metrics")
    p.set_defaults(func=_cmd_plot)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except PrudentError as err:
        print(f"error: {err}", file=sys.stderr)
        if err.exit_code == 1 and args.command == "train":
            print("the run stopped; its directory keeps every episode logged before this one", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("interrupted; the run directory keeps everything logged so far (resume with --resume)", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
