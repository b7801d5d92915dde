"""Thin PythonFMU facade shared by all tremor-cosim FMUs.

A facade declares its variables once, as a table of ``Var`` records (name, causality,
start, unit, description, direct feedthrough); ``fmu_build`` uses the same table to write
units and a correct ``ModelStructure`` into ``modelDescription.xml``. The facade never
raises into PythonFMU (whose binary would turn any exception into fmi2Fatal and drop the
instance): problems are logged with status fmi2Error and the call returns False, which the
status shim turns into fmi2Error. Subclasses implement ``make_core`` (parameters to core,
at exitInitializationMode) and ``step`` (inputs -> core -> outputs).

The base also keeps the FMI 2.0 co-simulation state machine (instantiated, initialization
mode, step mode, terminated): a call out of order, an unknown value reference or one of
another type, a step that is not finite, not positive or not contiguous, an output that
turns non-finite or leaves its declared bound, and fmi2GetFMUstate (not supported) are
each an fmi2Error naming the call, the variable and the time.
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

# FMI 2.0 co-simulation states (section 4.2.4), as the error messages name them
INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED = (
    "instantiated", "initialization mode", "step mode", "terminated")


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
    # |output| above its bound means the core diverged (units of the variable)
    OUTPUT_BOUNDS: dict[str, float] = {}
    author = "tremor-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.values: dict[str, Any] = {v.name: v.start for v in self.VARIABLES}
        self.spec = {v.name: v for v in self.VARIABLES}
        self.failed = False
        self.core = None
        self.start_time = 0.0
        self.fmi_state = INSTANTIATED
        self._next_step_time: float | None = None
        for var in self.VARIABLES:
            self._register(var)
        # value reference -> name, for the per-step getReal/setReal paths (no lambdas there)
        self.real_names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, Real)}
        self.settable_reals = {vr: name for vr, name in self.real_names.items()
                               if self.spec[name].causality != "output"}
        self.input_reals = {vr: name for vr, name in self.real_names.items()
                            if self.spec[name].causality == "input"}
        self.real_outputs = tuple(v.name for v in self.VARIABLES
                                  if v.causality == "output" and isinstance(v.start, float))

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

    # --- FMI state machine -------------------------------------------------------------
    def _in_state(self, call: str, *allowed: str) -> bool:
        """True when ``call`` is allowed now; otherwise an fmi2Error naming the state."""
        if self.fmi_state in allowed:
            return True
        self.log(f"{call} is not allowed in {self.fmi_state} (allowed in: {', '.join(allowed)})",
                 Fmi2Status.error, "logStatusError")
        return False

    def _variable(self, call: str, vr, fmi_class):
        """The name of the variable ``vr`` when it exists and is of ``fmi_class``, else None."""
        var = self.vars.get(vr)
        if var is None:
            self.log(f"{call}: value reference {vr} does not exist in this FMU", Fmi2Status.error,
                     "logStatusError")
            return None
        if not isinstance(var, fmi_class):
            self.log(f"{call}: {var.name} (value reference {vr}) is a {type(var).__name__}, not a "
                     f"{fmi_class.__name__}", Fmi2Status.error, "logStatusError")
            return None
        return var.name

    def _settable(self, call: str, name: str) -> bool:
        causality = self.spec[name].causality
        if causality == "output":
            self.log(f"{call}: {name} is an output", Fmi2Status.error, "logStatusError")
            return False
        if causality == "parameter" and self.fmi_state not in (INSTANTIATED, INITIALIZATION):
            self.log(f"{call}: {name} is a fixed parameter, settable only before "
                     f"exitInitializationMode (the instance is in {self.fmi_state})",
                     Fmi2Status.error, "logStatusError")
            return False
        return self._in_state(call, INSTANTIATED, INITIALIZATION, STEPPING)

    def _get(self, call: str, vrs, fmi_class, cast, placeholder):
        values = self.values
        out = []
        for vr in vrs:
            name = self._variable(call, vr, fmi_class)
            out.append(placeholder if name is None else cast(values[name]))
        return out

    def _set(self, call: str, vrs, new_values, fmi_class, check) -> None:
        """Store each value whose reference, type, state and ``check(name, value)`` (an
        error message or None) allow it."""
        for vr, value in zip(vrs, new_values):
            name = self._variable(call, vr, fmi_class)
            if name is None or not self._settable(call, name):
                continue
            problem = check(name, value)
            if problem:
                self.fail(problem)
            else:
                self.values[name] = value

    # --- FMI entry points (never raise: PythonFMU would report fmi2Fatal) ---------------
    def get_real(self, vrs):
        values, names = self.values, self.real_names
        try:
            return [values[names[vr]] for vr in vrs]  # PythonFMU converts each with PyFloat_AsDouble
        except KeyError:  # rare path: name the bad reference
            return self._get("fmi2GetReal", vrs, Real, float, math.nan)

    def get_integer(self, vrs):
        return self._get("fmi2GetInteger", vrs, Integer, int, 0)

    def get_boolean(self, vrs):
        return self._get("fmi2GetBoolean", vrs, Boolean, bool, False)

    def get_string(self, vrs):
        return self._get("fmi2GetString", vrs, String, str, "")

    def set_real(self, vrs, values):
        store = self.values
        if self.fmi_state == STEPPING:
            # the per-step path (the controller's 120 preview values), for inputs only so that
            # no parameter bypasses its state check: one sum tells whether every value is
            # finite (a NaN or an infinity makes it non-finite; an overflow of large finite
            # values only sends them down the checked path), one dict update stores them
            if math.isfinite(sum(values)):
                try:
                    store.update(zip([self.input_reals[vr] for vr in vrs], values))
                    return
                except KeyError:
                    pass  # a parameter, an output or an unknown reference: the checked path names it
        else:  # parameters: check state and causality
            return self._set("fmi2SetReal", vrs, values, Real, self._real_problem)
        names = self.settable_reals
        for vr, value in zip(vrs, values):
            name = names.get(vr)
            if name is None or self.spec[name].causality == "parameter":
                self._set("fmi2SetReal", [vr], [value], Real, self._real_problem)
            elif not math.isfinite(value) and name not in self.NON_FINITE_INPUTS:
                self.fail(self._real_problem(name, value))
            else:
                store[name] = value

    def _real_problem(self, name: str, value) -> str | None:
        if math.isfinite(value) or name in self.NON_FINITE_INPUTS:
            return None
        return f"{name} must be a finite number ({self.spec[name].unit or '1'}), got {value!r}"

    def set_integer(self, vrs, values):
        self._set("fmi2SetInteger", vrs, values, Integer, lambda name, value: None)

    def set_boolean(self, vrs, values):
        self._set("fmi2SetBoolean", vrs, [bool(v) for v in values], Boolean, lambda name, value: None)

    def set_string(self, vrs, values):
        self._set("fmi2SetString", vrs, values, String, lambda name, value: None)

    def setup_experiment(self, start_time, stop_time, tolerance):
        if not self._in_state("fmi2SetupExperiment", INSTANTIATED):
            return
        if not math.isfinite(start_time):
            self.fail(f"fmi2SetupExperiment: startTime must be a finite number (s), got {start_time!r}")
            return
        self.start_time = float(start_time)

    def enter_initialization_mode(self):
        if self._in_state("fmi2EnterInitializationMode", INSTANTIATED):
            self.fmi_state = INITIALIZATION

    def exit_initialization_mode(self):
        if not self._in_state("fmi2ExitInitializationMode", INITIALIZATION):
            return
        self.fmi_state = STEPPING
        self._next_step_time = self.start_time
        if not self.failed:
            self._guard(self._initialize, "exitInitializationMode")

    def terminate(self):
        if self._in_state("fmi2Terminate", INITIALIZATION, STEPPING):
            self.fmi_state = TERMINATED

    def _get_fmu_state(self):
        self.log("fmi2GetFMUstate is not supported by this FMU", Fmi2Status.error, "logStatusError")
        return {}

    def _set_fmu_state(self, state):
        self.log("fmi2SetFMUstate is not supported by this FMU", Fmi2Status.error, "logStatusError")

    def _initialize(self) -> None:
        self.core = self.make_core()
        self.publish_initial_outputs()

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self._in_state("fmi2DoStep", STEPPING):
            return False
        if self.failed or self.core is None:
            self.log("the instance is in an error state (see the errors above); "
                     "free or reset it", Fmi2Status.error, "logStatusError")
            return False
        problem = self._step_problem(current_time, step_size)
        if problem:
            self.fail(f"fmi2DoStep: {problem}")
            return False
        if not self._guard(lambda: self.step(current_time, step_size), f"doStep at t={current_time:g} s"):
            return False
        self._next_step_time = current_time + step_size
        return self._outputs_sound(self._next_step_time)

    def _step_problem(self, t: float, h: float) -> str | None:
        if not (math.isfinite(h) and h > 0.0):
            return f"communicationStepSize must be a finite number > 0 s, got {h!r}"
        if not math.isfinite(t):
            return f"currentCommunicationPoint must be a finite number (s), got {t!r}"
        expected = self._next_step_time
        if abs(t - expected) > 1e-9 * max(1.0, abs(expected)):
            return (f"currentCommunicationPoint must continue from the last step at {expected:.9g} s "
                    f"(no jumps), got {t:.9g} s")
        return None

    def _outputs_sound(self, t: float) -> bool:
        """False (with an fmi2Error naming the output) once an output is non-finite or out of
        its bound: the core diverged and the instance stops."""
        values, bounds = self.values, self.OUTPUT_BOUNDS
        if math.isfinite(sum(values[name] for name in self.real_outputs)) and all(
                abs(values[name]) <= bound for name, bound in bounds.items()):
            return True
        for name in self.real_outputs:
            value, bound = values[name], bounds.get(name, math.inf)
            if not math.isfinite(value) or abs(value) > bound:
                limit = f" (bound {bound:g} {self.spec[name].unit or '1'})" if math.isfinite(bound) else ""
                inputs = ", ".join(f"{v.name}={values[v.name]!r}" for v in self.VARIABLES
                                   if v.causality == "input" and values[v.name] != v.start)
                self.fail(f"{name} diverged at t = {t:.9g} s: {value!r}{limit}; inputs of the step "
                          f"(those off their start values): {inputs[:1000] or 'none'}")
                return False
        return True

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
