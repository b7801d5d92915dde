"""The exported SSPs under a master we did not write: OSP libcosim (libcosimpy), a Jacobi
fixed-step master that reads the step size from the SSP and applies its parameter bindings.

Each test exports a shipped scenario with ``export-ssp`` (which binds the seed and the
``next_step`` output timing), runs it with ``CosimExecution.from_ssp_file(path)`` and no
step size, and compares the plant angles with ``tremorsim run`` of the same scenario with
the same bindings: equal to 1e-9 rad. The difference to the default zero-delay timing
under tremorsim's Gauss-Seidel master (what the delay compensation costs) is printed, not
asserted: it is a property of the controller, not of the hosts.
"""
import numpy as np
import pytest

from orchestrator.master import CoSimulation
from tremorsim.run import load_scenario
from orchestrator.ssp import bound_parameters, export_ssp

pytest.importorskip("libcosimpy")

ANGLES = ("q_rud", "q_fe")


def run_libcosim(ssp_path, n_steps: int, instance: str = "plant", names=ANGLES) -> np.ndarray:
    """Rows of ``instance``'s ``names`` at t_1 .. t_n under libcosim (no step size given)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(ssp_path))
    index = execution.slave_index_from_instance_name(instance)
    references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    vrs = [references[n] for n in names]
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows = []
    for _ in range(n_steps):
        assert execution.step(), "libcosim failed to step"
        rows.append(observer.last_real_values(index, vrs))
    return np.array(rows)


def run_tremorsim(name, overrides):
    with CoSimulation(load_scenario(name, overrides)) as cosim:
        return cosim.run(progress=False)


def compare(name, tmp_path, stop_time: float, rows: dict | None = None):
    """Max |angle difference| (rad) of libcosim against tremorsim run with the SSP's
    bindings, and against tremorsim run's default timing; ``rows``, if given, receives
    the angles at t_1 .. t_{n-1} of the three runs."""
    scenario = load_scenario(name, {"stop_time": stop_time})
    ssp = export_ssp(scenario, tmp_path / f"{name}.ssp")
    overrides = {"stop_time": stop_time}
    for inst in scenario.instances:
        overrides.update({f"{inst.name}.{k}": v for k, v in bound_parameters(scenario, inst).items()})
    same, default = run_tremorsim(name, overrides), run_tremorsim(name, {"stop_time": stop_time})
    columns = [same.columns.index(f"plant.{n}") for n in ANGLES]
    ours, zero_delay = same.rows[1:, columns], default.rows[1:, columns]
    theirs = run_libcosim(ssp, scenario.n_steps)[:-1]  # t_1 .. t_{n-1}
    if rows is not None:
        rows.update(time=same.rows[1:, 0], libcosim=theirs, tremorsim=ours, zero_delay=zero_delay)
    return np.abs(theirs - ours).max(), np.abs(theirs - zero_delay).max()


@pytest.mark.parametrize("name, stop_time", [
    ("posture_tremor_mpc_bmflc", 2.5),          # the BMFLC forecast starts at 2 s
    ("mpc_tracking", 1.0),                      # the seeded reference
    ("tracking_tremor_user_intent_bmflc", 1.0),  # six FMUs, the seed, the user's timing
])
def test_libcosim_runs_the_exported_ssp_as_tremorsim_does(tmp_path, name, stop_time):
    same, zero_delay = compare(name, tmp_path, stop_time)
    print(f"{name}: libcosim vs tremorsim run (same bindings) {same:.3g} rad; "
          f"vs the zero-delay timing {zero_delay:.3g} rad")
    assert same <= 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["posture_tremor_pd", "posture_tremor_mpc", "posture_tremor_mpc_bmflc",
                                  "mpc_tracking", "tracking_tremor_user_intent_bmflc"])
def test_libcosim_full_length(tmp_path, name):
    """The whole scenario; the headline metric, the tremor-band RMS of each angle after the
    first second (tremorsim.metrics.band_rms), printed for the three runs."""
    from tremorsim.metrics import band_rms

    scenario, rows = load_scenario(name), {}
    same, zero_delay = compare(name, tmp_path, scenario.stop_time, rows)
    keep = rows["time"] >= 1.0
    rms = {run: [band_rms(rows["time"][keep], rows[run][keep, i]) for i in range(2)]
           for run in ("libcosim", "tremorsim", "zero_delay")}
    print(f"{name} ({scenario.stop_time:g} s): libcosim vs tremorsim run (same bindings) {same:.3g} rad; "
          f"vs the zero-delay timing {zero_delay:.3g} rad; tremor-band RMS q_rud, q_fe (rad): "
          + "; ".join(f"{run} {a:.6g}, {b:.6g}" for run, (a, b) in rms.items()))
    assert same <= 1e-9
    assert np.allclose(rms["libcosim"], rms["tremorsim"], rtol=1e-6, atol=1e-12)
