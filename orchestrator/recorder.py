"""Run recording: a locked run folder, rows streamed to disk every step, finalised atomically.

A run folder belongs to one run at a time: ``RunFolder`` takes an exclusive lock on
``.run.lock`` (released by the kernel when the process ends, however it ends) and refuses a
second run with a message naming the holder. ``run.json`` is written when the run starts
(``status: running``) and rewritten at the end (``completed``, ``failed`` or
``interrupted``); a folder whose run.json still says ``running`` while nobody holds the lock
was left by a killed run, which ``load_run`` reports (``status: killed``).

During a run each row (float64) is appended to ``results.journal`` and flushed, so a run
that dies at step k leaves every step before k on disk. ``finalize`` turns the journal into
``results.csv`` (header of column names, one row per communication step, values in their
shortest exact form so they read back bit for bit; numpy and pandas read it directly),
streaming it in blocks of rows read from the journal (memory does not grow with the run's
length), by writing a temporary file and renaming it, and rewrites ``run.json`` beside it.
``load_run`` reads a finished run, or the journal of one that never finished.
"""
from __future__ import annotations

import datetime
import errno
import fcntl
import json
import os
from array import array
from dataclasses import dataclass
from pathlib import Path

import numpy as np

JOURNAL = "results.journal"
JOURNAL_COLUMNS = "results.journal.columns.json"
RESULTS = "results.csv"
METADATA = "run.json"
RUN_LOG = "run.log"
LOCK = ".run.lock"
FINALIZE_BLOCK = 1024  # rows read and converted at a time


class RunFolderError(OSError):
    """The run folder cannot be used (busy with another run, or not writable)."""


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def write_atomically(path: Path, text: str) -> None:
    partial = path.with_name(f".{path.name}.partial")
    try:
        partial.write_text(text)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


class RunFolder:
    """The folder of one run, held under an exclusive lock from ``open`` to ``close``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._lock = None

    def open(self, metadata: dict) -> "RunFolder":
        """Lock the folder (creating it), clear a previous run's results and write run.json
        with ``status: running``. Raises RunFolderError naming the folder and the reason."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            lock = open(self.path / LOCK, "a+")
        except OSError as exc:
            raise RunFolderError(exc.errno, f"cannot write the run folder {self.path}: "
                                 f"{exc.strerror or exc}") from None
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "another process"
            lock.close()
            raise RunFolderError(errno.EBUSY, f"the run folder {self.path} is in use by another run "
                                 f"({holder}); give this run its own folder (--out)") from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()}, since {_now()}")
        lock.flush()
        self._lock = lock
        for stale in (RESULTS, METADATA, JOURNAL, JOURNAL_COLUMNS, RUN_LOG):
            (self.path / stale).unlink(missing_ok=True)
        self.write_metadata({**metadata, "status": "running", "pid": os.getpid(), "started_at": _now()})
        return self

    def write_metadata(self, metadata: dict) -> None:
        write_atomically(self.path / METADATA, json.dumps(metadata, indent=1, default=str))

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()  # releases the lock
            self._lock = None


class Recorder:
    def __init__(self, out_dir: Path, columns: list[str]):
        self.out_dir = Path(out_dir)
        self.columns = list(columns)
        (self.out_dir / JOURNAL_COLUMNS).write_text(json.dumps(self.columns))
        self._journal = open(self.out_dir / JOURNAL, "wb")
        self.rows = 0

    def append(self, row) -> None:
        self._journal.write(array("d", row).tobytes())
        self._journal.flush()  # in the OS's hands: survives a crash of this process
        self.rows += 1

    def finalize(self, metadata: dict) -> Path:
        """Write results.csv, streamed from the journal, and run.json, each atomically;
        remove the journal."""
        self._journal.close()
        partial = self.out_dir / f".{RESULTS}.partial"
        try:
            with open(partial, "w") as f:
                f.write(",".join(self.columns) + "\n")
                for block in _journal_blocks(self.out_dir, len(self.columns)):
                    f.write("".join(",".join(map(repr, row)) + "\n" for row in block.tolist()))
            os.replace(partial, self.out_dir / RESULTS)
        finally:
            partial.unlink(missing_ok=True)
        write_atomically(self.out_dir / METADATA, json.dumps(metadata, indent=1, default=str))
        (self.out_dir / JOURNAL).unlink()
        (self.out_dir / JOURNAL_COLUMNS).unlink()
        return self.out_dir / RESULTS

    def close(self) -> None:
        self._journal.close()


def _whole_rows(path: Path, n_columns: int) -> int:
    return path.stat().st_size // (8 * n_columns)  # a row cut by a crash is dropped


def _read_journal(out_dir: Path, n_columns: int) -> np.ndarray:
    path = out_dir / JOURNAL
    rows = _whole_rows(path, n_columns)
    return np.fromfile(path, dtype=np.float64, count=rows * n_columns).reshape(rows, n_columns)


def _journal_blocks(out_dir: Path, n_columns: int):
    """The journal's whole rows, ``FINALIZE_BLOCK`` at a time (read as they are used)."""
    path = out_dir / JOURNAL
    rows = _whole_rows(path, n_columns)
    with open(path, "rb") as f:
        for start in range(0, rows, FINALIZE_BLOCK):
            n = min(FINALIZE_BLOCK, rows - start)
            yield np.fromfile(f, dtype=np.float64, count=n * n_columns).reshape(n, n_columns)


def _run_metadata(run_dir: Path) -> dict:
    """run.json, with ``status: killed`` when it says running but no process holds the lock."""
    path = run_dir / METADATA
    if not path.exists():
        return {}
    metadata = json.loads(path.read_text())
    if metadata.get("status") == "running" and not _locked(run_dir):
        metadata["status"] = "killed"
    return metadata


def _locked(run_dir: Path) -> bool:
    try:
        with open(run_dir / LOCK) as lock:
            fcntl.flock(lock, fcntl.LOCK_SH | fcntl.LOCK_NB)
            return False
    except BlockingIOError:
        return True
    except OSError:
        return False


@dataclass
class RunData:
    """A recorded run: ``signals[name]`` arrays (``time`` first) and its metadata."""

    path: Path
    signals: dict[str, np.ndarray]
    metadata: dict
    finished: bool

    @property
    def time(self) -> np.ndarray:
        return self.signals["time"]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"{self.path}: no signal {name!r}; recorded: {', '.join(self.signals)}") from None


def load_run(run_dir: Path) -> RunData:
    run_dir = Path(run_dir)
    results = run_dir / RESULTS
    if results.exists():
        with open(results) as f:
            columns = f.readline().strip().split(",")
        data = np.loadtxt(results, delimiter=",", skiprows=1, ndmin=2)
        metadata = _run_metadata(run_dir)
        finished = True
    elif (run_dir / JOURNAL).exists():
        columns = json.loads((run_dir / JOURNAL_COLUMNS).read_text())
        data = _read_journal(run_dir, len(columns))
        metadata, finished = _run_metadata(run_dir), False
    else:
        raise FileNotFoundError(f"{run_dir} holds no recorded run ({RESULTS} or {JOURNAL})")
    return RunData(run_dir, {c: data[:, i] for i, c in enumerate(columns)}, metadata, finished)
