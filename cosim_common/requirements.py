"""What an FMU needs of the Python it runs in, checked when it is instantiated (standard
library only: this runs before any third-party import).

A built FMU carries ``resources/requirements.txt`` (``name==version`` per line: the
versions it was built and tested with, installable with ``pip install -r`` or
``pythonfmu deploy``) and, in ``resources/tremorcosim_build.json``, the names among them
that its code imports when instantiated. ``missing_requirement`` returns one message
naming the first of those that is missing or of another major.minor version, and the
Python found; ``unavailable_facade`` is then what the FMU's script exports instead of its
facade: an FMU whose every FMI call returns fmi2Error with that message.
"""
from __future__ import annotations

import json
import platform
import sys
from importlib import metadata
from pathlib import Path

REQUIREMENTS = "requirements.txt"
BUILD_INFO = "tremorcosim_build.json"


def read_requirements(text: str) -> dict[str, str]:
    """``name==version`` lines (comments and blank lines skipped) as a dict."""
    pins = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            pins[name.strip()] = version.strip()
    return pins


def missing_requirement(script: str) -> str | None:
    """The problem with the Python this FMU runs in, or None (also outside a built FMU,
    where the script has no requirements file beside it)."""
    resources = Path(script).resolve().parent
    try:
        pins = read_requirements((resources / REQUIREMENTS).read_text())
        checked = json.loads((resources / BUILD_INFO).read_text()).get("checked_requirements", [])
    except OSError:
        return None
    here = f"the Python at {sys.executable} (Python {platform.python_version()})"
    for name in checked:
        wanted = pins.get(name)
        try:
            found = metadata.version(name)
        except metadata.PackageNotFoundError:
            return (f"this FMU needs the Python package {name} (built and tested with {name}=={wanted}), "
                    f"which {here} does not have: pip install -r {resources / REQUIREMENTS}")
        if wanted and found.split(".")[:2] != wanted.split(".")[:2]:
            return (f"this FMU was built and tested with {name}=={wanted}; {here} has {name} {found} "
                    f"(a {'.'.join(wanted.split('.')[:2])}.x is needed): pip install -r {resources / REQUIREMENTS}")
    return None


def missing_module_message(module: str) -> str:
    """The message for a package a feature imports but this Python lacks (with the version
    the FMU was built and tested with, when its requirements file says so)."""
    resources = Path(__file__).resolve().parents[2]  # resources/<namespace>/cosim_common/
    top = (module or "?").split(".")[0]
    if top == Path(__file__).resolve().parents[1].name:  # this FMU's own code
        return (f"this FMU's module {module} is missing from {resources} (its unpacked folder was "
                "deleted or is incomplete)")
    try:
        pins = read_requirements((resources / REQUIREMENTS).read_text())
    except OSError:
        pins = {}
    dists = metadata.packages_distributions().get(top, [top])
    wanted = next((f"{d}=={pins[d]}" for d in dists + [top] if d in pins), None)
    return (f"this feature needs the Python package {top}"
            + (f" (built and tested with {wanted})" if wanted else "")
            + f", which the Python at {sys.executable} (Python {platform.python_version()}) does not have")


def unavailable_facade(problem: str):
    """A PythonFMU slave class whose every call logs ``problem`` as an fmi2Error and fails."""
    from pythonfmu import Fmi2Slave
    from pythonfmu.enums import Fmi2Status

    class Unavailable(Fmi2Slave):
        description = f"unavailable: {problem}"

        def _fail(self, *args, **kwargs):
            self.log(problem, Fmi2Status.error, "logStatusError")
            return False

        setup_experiment = enter_initialization_mode = exit_initialization_mode = _fail
        do_step = terminate = _fail

        def _values(self, vrs, *args):
            self._fail()
            return [0] * len(vrs)

        get_real = get_integer = get_boolean = _values

        def get_string(self, vrs):
            self._fail()
            return [""] * len(vrs)
        set_real = set_integer = set_boolean = set_string = _values

    return Unavailable
