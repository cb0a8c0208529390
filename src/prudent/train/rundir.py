"""Run-directory files: atomic writes, checkpoints with a fallback, and the per-episode progress CSV.

A run directory holds `config.yaml` (fully resolved), `progress.csv` (one row per episode),
`summary.json`, `checkpoints/latest.pt` (and `previous.pt`, the one before it) and TensorBoard
events under `tb/`. Every file but the CSV is written whole through a temporary file and a rename,
so a crash at any point leaves either the old or the new version; the CSV is append-only, and a
resume truncates it (and the TensorBoard events) to the checkpoint it continues from.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

import torch
import yaml

from prudent.errors import CheckpointError, ConfigError

LINE_END = "\n"  # every progress.csv row; keep_rows rewrites the file in text mode, which yields "\n"
PROGRESS_COLUMNS = ["env_steps", "episode", "return", "cost", "violation", "cum_violations", "wall_s"]
CHECKPOINTS = "checkpoints"
LATEST, PREVIOUS, INDEX = "latest.pt", "previous.pt", "index.json"
RECORD_FILES = ("config.yaml", "progress.csv", "summary.json", "pretrain.json")  # a run's text record
RUN_FILES = (*RECORD_FILES, CHECKPOINTS, "tb")
PROCESS_KEYS = ("pid", "host", "boot_id", "pid_start")  # a running run's process (status.this_process)


def warn(message: str) -> None:
    """A one-line `warning:` on stderr (a run goes on, the user should know)."""
    print(f"warning: {message}", file=sys.stderr)


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file, so a crash never leaves half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def complete_rows(text: str) -> str:
    """A progress.csv's text up to its last line end: a row half-appended at this moment is left out."""
    return text[: text.rfind(LINE_END) + 1]


def copy_record(run_dir: Path, dest: Path) -> None:
    """Copy a run's text record (the RECORD_FILES it has: no checkpoints, no TensorBoard events)
    into `dest`, each file written atomically. Of a progress.csv still being written only its
    complete rows are copied, and of a running run's summary.json not its process and machine.
    `dest` then summarises as the run does (`prudent reproduce --from-records`)."""
    for name in RECORD_FILES:
        src = run_dir / name
        if not src.is_file():
            continue
        text = src.read_text()
        if name == "progress.csv":
            text = complete_rows(text)
        if name == "summary.json":  # a running run's process and machine stay out of its record
            summary = {k: v for k, v in json.loads(text).items() if k not in PROCESS_KEYS}
            text = json.dumps(summary, indent=2) + "\n"
        write_atomic(dest / name, text)


def probe_folder(folder: Path) -> None:
    """Make `folder` and write (then remove) a file in it: raises OSError where either fails."""
    folder.mkdir(parents=True, exist_ok=True)
    probe = folder / ".write-test.tmp"
    probe.write_text("")
    probe.unlink()


def check_output_path(path: Path, what: str) -> Path:
    """Check, before the work that fills it, that a file can be written at `path` (its folder made);
    a ConfigError naming `what` and the path otherwise. Returns `path`."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path}: is a folder; give a file name")
    try:
        probe_folder(path.parent)
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot make its folder or write in it ({err.strerror or err})") from None
    return path


def write_json(path: Path, data: Any) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def write_yaml(path: Path, data: Any) -> None:
    write_atomic(path, yaml.safe_dump(data, sort_keys=False))


# ----- what a directory holds -------------------------------------------------------------------
def holds_run(run_dir: Path) -> bool:
    """Whether `run_dir` holds (part of) a run: its config, rows, summary or checkpoints."""
    return any((Path(run_dir) / name).exists() for name in RUN_FILES[:5])


def foreign_files(run_dir: Path) -> list[str]:
    """The names in `run_dir` that are not a run's (its files, checkpoints, tb, aborted-TIME/), sorted."""
    if not Path(run_dir).is_dir():
        return []
    ours = {*RUN_FILES, "render.gif", "eval.json"}
    return sorted(p.name for p in Path(run_dir).iterdir() if p.name not in ours and not p.name.startswith("aborted-"))


