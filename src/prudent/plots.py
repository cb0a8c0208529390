"""`prudent plot`: curves from run directories (progress.csv) and experiment directories (summary.json)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from prudent.errors import ConfigError
from prudent.plotting import Curve, plot_panels
from prudent.train.rundir import read_progress


def _label(path: Path, taken: dict) -> str:
    label = path.name or str(path)
    return label if label not in taken else str(path)


def plot_dirs(dirs: Sequence[Path], metrics: Sequence[str], out: Path) -> Path:
    """One panel per metric; a line per run directory, or per method of an experiment directory."""
    curves: dict[str, dict[str, Curve]] = {}
    xlabel = "env steps"
    for d in dirs:
        if (d / "progress.csv").is_file():
            cols = read_progress(d / "progress.csv")
            missing = [m for m in metrics if m not in cols]
            if missing:
                raise ConfigError(f"{d}/progress.csv has no column {missing[0]!r}; columns: {', '.join(cols)}")
            x = np.array(cols["env_steps"])
            curves[_label(d, curves)] = {m: Curve(x, np.array(cols[m])) for m in metrics}
        elif (d / "summary.json").is_file():
            try:
                summary = json.loads((d / "summary.json").read_text())
            except json.JSONDecodeError as err:
                raise ConfigError(f"{d}/summary.json is malformed: {err}") from None
            if "methods" not in summary:
                raise ConfigError(f"{d}/summary.json holds no per-method curves")
            xlabel = summary.get("x_label", "iteration")
            for name, m in summary["methods"].items():
                by_metric = {}
                for metric in metrics:
                    c = m.get("curves", {}).get(metric)
                    if c is not None:
                        mean = np.array(c["mean"])
                        by_metric[metric] = Curve(np.arange(1, len(mean) + 1), mean, np.array(c["std"]))
                curves[f"{d.name}:{name}" if len(dirs) > 1 else name] = by_metric
        else:
            raise ConfigError(
                f"{d} is neither a run directory (progress.csv) nor an experiment directory (summary.json)"
            )
    return plot_panels(curves, metrics, out, xlabel)
