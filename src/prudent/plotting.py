"""Training-curve figures: mean and a band (one std) per method, one panel per metric."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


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
    """Draw `curves[label][metric]` in one panel per metric and save a PNG to `out`."""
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
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    for ax in axes[0][1:]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=False):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    ncol = min(len(labels), 7 if len(labels) <= 7 else 5)
    rows = -(-len(labels) // ncol)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)
    fig.tight_layout(rect=(0, 0.06 + 0.05 * rows, 1, 1))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
