"""Strict settings support: every problem is collected and reported at once.

Settings of each component are dataclasses whose ``validate()`` returns a list of
human-readable problems, each naming the field, the allowed range with its unit and the
value received. ``SettingsError`` (a ``ValueError``) carries that list.
"""
from __future__ import annotations

import math
from dataclasses import field
from typing import Any, Iterable


class SettingsError(ValueError):
    """One or more settings are invalid; ``problems`` lists each of them."""

    def __init__(self, problems: Iterable[str], context: str = "settings"):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid {context} ({len(self.problems)} problem(s)):\n{lines}")


class ProblemList(list):
    """A list of problem strings with helpers for the usual range checks."""

    def check_finite(self, name: str, value: float, unit: str = "") -> bool:
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            self.append(f"{name} must be a finite number{_unit(unit)}, got {value!r}")
            return False
        return True

    def check_range(self, name: str, value: float, low: float | None, high: float | None,
                    unit: str = "", low_open: bool = False, high_open: bool = False) -> None:
        """Check ``low <= value <= high`` (strict where ``*_open``); ``None`` means unbounded."""
        if not self.check_finite(name, value, unit):
            return
        too_low = low is not None and (value <= low if low_open else value < low)
        too_high = high is not None and (value >= high if high_open else value > high)
        if too_low or too_high:
            self.append(f"{name} must be in {_interval(low, high, low_open, high_open)}{_unit(unit)}, "
                        f"got {value!r}")

    def check_choice(self, name: str, value: Any, choices: Iterable[Any]) -> None:
        choices = list(choices)
        if value not in choices:
            self.append(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")

    def check_bool(self, name: str, value: Any) -> None:
        if not isinstance(value, bool):
            self.append(f"{name} must be True or False, got {value!r}")

    def raise_if_any(self, context: str = "settings") -> None:
        if self:
            raise SettingsError(self, context)


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _interval(low, high, low_open, high_open) -> str:
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{left}{lo}, {hi}{right}"



def setting(default, unit: str, description: str):
    """A settings dataclass field with its FMI unit (``""`` for non-Real) and a one-line
    description; ``cosim_common.fmi_facade.parameters_from_settings`` turns such fields
    into FMU parameters, so names, defaults and units have one source."""
    return field(default=default, metadata={"unit": unit, "description": description})
