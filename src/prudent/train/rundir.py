"""Run-directory files: atomic JSON and checkpoint writes, and the per-episode progress CSV.

A run directory holds `config.yaml` (fully resolved), `progress.csv` (one row per episode),
`summary.json`, `checkpoints/latest.pt` and TensorBoard events under `tb/`.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

import torch
import yaml

LINE_END = "\n"  # every progress.csv row; keep_rows rewrites the file in text mode, which yields "\n"
PROGRESS_COLUMNS = ["env_steps", "episode", "return", "cost", "violation", "cum_violations", "wall_s"]


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file, so a crash never leaves half a file."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def write_yaml(path: Path, data: Any) -> None:
    write_atomic(path, yaml.safe_dump(data, sort_keys=False))


def save_checkpoint(path: Path, state: dict[str, Any]) -> None:
    """torch.save through a temporary file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    # onto the CPU: each load_state_dict moves its tensors to its agent's device
    return torch.load(path, weights_only=False, map_location="cpu")


class ProgressCSV:
    """Append-only `progress.csv`: the contract's columns first, then the agent's metrics, sorted.

    A metric that first appears in a later row (a planner's timing once it starts planning)
    extends the header; earlier rows get empty cells. `keep_rows(n)` truncates the file to its
    first n data rows, used on resume so that episodes after the last checkpoint are not logged twice.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.columns: list[str] | None = None
        if path.is_file() and path.stat().st_size:
            with path.open() as f:
                self.columns = next(csv.reader(f))

    def keep_rows(self, n: int) -> None:
        if not self.path.is_file():
            return
        with self.path.open() as f:
            lines = f.readlines()
        write_atomic(self.path, "".join(lines[: n + 1]))

    def append(self, row: dict[str, Any]) -> None:
        if self.columns is None or any(k not in self.columns for k in row):
            self._extend(row)
        with self.path.open("a", newline="") as f:
            csv.writer(f, lineterminator=LINE_END).writerow([_fmt(row.get(c, "")) for c in self.columns])

    def _extend(self, row: dict[str, Any]) -> None:
        known = set(self.columns or []) | set(row)
        columns = PROGRESS_COLUMNS + sorted(known - set(PROGRESS_COLUMNS))
        old_rows = []
        if self.columns is not None and self.path.is_file():
            with self.path.open() as f:
                old_rows = list(csv.DictReader(f))
        lines = [columns] + [[r.get(c, "") for c in columns] for r in old_rows]
        tmp = self.path.with_name(self.path.name + ".tmp")
        with tmp.open("w", newline="") as f:
            csv.writer(f, lineterminator=LINE_END).writerows(lines)
        os.replace(tmp, self.path)
        self.columns = columns


def _fmt(v: Any) -> Any:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def read_progress(path: Path) -> dict[str, list[float]]:
    """Columns of a `progress.csv` as float lists (empty cells as NaN)."""
    with Path(path).open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: [float(r[k]) if r[k] != "" else float("nan") for r in rows] for k in rows[0]}
