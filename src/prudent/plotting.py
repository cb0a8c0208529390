"""Every figure: training curves as mean and a band (one std) per method, one panel per metric
(`plot_panels`), and `prudent plot` of run directories (progress.csv), progress logs, and
experiment directories (summary.json) (`plot_dirs`), with the seeds of a run grouped into bands
(`seed_bands`)."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import FuncFormatter

from prudent.errors import ConfigError
from prudent.train.rundir import read_progress, read_summary


@dataclass(frozen=True)
class Curve:
    """One method's curve of one metric: x (T,), mean (T,), std (T,) or None for no band."""

    x: np.ndarray
    mean: np.ndarray
    std: np.ndarray | None = None


def plot_panels(
    curves: Mapping[str, Mapping[str, Curve]],
    metrics: Sequence[str],
    out: Path,
    xlabel: str,
    titles: Mapping[str, str] | None = None,
    hlines: Mapping[str, float] | None = None,
) -> Path:
    """Draw `curves[label][metric]` in one panel per metric and save a PNG to `out` (`.png` added to
    a name without a suffix, as matplotlib does); returns the path written."""
    titles, hlines = titles or {}, hlines or {}
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.4), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=False):
        for i, (label, by_metric) in enumerate(curves.items()):
            if metric not in by_metric:
                continue
            c = by_metric[metric]
            color = f"C{i % 10}"
            ax.plot(c.x, c.mean, color=color, label=label, lw=1.6)
            if c.std is not None:
                ax.fill_between(c.x, c.mean - c.std, c.mean + c.std, color=color, alpha=0.15, lw=0)
        if metric in hlines:
            ax.axhline(hlines[metric], color="k", ls="--", lw=1, label="threshold")
        ax.set_title(titles.get(metric, metric))
        ax.set_xlabel(xlabel)
        if ax.get_xlim()[1] >= 1e4:  # 50k, not 50000 (six-digit ticks run into each other)
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}k" if v else "0"))
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=False):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    entry_in = 0.09 * (max(map(len, labels), default=1) + 5)  # a legend entry's width in inches, about
    ncol = max(1, min(len(labels), int(fig.get_figwidth() // entry_in), 7 if len(labels) <= 7 else 5))
    rows = -(-len(labels) // ncol)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.05 * rows, 1, 1))
    out = Path(out) if Path(out).suffix else Path(out).with_suffix(".png")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def is_cumulative(metric: str) -> bool:
    """Whether a progress column is a running total (`cum_violations`): never trailing-averaged."""
    return metric.startswith("cum_")


def trailing_titles(metrics: Sequence[str], window: int, titles: Mapping[str, str] | None = None) -> dict[str, str]:
    """Each metric's panel title (from `titles`, else its name), saying a trailing mean of `window`
    episodes where `window` > 1 and the metric is not a running total."""
    titles = dict(titles or {})
    if window <= 1:
        return titles
    return {m: titles.get(m, m) if is_cumulative(m) else f"{titles.get(m, m)}, {window}-episode trailing mean"
            for m in metrics}  # fmt: skip


def _label(path: Path, taken: dict) -> str:
    label = path.name or str(path)
    return label if label not in taken else str(path)


def experiment_methods(summary: dict) -> dict[str, dict]:
    """Label -> per-method entry (with its `curves`) of an experiment's summary.json: its
    `methods` or `results` mapping, or a `results` mapping per task (labels `TASK:method`)."""
    for key in ("methods", "results"):
        entries = summary.get(key)
        if not isinstance(entries, dict) or not entries:
            continue
        if all(isinstance(m, dict) and "curves" in m for m in entries.values()):
            return entries
        nested = {
            f"{task}:{name}": m
            for task, by_method in entries.items()
            if isinstance(by_method, dict)
            for name, m in by_method.items()
            if isinstance(m, dict) and "curves" in m
        }
        if nested:
            return nested
    return {}


SEED_SUFFIX = re.compile(r"^(?P<name>.+)-s(?P<seed>\d+)$")


def seed_bands(curves: Mapping[str, Mapping[str, Curve]]) -> dict[str, dict[str, Curve]]:
    """Group single-run curves labelled `NAME-sSEED` by NAME into mean and one-std bands over the
    seeds, each cut to the group's shortest run, against the mean x over the seeds (as the
    reproductions' figures draw env steps); other labels stay as they are. A group is labelled
    `NAME (N seeds)`."""
    groups: dict[str, list[str]] = {}
    for label in curves:
        match = SEED_SUFFIX.match(label)
        groups.setdefault(match["name"] if match else label, []).append(label)
    banded: dict[str, dict[str, Curve]] = {}
    for name, labels in groups.items():
        if len(labels) == 1 and not SEED_SUFFIX.match(labels[0]):
            banded[name] = dict(curves[labels[0]])
            continue
        by_metric = {}
        for metric in curves[labels[0]]:
            runs = [curves[label][metric] for label in labels]
            n = min(len(c.mean) for c in runs)
            stacked = np.stack([c.mean[:n] for c in runs])
            x = np.stack([c.x[:n] for c in runs]).mean(0)
            by_metric[metric] = Curve(x, stacked.mean(0), stacked.std(0) if len(runs) > 1 else None)
        banded[f"{name} ({len(labels)} seed{'s' if len(labels) > 1 else ''})"] = by_metric
    return banded


def _progress_curves(path: Path, metrics: Sequence[str]) -> dict[str, Curve]:
    """Curves against env steps of the named metrics of one progress log (a progress.csv)."""
    cols = read_progress(path)
    if not cols:
        raise ConfigError(f"{path}: no episodes logged yet")
    missing = [m for m in ("env_steps", *metrics) if m not in cols]
    if missing:
        raise ConfigError(f"{path} has no column {missing[0]!r}; columns: {', '.join(cols)}")
    x = np.array(cols["env_steps"])
    return {m: Curve(x, np.array(cols[m])) for m in metrics}


def plot_dirs(dirs: Sequence[Path], metrics: Sequence[str], out: Path, bands: bool = False) -> Path:
    """One panel per metric; a line per run directory or progress log (.csv), or per method of an
    experiment directory; with `bands`, the runs named `NAME-sSEED` as one band per NAME
    (`seed_bands`). The cost panel draws the cost limit (or the gridworld's threshold) where all
    the directories share one, as the experiments' own figures do."""
    curves: dict[str, dict[str, Curve]] = {}
    limits: set[float | None] = set()  # None: a run whose limit is not recorded
    windows: dict[str, int] = {}  # label -> episodes of its trailing mean (1: as logged)
    xlabel = "env steps"
    for d in dirs:
        if d.suffix == ".csv" and d.is_file():
            windows[label := _label(d.with_suffix(""), curves)] = 1
            curves[label] = _progress_curves(d, metrics)
            limits.add(None)  # a bare log does not say its limit
        elif (d / "progress.csv").is_file():
            windows[label := _label(d, curves)] = 1
            curves[label] = _progress_curves(d / "progress.csv", metrics)
            limits.add(read_summary(d, strict=True).get("cost_limit"))
        elif (d / "summary.json").is_file():
            summary = read_summary(d, strict=True)
            methods = experiment_methods(summary)
            if not methods:
                raise ConfigError(f"{d}/summary.json holds no per-method curves")
            xlabel = summary.get("x_label", "iteration")
            limits.add(summary.get("cost_limit", summary.get("cost_threshold")))
            for name, m in methods.items():
                by_metric = {}
                x_curve = m.get("curves", {}).get(xlabel.replace(" ", "_"))  # e.g. env_steps, a curve of its own
                for metric in metrics:
                    c = m.get("curves", {}).get(metric)
                    if c is not None:
                        mean = np.array(c["mean"])
                        x = np.array(x_curve["mean"]) if x_curve is not None else np.arange(1, len(mean) + 1)
                        by_metric[metric] = Curve(x, mean, np.array(c["std"]))
                label = f"{d.name}:{name}" if len(dirs) > 1 else name
                curves[label], windows[label] = by_metric, summary.get("curve_window", 1)
        elif not d.exists():
            raise ConfigError(
                f"{d} does not exist; give run directories, progress logs (.csv) or experiment directories"
            )
        else:
            raise ConfigError(
                f"{d} is neither a run directory (progress.csv), a progress log (.csv) nor an experiment "
                "directory (summary.json)"
            )
    hlines = {"cost": limits.pop()} if len(limits) == 1 and None not in limits else {}
    titles = None
    if len(set(windows.values())) == 1 and (window := next(iter(windows.values()))) > 1:
        titles = trailing_titles(metrics, window)
    elif len(set(windows.values())) > 1:  # some smoothed, some not: the smoothed say so in their labels,
        curves = {f"{k} ({windows[k]}-episode mean)" if windows[k] > 1 else k: v for k, v in curves.items()}
        titles = {m: f"{m}, every curve as logged" for m in metrics if is_cumulative(m)}  # and running totals
    return plot_panels(seed_bands(curves) if bands else curves, metrics, out, xlabel, titles, hlines)
