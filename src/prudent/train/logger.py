"""One logging interface: the progress CSV and TensorBoard scalars under namespaces.

Metric names carry their namespace (`rollout/return`, `safety/kappa`, `plan/lp_seconds`); the CSV
column is the part after the last slash, TensorBoard gets the full name, with environment steps on
the x-axis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prudent.train.rundir import ProgressCSV


class RunLogger:
    """Writes one row per episode to `progress.csv` and the same scalars to TensorBoard."""

    def __init__(self, run_dir: Path, tensorboard: bool = True) -> None:
        self.csv = ProgressCSV(run_dir / "progress.csv")
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(run_dir / "tb"))

    def log(self, env_steps: int, metrics: dict[str, Any]) -> None:
        """Log one episode's metrics (namespaced names) at `env_steps`."""
        row = {name.rsplit("/", 1)[-1]: value for name, value in metrics.items()}
        self.csv.append(row)
        if self._tb is not None:
            for name, value in metrics.items():
                if isinstance(value, (int, float)) and name.count("/"):
                    self._tb.add_scalar(name, float(value), env_steps)

    def flush(self) -> None:
        """Put the TensorBoard events logged so far on disk (the CSV is written row by row)."""
        if self._tb is not None:
            self._tb.flush()

    def close(self) -> None:
        if self._tb is not None:
            self._tb.flush()
            self._tb.close()
