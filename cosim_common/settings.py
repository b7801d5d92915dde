"""Strict settings support: every problem is collected and reported at once.

Settings of each component are dataclasses whose ``validate()`` returns a list of
human-readable problems, each naming the field, the allowed range with its unit and the
value received. ``SettingsError`` (a ``ValueError``) carries that list.
"""
from __future__ import annotations

import math
from dataclasses import field, fields, replace
from typing import Any, Iterable, Mapping


class SettingsError(ValueError):
    """One or more settings are invalid; ``problems`` lists each of them."""

    def __init__(self, problems: Iterable[str], context: str = "settings"):
        self.problems = list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid {context} ({len(self.problems)} problem(s)):\n{lines}")


def integer_problem(name: str, value: Any, low: int, high: int | None = None, unit: str = "") -> str | None:
    """The problem with ``value`` unless it is an integer (not a bool) in ``[low, high]``
    (``high`` ``None``: no upper bound), else ``None``."""
    if isinstance(value, int) and not isinstance(value, bool) and low <= value and (high is None or value <= high):
        return None
    allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
    return f"{name} must be an integer {allowed}{_unit(unit)}, got {value!r}"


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

    def check_integer(self, name: str, value: Any, low: int, high: int | None = None, unit: str = "") -> bool:
        """Check ``integer_problem``; returns whether ``value`` passes."""
        problem = integer_problem(name, value, low, high, unit)
        if problem:
            self.append(problem)
        return problem is None

    def check_integers(self, settings: Any, limits: Iterable[tuple], prefix: str = "") -> bool:
        """``check_integer`` for each ``(field, low, high[, unit])`` of ``settings`` (the
        problems name ``prefix + field``); returns whether all of them pass."""
        results = [self.check_integer(prefix + name, getattr(settings, name), *bounds)
                   for name, *bounds in limits]
        return all(results)

    def check_ranges(self, settings: Any, names: Iterable[str], low: float | None, high: float | None,
                     unit: str = "", low_open: bool = False, high_open: bool = False) -> None:
        """``check_range`` of each field ``names`` of ``settings`` against the same bounds."""
        for name in names:
            self.check_range(name, getattr(settings, name), low, high, unit, low_open, high_open)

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


def settings_from_mapping(cls, options: Mapping[str, Any], context: str, base: Any = None):
    """Settings of dataclass ``cls`` from a mapping (a JSON or TOML table), starting from
    ``base`` (default: the class's defaults): an unknown key is a ``SettingsError`` naming
    the known ones, lists become tuples, and the result is validated (every problem at once).
    ``context`` names the settings in the error."""
    known = {f.name for f in fields(cls)}
    ProblemList(f"unknown option {u!r}; options: {', '.join(sorted(known))}"
                for u in sorted(set(options) - known)).raise_if_any(context)
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}
    settings = cls(**values) if base is None else replace(base, **values)
    ProblemList(settings.validate()).raise_if_any(context)
    return settings


def setting(default, unit: str, description: str):
    """A settings dataclass field with its FMI unit (``""`` for non-Real) and a one-line
    description; ``cosim_common.fmi_facade.parameters_from_settings`` turns such fields
    into FMU parameters, so names, defaults and units have one source."""
    return field(default=default, metadata={"unit": unit, "description": description})
