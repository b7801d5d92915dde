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


OUTPUT_TIMINGS = ("feedthrough", "next_step")


def output_timing_parameter(next_step: str) -> Var:
    """The ``output_timing`` parameter of an FMU with direct feedthrough; ``next_step`` says
    what that FMU does in that timing."""
    return Var("output_timing", "parameter", "feedthrough", "",
               "feedthrough: outputs at t follow the inputs set at t (zero delay under a master "
               "that orders feedthrough, e.g. tremorsim's Gauss-Seidel; one step late under a "
               f"Jacobi master such as libcosim); next_step: {next_step} (the same answer under "
               "every master)")


class _CallState:
    """Call-state flags, in an object of their own that the variable setters share."""

    __slots__ = ("stale", "initializing")

    def __init__(self):
        self.stale = False          # an input changed since the feedthrough outputs were computed
        self.initializing = False   # in Initialization Mode


class CosimFacade(Fmi2Slave):
    """Base class of every tremor-cosim FMU script (one thin subclass per FMU)."""

    VARIABLES: tuple[Var, ...] = ()
    # inputs whose non-finite values the core handles itself (e.g. a controller riding
    # through a sensor dropout); every other non-finite Real input is an fmi2Error
    NON_FINITE_INPUTS: frozenset[str] = frozenset()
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
        self.time = 0.0             # the current communication point (s)
        self.call_state = _CallState()
        for var in self.VARIABLES:
            self._register(var)
        # value reference -> name, for the per-step getReal/setReal paths (no lambdas there)
        self.real_names = {vr: v.name for vr, v in self.vars.items() if isinstance(v, Real)}
        self.settable_reals = {vr: name for vr, name in self.real_names.items()
                               if self.spec[name].causality != "output"}
        self.input_names = frozenset(v.name for v in self.VARIABLES if v.causality == "input")
        self.feedthrough_vrs = frozenset(
            vr for vr, var in self.vars.items()
            if self.spec[var.name].causality == "output" and self.spec[var.name].feedthrough != ())

    @property
    def next_step_timing(self) -> bool:
        """True with ``output_timing = "next_step"`` (no output follows the inputs within a step)."""
        return self.values.get("output_timing") == "next_step"

    def _register(self, var: Var) -> None:
        fmi_class = _TYPES[type(var.start)]
        values, name, state, is_input = self.values, var.name, self.call_state, var.causality == "input"

        def setter(value):  # no reference to self: instances stay free of reference cycles
            if state.initializing or (is_input and values[name] != value):
                state.stale = True
            values[name] = value

        self.register_variable(fmi_class(
            name, causality=getattr(Fmi2Causality, var.causality),
            variability=getattr(Fmi2Variability, var.fmi_variability),
            description=var.description or None,
            getter=lambda: values[name],
            setter=None if var.causality == "output" else setter))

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
        except ImportError as exc:  # a third-party package this feature needs is missing
            from cosim_common.requirements import missing_module_message

            self.fail(f"{where}: {missing_module_message(exc.name)}")
        except Exception as exc:  # a bug, not bad input: report it with its origin
            origin = traceback.extract_tb(exc.__traceback__)[-1]
            self.fail(f"{where}: {type(exc).__name__}: {exc} "
                      f"({origin.filename}:{origin.lineno})")
        return False

    # --- FMI entry points -------------------------------------------------------------
    def _refresh(self, vrs) -> None:
        """Compute the feedthrough outputs from the inputs set at the current time, once
        per input change, when one of ``vrs`` is such an output."""
        if self.call_state.initializing:
            if self.call_state.stale and self.PROVISIONAL_OUTPUTS:
                self.call_state.stale = False
                self._provisional_outputs()
            return
        state = self.call_state
        if state.stale and self.core is not None and not self.failed and not self.feedthrough_vrs.isdisjoint(vrs):
            self.call_state.stale = False
            self._guard(lambda: self.evaluate(self.time), f"get at t={self.time:g} s")

    def get_real(self, vrs):
        self._refresh(vrs)
        values, names = self.values, self.real_names
        return [values[names[vr]] for vr in vrs]  # PythonFMU converts each with PyFloat_AsDouble

    def get_integer(self, vrs):
        self._refresh(vrs)
        return super().get_integer(vrs)

    def get_boolean(self, vrs):
        self._refresh(vrs)
        return super().get_boolean(vrs)

    def set_real(self, vrs, values):
        store, names, inputs = self.values, self.settable_reals, self.input_names
        # the per-step path (the controller's 120 preview values): one sum tells whether every
        # value is finite (a NaN or an infinity makes it non-finite; an overflow of large finite
        # values only sends them down the checked path), one list comparison whether any changed
        # (a changed one makes the feedthrough outputs stale), one dict update stores them
        if math.isfinite(sum(values)):
            try:
                keys = [names[vr] for vr in vrs]
            except KeyError:
                keys = None  # an unknown reference: the checked path below names it
            if keys is not None:
                state = self.call_state
                if not state.stale and (state.initializing or list(map(store.get, keys)) != list(values)):
                    state.stale = True
                store.update(zip(keys, values))
                return
        for vr, value in zip(vrs, values):
            name = names.get(vr)
            if name is None:
                self.fail(f"value reference {vr} is not a Real input or parameter of this FMU")
            elif not math.isfinite(value) and name not in self.NON_FINITE_INPUTS:
                self.fail(f"{name} must be a finite number ({self.spec[name].unit or '1'}), "
                          f"got {value!r}")
            else:
                if self.call_state.initializing or (name in inputs and store[name] != value):
                    self.call_state.stale = True  # (an unchanged input leaves the outputs valid)
                store[name] = value

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.start_time = self.time = float(start_time)

    def enter_initialization_mode(self):
        self.call_state.initializing = self.call_state.stale = True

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
        self.call_state.initializing = False
        if not self.failed:
            self._guard(self._initialize, "exitInitializationMode")

    def _initialize(self) -> None:
        if "output_timing" in self.values and self.values["output_timing"] not in OUTPUT_TIMINGS:
            raise ValueError(f"output_timing must be one of {', '.join(OUTPUT_TIMINGS)}, "
                             f"got {self.values['output_timing']!r}")
        self.core = self.make_core()
        self.time = self.start_time
        self.publish_initial_outputs()
        self.call_state.stale = bool(self.feedthrough_vrs)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.failed or self.core is None:
            self.log("the instance is in an error state (see the errors above); "
                     "free or reset it", Fmi2Status.error, "logStatusError")
            return False
        if self.call_state.stale:  # nobody read the feedthrough outputs since the inputs changed
            self._refresh(self.feedthrough_vrs)
            if self.failed:
                return False
        ok = self._guard(lambda: self.step(current_time, step_size), f"doStep at t={current_time:g} s")
        self.time = current_time + step_size
        # the state moved: outputs with feedthrough are recomputed on the next get
        self.call_state.stale = bool(self.feedthrough_vrs)
        return ok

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
        once per input change: a repeat at the same time starts again from a copy of the
        core taken before the first (for cores with no undo of their own)."""
        import copy

        redo = getattr(self, "_redo", None)
        if redo is not None and redo[0] == current_time:
            self.core = copy.deepcopy(redo[1])
        else:
            self._redo = (current_time, copy.deepcopy(self.core))
        compute()

    def step(self, current_time: float, step_size: float) -> None:
        """Advance the core from ``current_time`` by ``step_size`` (after ``evaluate`` at
        ``current_time``); write the outputs without feedthrough, values at the new time."""
        raise NotImplementedError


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