def read_summary(run_dir: Path, strict: bool = False) -> dict[str, Any]:
    """A run's or an experiment's summary.json, or {} where it has none. One that does not read (cut
    short, malformed) is {} too, or with `strict` a `ConfigError` naming the file and the fault."""
    path = Path(run_dir) / "summary.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as err:
        if strict:
            raise ConfigError(f"{path} is malformed: {err}") from None
        return {}


def remove_run(run_dir: Path) -> None:
    """Delete a run's files from `run_dir` (`--overwrite`); other files in it are left alone."""
    for name in RUN_FILES:
        path = Path(run_dir) / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def set_aside(run_dir: Path) -> Path | None:
    """Move a run's files into `run_dir/aborted-TIME/` (a run stopped before its first checkpoint,
    started again from scratch); returns that directory, or None if there was nothing to move."""
    present = [name for name in RUN_FILES if name != "config.yaml" and (Path(run_dir) / name).exists()]
    if not present:
        return None
    target = Path(run_dir) / f"aborted-{datetime.now().strftime('%Y%m%d-%H%M%S-%f')}"
    target.mkdir()
    for name in present:
        os.replace(Path(run_dir) / name, target / name)
    return target


# ----- checkpoints ------------------------------------------------------------------------------
def _file_stamp(path: Path) -> list[int]:
    """(size, mtime in ns) of a file: a rename keeps both, a rewrite or a cut changes them."""
    stat = path.stat()
    return [stat.st_size, stat.st_mtime_ns]


def save_checkpoint(checkpoint_dir: Path, state: dict[str, Any]) -> None:
    """torch.save `state` as `latest.pt` through a temporary file; the former latest becomes
    `previous.pt`. A crash at any point leaves at least one complete checkpoint once one exists.
    Then `index.json` records the latest's episode with the file's size and mtime, so that
    `checkpoint_episode` need not load a checkpoint whose stamp still matches."""
    checkpoint_dir = Path(checkpoint_dir)
    checkpoint_dir.mkdir(parents=True, exist_ok=True)
    latest, tmp = checkpoint_dir / LATEST, checkpoint_dir / (LATEST + ".tmp")
    with tmp.open("wb") as f:
        torch.save(state, f)
        f.flush()
        os.fsync(f.fileno())
    if latest.exists():
        os.replace(latest, checkpoint_dir / PREVIOUS)
    os.replace(tmp, latest)
    episode = state.get("loop", {}).get("episode")
    write_json(checkpoint_dir / INDEX, {LATEST: {"episode": episode, "stamp": _file_stamp(latest)}})


def _read_index(checkpoint_dir: Path) -> dict[str, Any]:
    try:
        index = json.loads((Path(checkpoint_dir) / INDEX).read_text())
    except (OSError, ValueError):
        return {}
    return index if isinstance(index, dict) else {}


def _read_checkpoint(path: Path) -> dict[str, Any]:
    # onto the CPU: each load_state_dict moves its tensors to its agent's device
    state = torch.load(path, weights_only=False, map_location="cpu")
    if not isinstance(state, dict) or not {"agent", "loop"} <= set(state):
        raise ValueError("not a Prudent checkpoint (no 'agent' and 'loop' entries)")
    return state


def load_checkpoint(checkpoint_dir: Path, quiet: bool = False) -> tuple[dict[str, Any], Path]:
    """The newest checkpoint in `checkpoint_dir` that reads back whole, and its path: `latest.pt`,
    else `previous.pt` (with a warning naming what was wrong with the latest). Raises
    `CheckpointError` when there is none or neither reads."""
    checkpoint_dir = Path(checkpoint_dir)
    problems = []
    for name in (LATEST, PREVIOUS):
        path = checkpoint_dir / name
        if not path.is_file():
            continue
        try:
            state = _read_checkpoint(path)
        except Exception as err:  # torch.load raises many kinds on a cut or damaged file
            problems.append(f"{name} is corrupt ({type(err).__name__}: {str(err).splitlines()[0][:120]})")
            continue
        if problems and not quiet:
            warn(
                f"{checkpoint_dir}: {'; '.join(problems)}; continuing from {name} (episode {state['loop']['episode']})"
            )
        return state, path
    if problems:
        raise CheckpointError(f"{checkpoint_dir}: no usable checkpoint: {'; '.join(problems)}")
    raise CheckpointError(f"no checkpoint in {checkpoint_dir}")


