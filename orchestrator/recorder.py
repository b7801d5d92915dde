"""Run recording: rows streamed to disk every step, finalised atomically.

During a run each row (float64) is appended to ``results.journal`` and flushed, so a run
that dies at step k leaves every step before k on disk. ``finalize`` turns the journal into
``results.csv`` (header of column names, one row per communication step, values in their
shortest exact form so they read back bit for bit; numpy and pandas read it directly)
by writing a temporary file and renaming it, and writes ``run.json`` (metadata) beside it.
``load_run`` reads a finished run, or the journal of one that never finished.
"""
from __future__ import annotations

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


class Recorder:
    def __init__(self, out_dir: Path, columns: list[str]):
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        for stale in (RESULTS, METADATA):
            (self.out_dir / stale).unlink(missing_ok=True)
        (self.out_dir / JOURNAL_COLUMNS).write_text(json.dumps(self.columns))
        self._journal = open(self.out_dir / JOURNAL, "wb")
        self.rows = 0

    def append(self, row) -> None:
        self._journal.write(array("d", row).tobytes())
        self._journal.flush()  # in the OS's hands: survives a crash of this process
        self.rows += 1

    def finalize(self, metadata: dict) -> Path:
        """Write results.csv and run.json atomically; remove the journal."""
        self._journal.close()
        data = _read_journal(self.out_dir, len(self.columns))
        partial = self.out_dir / f".{RESULTS}.partial"
        with open(partial, "w") as f:
            f.write(",".join(self.columns) + "\n")
            for row in data.tolist():
                f.write(",".join(map(repr, row)) + "\n")
        os.replace(partial, self.out_dir / RESULTS)
        meta_partial = self.out_dir / f".{METADATA}.partial"
        meta_partial.write_text(json.dumps(metadata, indent=1, default=str))
        os.replace(meta_partial, self.out_dir / METADATA)
        (self.out_dir / JOURNAL).unlink()
        (self.out_dir / JOURNAL_COLUMNS).unlink()
        return self.out_dir / RESULTS


def _read_journal(out_dir: Path, n_columns: int) -> np.ndarray:
    raw = np.fromfile(out_dir / JOURNAL, dtype=np.float64)
    rows = raw.size // n_columns  # a row cut by a crash is dropped
    return raw[: rows * n_columns].reshape(rows, n_columns)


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
        metadata = json.loads((run_dir / METADATA).read_text()) if (run_dir / METADATA).exists() else {}
        finished = True
    elif (run_dir / JOURNAL).exists():
        columns = json.loads((run_dir / JOURNAL_COLUMNS).read_text())
        data = _read_journal(run_dir, len(columns))
        metadata, finished = {}, False
    else:
        raise FileNotFoundError(f"{run_dir} holds no recorded run ({RESULTS} or {JOURNAL})")
    return RunData(run_dir, {c: data[:, i] for i, c in enumerate(columns)}, metadata, finished)
