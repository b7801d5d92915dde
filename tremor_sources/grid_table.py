"""A signal of continuous time, tabulated on the loop's grid ``start + k h`` block by block.

A source asked for its signal at the same few grid times every step (now, one step ahead,
a sensor's whole-step delay, an oracle's preview) evaluates it once per block of
``block`` steps (one vectorised call) and reads rows of that block afterwards: a table
lookup in place of a dozen numpy calls per step. A time off the grid (a delay that is not
a whole number of steps, a caller with its own clock) is evaluated directly, as is one the
signal cannot give in a block (past a replayed record's end: its own error, raised as
before).

A tabulated value is the signal at the grid time ``start + k h`` rather than at the time
asked for, which differs from it by a few units in the last place (``t`` summed step by
step against ``start + k h``); the values agree to that rounding (about 1e-16 relative;
tests/unit/test_tremor_source.py bounds it at 1e-13 N*m).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

# a time within this many units in the last place of a grid time is that grid time
GRID_ULPS = 16.0
EPS = float(np.finfo(float).eps)


class GridTable:
    """``signal(times) -> (len(times), width)`` tabulated at ``start + k h``, k >= 0.

    Args:
        signal: the signal as a function of an array of times (s).
        start: the grid's first time (s).
        h: the grid's spacing (s), > 0.
        block: grid steps per evaluation: a block serves this many calls that each move on
            by one step.
        limit: the last time the signal can be evaluated at (s; None: no end).
    """

    def __init__(self, signal: Callable, start: float, h: float, block: int = 100, limit: float | None = None):
        self.signal, self.start, self.h, self.block = signal, float(start), float(h), int(block)
        self.last_index = None if limit is None else int(np.floor((limit - self.start) / self.h + 1e-9))
        self._first = 0                    # grid index of the table's first row
        self._rows = np.zeros((0, 0))

    def index(self, t: float) -> int | None:
        """The grid index of ``t`` (s), or None when ``t`` is off the grid."""
        k = round((t - self.start) / self.h)
        if k >= 0 and abs(t - (self.start + k * self.h)) <= GRID_ULPS * EPS * max(abs(t), self.h):
            return k
        return None

    def rows(self, k_low: int, k_high: int) -> np.ndarray | None:
        """Rows for grid indices ``k_low .. k_high`` (inclusive; a view), or None when the
        signal cannot give them in a block (past its ``limit``)."""
        first = self._first
        if k_low < first or k_high >= first + len(self._rows):
            if k_low < 0 or (self.last_index is not None and k_high > self.last_index):
                return None
            first, last = k_low, k_high + self.block
            if self.last_index is not None:
                last = min(last, self.last_index)
            self._rows = np.asarray(self.signal(self.start + self.h * np.arange(first, last + 1)))
            self._first = first
        return self._rows[k_low - first:k_high - first + 1]
