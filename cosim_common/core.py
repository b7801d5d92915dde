"""The step protocol every core of the loop follows (plant, controller, predictor, tremor
source, reference, user intent), so that a core is driven the same way in a plain Python
loop, under its FMU facade and in a test.

Set-up is the constructor: it takes the core's validated settings (every problem listed at
once) and does the expensive work once. Then ``make_step(t, *inputs)`` is called once per
communication point ``t = t0 + k h`` (s), in increasing order, and returns the core's
outputs at ``t``:

* a core that integrates (``plant_exudyn.WristPlantSimulator``) advances from its last
  time to ``t`` with ``inputs`` held over that interval and returns the state at ``t``;
* every other core reads ``inputs`` as they are at ``t`` (the plant state, the observed
  tremor, the reference) and returns what it outputs at ``t`` (the command, the forecast
  for t + h .. t + N h, the torque, the preview).

A facade's ``doStep(t, h)`` calls ``make_step(t + h, ...)`` for a core without direct
feedthrough (its outputs after the step are the values at t + h) and ``make_step(t, ...)``
for one whose outputs follow its inputs at t.
"""
from __future__ import annotations

from typing import Any, Protocol


class Core(Protocol):
    """Set up from settings, then ``make_step(t, *inputs)`` per communication point."""

    def make_step(self, t: float, *inputs: Any) -> Any:
        """The core's outputs at time ``t`` (s) from ``inputs`` (module docstring)."""
