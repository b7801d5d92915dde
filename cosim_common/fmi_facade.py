"""Thin PythonFMU facade shared by all tremor-cosim FMUs.

A facade declares its variables once, as a table of ``Var`` records (name, causality,
start, unit, description, direct feedthrough); ``fmu_build`` uses the same table to write
units and a correct ``ModelStructure`` into ``modelDescription.xml``. The facade never
raises into PythonFMU (whose binary would turn any exception into fmi2Fatal and drop the
instance): problems are logged with status fmi2Error and the call returns False, which the
status shim turns into fmi2Error. Subclasses implement ``make_core`` (parameters to core,
at exitInitializationMode) and ``step`` (inputs -> core -> outputs).
"""
from __future__ import annotations

import math
import traceback
from dataclasses import dataclass
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from cosim_common.settings import SettingsError

_TYPES = {bool: Boolean, int: Integer, float: Real, str: String}


@dataclass(frozen=True)
class Var:
    """One FMU variable.

    Attributes:
        name: FMI name (structured names such as ``ref_q_rud[3]`` are allowed).
        causality: ``input``, ``output`` or ``parameter``.
        start: start value; its Python type picks the FMI type (float, int, bool, str).
        unit: FMI unit name (``rad``, ``rad/s``, ``N.m``, ``s``, ``1``...); Real only.
        description: one line for tools and ``tremorsim info``.
        feedthrough: outputs only: names of the inputs the output depends on directly
            within a step (``()``: none, as for a state output; ``None``: all inputs).
        variability: FMI variability; default ``fixed`` for parameters, ``continuous`` for
            Real inputs/outputs, ``discrete`` for other types.
    """

    name: str
    causality: str
    start: Any
    unit: str = ""
    description: str = ""
    feedthrough: tuple[str, ...] | None = ()
    variability: str | None = None

    @property
    def fmi_type(self) -> str:
        return _TYPES[type(self.start)].__name__

    @property
    def fmi_variability(self) -> str:
        if self.variability:
            return self.variability
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if isinstance(self.start, float) else "discrete"


class CosimFacade(Fmi2Slave):
    """Base class of every tremor-cosim FMU script (one thin subclass per FMU)."""

    VARIABLES: tuple[Var, ...] = ()
    # inputs whose non-finite values the core handles itself (e.g. a controller riding
    # through a sensor dropout); every other non-finite Real input is an fmi2Error
    NON_FINITE_INPUTS: frozenset[str] = frozenset()
    author = "tremor-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {v.name: v.start for v in self.VARIABLES}
        self.spec = {v.name: v for v in self.VARIABLES}
        self.failed = False
        self.core = None
        self.start_time = 0.0
        for var in self.VARIABLES:
            self._register(var)
        # value reference -> name, for the per-step getReal/setReal paths (no lambdas there)
        self.real_names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, Real)}
        self.settable_reals = {vr: name for vr, name in self.real_names.items()
                               if self.spec[name].causality != "output"}

    def _register(self, var: Var) -> None:
        fmi_class = _TYPES[type(var.start)]
        values, name = self.values, var.name
        self.register_variable(fmi_class(
            name, causality=getattr(Fmi2Causality, var.causality),
            variability=getattr(Fmi2Variability, var.fmi_variability),
            description=var.description or None,
            getter=lambda: values[name],
            setter=None if var.causality == "output" else lambda value: values.__setitem__(name, value)))

    # --- error reporting --------------------------------------------------------------
    def fail(self, message: str) -> None:
        """Log ``message`` as an fmi2Error; the instance refuses to step from now on."""
        self.failed = True
        self.log(message, Fmi2Status.error, "logStatusError")

    def _guard(self, action, where: str) -> bool:
        try:
            action()
            return True
        except SettingsError as exc:
            for problem in exc.problems:
                self.fail(problem)
        except ValueError as exc:
            self.fail(str(exc))
        except Exception as exc:  # a bug, not bad input: report it with its origin
            origin = traceback.extract_tb(exc.__traceback__)[-1]
            self.fail(f"{where}: {type(exc).__name__}: {exc} "
                      f"({origin.filename}:{origin.lineno})")
        return False

    # --- FMI entry points -------------------------------------------------------------
    def get_real(self, vrs):
        values, names = self.values, self.real_names
        return [values[names[vr]] for vr in vrs]  # PythonFMU converts each with PyFloat_AsDouble

    def set_real(self, vrs, values):
        store, names = self.values, self.settable_reals
        # the per-step path (the controller's 120 preview values): one sum tells whether every
        # value is finite (a NaN or an infinity makes it non-finite; an overflow of large finite
        # values only sends them down the checked path), one dict update stores them
        if math.isfinite(sum(values)):
            try:
                store.update(zip([names[vr] for vr in vrs], values))
                return
            except KeyError:
                pass  # an unknown reference: the checked path below names it
        for vr, value in zip(vrs, values):
            name = names.get(vr)
            if name is None:
                self.fail(f"value reference {vr} is not a Real input or parameter of this FMU")
            elif not math.isfinite(value) and name not in self.NON_FINITE_INPUTS:
                self.fail(f"{name} must be a finite number ({self.spec[name].unit or '1'}), "
                          f"got {value!r}")
            else:
                store[name] = value

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = float(start_time)

    def exit_initialization_mode(self):
        if not self.failed:
            self._guard(self._initialize, "exitInitializationMode")

    def _initialize(self) -> None:
        self.core = self.make_core()
        self.publish_initial_outputs()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failed or self.core is None:
            self.log("the instance is in an error state (see the errors above); "
                     "free or reset it", Fmi2Status.error, "logStatusError")
            return False
        return self._guard(lambda: self.step(current_time, step_size), f"doStep at t={current_time:g} s")

    # --- for subclasses ---------------------------------------------------------------
    def make_core(self):
        """Build the pure-Python core from the parameters; raise SettingsError/ValueError."""
        raise NotImplementedError

    def publish_initial_outputs(self) -> None:
        """Write the outputs that hold after initialisation (default: keep start values)."""

    def step(self, current_time: float, step_size: float) -> None:
        """Read inputs, advance the core from ``current_time`` by ``step_size``, write outputs."""
        raise NotImplementedError


def parameters_from_settings(settings_class) -> tuple[Var, ...]:
    """FMU parameters mirroring a settings dataclass (defaults, units and descriptions from
    each field's metadata), so a facade never restates them."""
    import dataclasses

    defaults = settings_class()
    return tuple(
        Var(f.name, "parameter", getattr(defaults, f.name), unit=f.metadata.get("unit", ""),
            description=f.metadata.get("description", ""))
        for f in dataclasses.fields(settings_class))


def settings_from_parameters(settings_class, values: dict[str, Any]):
    """Instantiate ``settings_class`` from the facade's current parameter values."""
    import dataclasses

    return settings_class(**{f.name: values[f.name] for f in dataclasses.fields(settings_class)})
