"""Thin PythonFMU facade shared by all tremor-cosim FMUs.

A facade declares its variables once, as a table of ``Var`` records (name, causality,
start, unit, description, direct feedthrough); ``fmu_build`` uses the same table to write
units and a correct ``ModelStructure`` into ``modelDescription.xml``. The facade never
raises into PythonFMU (whose binary would turn any exception into fmi2Fatal and drop the
instance): problems are logged with status fmi2Error and the call returns False, which the
status shim turns into fmi2Error. Subclasses implement ``make_core`` (parameters to core,
at exitInitializationMode), ``evaluate`` and ``step``.

Step semantics (FMI 2.0, 4.2.4): the outputs read at a communication point t are values at
t. An output with direct feedthrough follows the inputs set at t: ``evaluate`` computes
those outputs from the inputs and the state at t, on the first get after an input changed
(and before ``doStep`` if nobody read them); ``step(t, h)`` then advances the state to
t + h. A master that orders feedthrough (Gauss-Seidel: set inputs, get, doStep) thus closes
a loop without delay through standard calls only; a Jacobi master (libcosim, FMPy's SSP
runner: doStep all, then get and set) reads those outputs after doStep with the inputs
of t still set, one step late. For such masters an FMU with feedthrough may offer
``output_timing = "next_step"`` (``OUTPUT_TIMING``): doStep(t, h) publishes, from the
inputs at t, the values for the step being entered at t + h, and no output follows the
inputs within a step, so every master gives the same answer.

In Initialization Mode a get computes the outputs at the start time from the values set so
far, on a provisional core (masters such as libcosim pass initial values along in that
mode); exitInitializationMode builds the core afresh from the final values.

The base also keeps the FMI 2.0 co-simulation state machine (instantiated, initialization
mode, step mode, terminated): a call out of order, an unknown value reference or one of
another type, a step that is not finite, not positive or not contiguous, an output that
turns non-finite or leaves its declared bound, and fmi2GetFMUstate (not supported) are
each an fmi2Error naming the call, the variable and the time.
"""
from __future__ import annotations

import math
import operator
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


OUTPUT_TIMINGS = ("feedthrough", "next_step")
MAX_KEPT_GETTERS = 16   # lists of references whose getters an instance keeps


def _list_getter(names: list[str]):
    """``values -> [values[name] for name in names]``, the lookups in one C call."""
    if len(names) > 1:
        getter = operator.itemgetter(*names)
        return lambda values: list(getter(values))
    return lambda values: [values[name] for name in names]


def _located(where: str, t: float | None) -> str:
    return where if t is None else f"{where} at t={t:g} s"


def output_timing_parameter(next_step: str) -> Var:
    """The ``output_timing`` parameter of an FMU with direct feedthrough; ``next_step`` says
    what that FMU does in that timing."""
    return Var("output_timing", "parameter", "feedthrough", "",
               "feedthrough: outputs at t follow the inputs set at t (zero delay under a master "
               "that orders feedthrough, e.g. tremorsim's Gauss-Seidel; one step late under a "
               f"Jacobi master such as libcosim); next_step: {next_step} (the same answer under "
               "every master)")