def has_checkpoint(checkpoint_dir: Path) -> bool:
    return any((Path(checkpoint_dir) / name).is_file() for name in (LATEST, PREVIOUS))


def checkpoint_episode(checkpoint_dir: Path) -> int:
    """Episodes held by the newest usable checkpoint; 0 if there is none that reads. Read from
    `index.json` where it describes `latest.pt` as the file now stands (size and mtime), else by
    loading the checkpoints."""
    entry = _read_index(checkpoint_dir).get(LATEST)
    latest = Path(checkpoint_dir) / LATEST
    indexed = isinstance(entry, dict) and isinstance(entry.get("episode"), int) and latest.is_file()
    if indexed and entry.get("stamp") == _file_stamp(latest):  # the file as indexed: not cut or rewritten since
        return entry["episode"]
    try:
        return int(load_checkpoint(checkpoint_dir, quiet=True)[0]["loop"]["episode"])
    except CheckpointError:
        return 0


# ----- TensorBoard ------------------------------------------------------------------------------
def truncate_events(tb_dir: Path, max_step: int) -> int:
    """Rewrite the TensorBoard event files in `tb_dir` keeping only the scalars logged at steps
    <= `max_step` (each (tag, step) once), so a resumed run shows no episode twice. Returns the
    number of scalar values dropped."""
    from tensorboard.backend.event_processing.event_file_loader import LegacyEventFileLoader
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    files = sorted(Path(tb_dir).glob("events.out.tfevents.*")) if Path(tb_dir).is_dir() else []
    if not files:
        return 0
    kept: list = []
    seen: set[tuple[str, int]] = set()
    dropped = 0
    for path in files:
        try:
            for event in LegacyEventFileLoader(str(path)).Load():  # the events as written
                if not event.HasField("summary"):
                    continue
                values = []
                for value in event.summary.value:
                    key = (value.tag, event.step)
                    if event.step > max_step or key in seen:
                        dropped += int(event.step > max_step)
                        continue
                    seen.add(key)
                    values.append(value)
                if values:
                    kept.append(Event(wall_time=event.wall_time, step=event.step, summary=Summary(value=values)))
        except Exception:  # a record cut by a crash ends that file
            continue
    writer = EventFileWriter(str(tb_dir), filename_suffix=".resumed")
    for event in kept:
        writer.add_event(event)
    writer.close()
    for path in files:
        path.unlink()
    return dropped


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

    def keep_rows(self, n: int) -> int:
        """Truncate to the header and the first n rows (a row cut short by a crash is dropped);
        returns the number of complete rows dropped."""
        if not self.path.is_file():
            if n:
                raise CheckpointError(f"{self.path} is missing, but the checkpoint holds {n} episodes")
            return 0
        with self.path.open() as f:
            complete = [line for line in f if line.endswith(LINE_END)]
        if not complete and not n:  # killed before the header was whole
            self.path.unlink()
            self.columns = None
            return 0
        if len(complete) < n + 1:
            raise CheckpointError(
                f"{self.path} holds {max(len(complete) - 1, 0)} complete rows, but the checkpoint holds {n} episodes"
            )
        write_atomic(self.path, "".join(complete[: n + 1]))
        self.columns = next(csv.reader(complete[:1])) if complete else None
        return len(complete) - 1 - n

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


def _cell(text: str | None, path: Path, line: int, column: str) -> float:
    """One progress.csv cell as a float (empty: NaN); a `ConfigError` naming the file, line and column otherwise."""
    if text in ("", None):
        return float("nan")
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}, line {line}, column {column!r}: {text!r} is not a number") from None


def read_progress(path: Path) -> dict[str, list[float]]:
    """Columns of a `progress.csv` as float lists (empty cells as NaN). A last row still being
    written (no line end yet) is left out, as `copy_record` leaves it. A cell that is not a number
    is a `ConfigError` naming the file, its line, the column and the text."""
    reader = csv.DictReader(complete_rows(Path(path).read_text()).splitlines())
    cols: dict[str, list[float]] = {}
    for row in reader:
        for k in reader.fieldnames or []:
            cols.setdefault(k, []).append(_cell(row[k], Path(path), reader.line_num, k))
    return cols
