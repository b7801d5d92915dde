"""Checks shared by the mode-based settings of the tremor sources and references."""
from __future__ import annotations

from dataclasses import fields

from cosim_common.settings import ProblemList


def check_unused_fields(problems: ProblemList, settings, used: set[str], reason: str) -> None:
    """Report every field outside ``used`` whose value differs from its default: an option
    that would be ignored (``reason`` says why, e.g. "mode 'constant' uses only ...")."""
    defaults = type(settings)()
    for f in fields(settings):
        if f.name in used:
            continue
        value, default = getattr(settings, f.name), getattr(defaults, f.name)
        if value != default:
            problems.append(f"{f.name} is set to {value!r} but is not used: {reason}; "
                            f"leave it at {default!r}")