class CosimFacade(Fmi2Slave):
    """Base class of every tremor-cosim FMU script (one thin subclass per FMU)."""

    VARIABLES: tuple[Var, ...] = ()
    # inputs whose non-finite values the core handles itself (e.g. a controller riding
    # through a sensor dropout); every other non-finite Real input is an fmi2Error
    NON_FINITE_INPUTS: frozenset[str] = frozenset()
    # |output| above its bound means the core diverged (units of the variable)
    OUTPUT_BOUNDS: dict[str, float] = {}
    # canHandleVariableCommunicationStepSize: True only if every step size > 0 works
    VARIABLE_STEP: bool = True
    # answer gets in Initialization Mode from a provisional core (False for a core whose
    # construction has side effects, such as connecting to a device)
    PROVISIONAL_OUTPUTS: bool = True
    author = "tremor-cosim"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        if self.resources:
            follow_resources(type(self).__module__, self.resources)
        self.values: dict[str, Any] = {v.name: v.start for v in self.VARIABLES}
        self.spec = {v.name: v for v in self.VARIABLES}
        self.failed = False
        self.core = None
        self.start_time = 0.0
        self.fmi_state = INSTANTIATED
        self.time = 0.0             # the current communication point (s)
        self.stale = False          # an input changed since the feedthrough outputs were computed
        for var in self.VARIABLES:
            self._register(var)
        # value reference -> name, for the per-step getReal/setReal paths (no lambdas there)
        self.real_names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, Real)}
        self.settable_reals = {vr: name for vr, name in self.real_names.items()
                               if self.spec[name].causality != "output"}
        self.input_reals = {vr: name for vr, name in self.real_names.items()
                            if self.spec[name].causality == "input"}
        self._input_vrs, self._input_keys = None, None   # the last set_real's references and names
        self._real_getters = {}   # get_real's lists of references -> their getter
        # Integer and Boolean references -> names, for the per-step gets
        self.typed_names = {fmi_class: {vr: v.name for vr, v in self.vars.items() if isinstance(v, fmi_class)}
                            for fmi_class in (Integer, Boolean)}
        self.real_outputs = tuple(v.name for v in self.VARIABLES
                                  if v.causality == "output" and isinstance(v.start, float))
        self.feedthrough_vrs = frozenset(
            vr for vr, var in self.vars.items()
            if self.spec[var.name].causality == "output" and self.spec[var.name].feedthrough != ())

    @property
    def next_step_timing(self) -> bool:
        """True with ``output_timing = "next_step"`` (no output follows the inputs within a step)."""
        return self.values.get("output_timing") == "next_step"

    def _register(self, var: Var) -> None:
        fmi_class = _TYPES[type(var.start)]
        values, name = self.values, var.name
        self.register_variable(fmi_class(
            name, causality=getattr(Fmi2Causality, var.causality),
            variability=getattr(Fmi2Variability, var.fmi_variability),
            description=var.description or None,
            getter=lambda: values[name],
            # the set_* entry points below bypass this setter (they check state, type and
            # value); it refers to no instance, so a freed instance leaves no reference cycle
            setter=None if var.causality == "output" else lambda value: values.__setitem__(name, value)))

    # --- error reporting --------------------------------------------------------------
    def fail(self, message: str) -> None:
        """Log ``message`` as an fmi2Error; the instance refuses to step from now on."""
        self.failed = True
        self.log(message, Fmi2Status.error, "logStatusError")

    def _guard(self, action, where: str, t: float | None = None) -> bool:
        """Run ``action``; False (the problem logged as an fmi2Error) if it raised. ``where``
        names the call in the message, with `` at t=... s`` when ``t`` is given (formatted only
        on failure: this runs at every get and doStep)."""
        try:
            action()
            return True
        except SettingsError as exc:
            for problem in exc.problems:
                self.fail(problem)
        except ValueError as exc:
            self.fail(str(exc))
        except ImportError as exc:  # a third-party package this feature needs is missing
            from cosim_common.requirements import missing_module_message

            self.fail(f"{_located(where, t)}: {missing_module_message(exc.name)}")
        except Exception as exc:  # a bug, not bad input: report it with its origin
            origin = traceback.extract_tb(exc.__traceback__)[-1]
            self.fail(f"{_located(where, t)}: {type(exc).__name__}: {exc} "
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
                continue
            if self.fmi_state == INITIALIZATION or (
                    self.spec[name].causality == "input" and self.values[name] != value):
                self.stale = True  # (an unchanged input leaves the outputs valid)
            self.values[name] = value

    # --- FMI entry points (never raise: PythonFMU would report fmi2Fatal) ---------------
    def _refresh(self, vrs) -> None:
        """Compute the feedthrough outputs from the inputs set at the current time, once
        per input change, when one of ``vrs`` is such an output."""
        if not self.stale:
            return
        if self.fmi_state == INITIALIZATION:
            if self.PROVISIONAL_OUTPUTS:
                self.stale = False
                self._provisional_outputs()
            return
        if self.core is not None and not self.failed and not self.feedthrough_vrs.isdisjoint(vrs):
            self.stale = False
            if self._guard(lambda: self.evaluate(self.time), "get", self.time):
                self._outputs_sound(self.time)

    def get_real(self, vrs):
        self._refresh(vrs)
        # a master reads the same few lists of references every step: a getter is kept for
        # each (one C call for the 40 values of a preview instead of two dict lookups per value)
        key = tuple(vrs)
        read = self._real_getters.get(key)
        if read is None:
            try:
                names = [self.real_names[vr] for vr in vrs]
            except KeyError:  # rare path: name the bad reference
                return self._get("fmi2GetReal", vrs, Real, float, math.nan)
            if len(self._real_getters) >= MAX_KEPT_GETTERS:
                self._real_getters.clear()
            read = self._real_getters[key] = _list_getter(names)
        return read(self.values)  # PythonFMU converts each with PyFloat_AsDouble

    def get_integer(self, vrs):
        self._refresh(vrs)
        return self._typed_get("fmi2GetInteger", vrs, Integer, int, 0)

    def get_boolean(self, vrs):
        self._refresh(vrs)
        return self._typed_get("fmi2GetBoolean", vrs, Boolean, bool, False)

    def _typed_get(self, call: str, vrs, fmi_class, cast, placeholder):
        values, names = self.values, self.typed_names[fmi_class]
        try:
            return [cast(values[names[vr]]) for vr in vrs]
        except KeyError:  # rare path: name the bad reference
            return self._get(call, vrs, fmi_class, cast, placeholder)

    def get_string(self, vrs):
        self._refresh(vrs)
        return self._get("fmi2GetString", vrs, String, str, "")

    def set_real(self, vrs, values):
        store = self.values
        if self.fmi_state == STEPPING:
            # the per-step path (the controller's 120 preview values), for inputs only so that
            # no parameter bypasses its state check: one sum tells whether every value is
            # finite (a NaN or an infinity makes it non-finite; an overflow of large finite
            # values only sends them down the checked path), one list comparison whether any
            # changed (a changed one makes the feedthrough outputs stale), one dict update
            # stores them
            # (a master sends the same references every step: their names are kept)
            if math.isfinite(sum(values)):
                if vrs == self._input_vrs:
                    keys = self._input_keys
                else:
                    try:
                        keys = [self.input_reals[vr] for vr in vrs]
                        self._input_vrs, self._input_keys = list(vrs), keys
                    except KeyError:
                        keys = None  # a parameter, an output or an unknown reference: the checked path names it
                if keys is not None:
                    if not self.stale and list(map(store.get, keys)) != list(values):
                        self.stale = True
                    store.update(zip(keys, values))
                    return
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
                if store[name] != value:
                    self.stale = True  # (an unchanged input leaves the outputs valid)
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
        self.start_time = self.time = float(start_time)

    def enter_initialization_mode(self):
        if self._in_state("fmi2EnterInitializationMode", INSTANTIATED):
            self.fmi_state = INITIALIZATION
            self.stale = True

    def _provisional_outputs(self) -> None:
        """The outputs at the start time from the values set so far (Initialization Mode)."""
        try:
            self.core = self.make_core()
            self.time = self.start_time
            self.publish_initial_outputs()
            self.evaluate(self.start_time)
        except Exception:  # values still incomplete: exitInitializationMode reports the problem
            self.core = None

    def exit_initialization_mode(self):
        if not self._in_state("fmi2ExitInitializationMode", INITIALIZATION):
            return
        self.fmi_state = STEPPING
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
        if "output_timing" in self.values and self.values["output_timing"] not in OUTPUT_TIMINGS:
            raise ValueError(f"output_timing must be one of {', '.join(OUTPUT_TIMINGS)}, "
                             f"got {self.values['output_timing']!r}")
        self.core = self.make_core()
        self.time = self.start_time
        self.publish_initial_outputs()
        self.stale = bool(self.feedthrough_vrs)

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
        if self.stale:  # nobody read the feedthrough outputs since the inputs changed
            self._refresh(self.feedthrough_vrs)
            if self.failed:
                return False
        if not self._guard(lambda: self.step(current_time, step_size), "doStep", current_time):
            return False
        self.time = current_time + step_size
        # the state moved: outputs with feedthrough are recomputed on the next get
        self.stale = bool(self.feedthrough_vrs)
        return self._outputs_sound(self.time)

    def _step_problem(self, t: float, h: float) -> str | None:
        if not (math.isfinite(h) and h > 0.0):
            return f"communicationStepSize must be a finite number > 0 s, got {h!r}"
        if not math.isfinite(t):
            return f"currentCommunicationPoint must be a finite number (s), got {t!r}"
        expected = self.time
        if abs(t - expected) > 1e-9 * max(1.0, abs(expected)):
            return (f"currentCommunicationPoint must continue from the last step at {expected:.9g} s "
                    f"(no jumps), got {t:.9g} s")
        return None

    def _outputs_sound(self, t: float) -> bool:
        """False (with an fmi2Error naming the output) once an output is non-finite or out of
        its bound: the core diverged and the instance stops."""
        values, bounds = self.values, self.OUTPUT_BOUNDS
        if math.isfinite(sum(map(values.__getitem__, self.real_outputs))) and all(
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
        """Write the outputs without feedthrough that hold after initialisation (default:
        keep start values)."""

    def evaluate(self, current_time: float) -> None:
        """Write the outputs with direct feedthrough from the inputs and the state at
        ``current_time``, without advancing; may run several times at one time (restore
        what an earlier call at the same time changed). Default: none to compute."""

    def redo_safely(self, current_time: float, compute) -> None:
        """Run ``compute()``, which takes the inputs of ``current_time`` into a stateful core,
        once per input change: a repeat at the same time starts again from the core as it
        was before the first. The core's state is kept by its own ``checkpoint()`` and
        ``restore(checkpoint)`` where it has them (a few arrays and its random streams'
        states, taken every step), else by a deep copy of the core (its ``settings`` shared:
        a step never changes them)."""
        core, redo = self.core, getattr(self, "_redo", None)
        own = hasattr(core, "checkpoint") and hasattr(core, "restore")
        if redo is not None and redo[0] == current_time:
            if own:
                core.restore(redo[1])
            else:
                self.core = _copy_of_core(redo[1])
        else:
            self._redo = (current_time, core.checkpoint() if own else _copy_of_core(core))
        compute()

    def step(self, current_time: float, step_size: float) -> None:
        """Advance the core from ``current_time`` by ``step_size`` (after ``evaluate`` at
        ``current_time``); write the outputs without feedthrough, values at the new time."""
        raise NotImplementedError


def _copy_of_core(core):
    """A deep copy of ``core`` sharing its ``settings`` (which no step changes)."""
    import copy

    settings = getattr(core, "settings", None)
    return copy.deepcopy(core, {id(settings): settings})


def follow_resources(script_module: str, resources: str) -> None:
    """Point this FMU's code package (``<namespace>``, its script ``<namespace>_fmu``) at the
    resources folder of the instance being created. PythonFMU imports a script once per
    process: a later instance of the same build, unpacked elsewhere (the first folder
    perhaps deleted, as FMPy's ``simulate_fmu`` does), would otherwise import the modules
    it has not loaded yet from the first folder."""
    import sys
    from pathlib import Path

    if not script_module.endswith("_fmu"):
        return
    namespace = script_module[:-len("_fmu")]
    root = Path(resources) / namespace
    if namespace not in sys.modules or not root.is_dir():
        return
    for name, module in list(sys.modules.items()):
        if (name == namespace or name.startswith(namespace + ".")) and hasattr(module, "__path__"):
            module.__path__[:] = [str(root.joinpath(*name.split(".")[1:]))]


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
