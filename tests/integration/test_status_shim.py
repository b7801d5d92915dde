"""The fmi2Error status shim in front of the stock PythonFMU binary: log messages are data,
and the process exits cleanly. Each case runs in a child process, since the failures it
guards against end the process (SIGSEGV, SIGABRT at exit)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap

import pytest

# printf conversions that crash or leak stack words when a message is used as a format
HOSTILE = "%s%n%x%x 50% %%"

CHILD = textwrap.dedent("""
    import json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    path, value, host = sys.argv[1:4]
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if host == "data":
        from tests.fmu_harness import FmuHarness
        inst = FmuHarness(path).instantiate()
        slave, logged = inst.slave, inst.logs
    else:  # FMPy's default callbacks: a native proxy formats the message with vsnprintf
        slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="shim")
        slave.instantiate()
        logged = None
    slave.setString([vr["hand_preset"]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    try:
        slave.exitInitializationMode()
        status = 0
    except FMICallException as exc:
        status = exc.status
    print(json.dumps({"status": status, "logs": [m for _, m in logged] if logged is not None else None}))
    slave.terminate() if status == 0 else None
    slave.freeInstance()
""")


def run_child(path, value, host):
    return subprocess.run([sys.executable, "-c", CHILD, str(path), value, host], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize("host", ["data", "formatting"])
def test_a_message_with_printf_conversions_reaches_the_host_verbatim(wristplant_fmu, host):
    done = run_child(wristplant_fmu, HOSTILE, host)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["status"] == 3  # fmi2Error: the preset is unknown
    expected = f"got '{HOSTILE}'"
    if host == "data":  # our master and test harness read the message as data
        assert any(expected in line for line in result["logs"]), result["logs"]
    else:  # FMPy's printing logger, after its proxy applied the (argument-free) format
        assert expected in done.stdout, done.stdout


EXIT_SEQUENCE = textwrap.dedent("""
    import sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    unzipped = extract(sys.argv[1])
    slaves = []
    for k in range(2):  # two instances, freed without unloading the library
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=f"i{k}")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slaves.append(slave)
    for slave in slaves:
        slave.terminate()
        slave.fmi2FreeInstance(slave.component)
    slaves[0].fmi2FreeInstance(slaves[0].component)  # freed twice: refused, not a crash
""")


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
def test_exit_releases_the_python_state_once(wristplant_fmu):
    """The stock binary's static Python state used to be released twice at exit (an exit
    handler, then an ELF destructor): valgrind saw an invalid read in
    finalizePythonInterpreter and some runs aborted with a corrupted heap."""
    done = subprocess.run(["valgrind", "--error-exitcode=97", sys.executable, "-c", EXIT_SEQUENCE,
                           str(wristplant_fmu)], capture_output=True, text=True, timeout=900)
    assert done.returncode in (0, 97), done.stderr[-3000:]
    reports = done.stderr.split("\n==")
    stock = [r for r in reports if "pythonfmu-export.so" in r and ("Invalid" in r or "free'd" in r)]
    assert stock == [], "\n".join(stock)[:3000]


def test_exit_sequence_exits_cleanly(wristplant_fmu):
    done = subprocess.run([sys.executable, "-c", EXIT_SEQUENCE, str(wristplant_fmu)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]


def test_a_model_description_of_another_build_is_refused(wristplant):
    """fmi2Instantiate with a GUID other than the one in the FMU's modelDescription.xml
    (read here by FMPy) returns NULL with a message naming both; the stock binary alone
    ignores the GUID."""
    other = "{00000000-0000-4000-8000-000000000000}"
    assert wristplant.md.guid != other
    with pytest.raises(RuntimeError, match="Failed to instantiate model") as refused:
        wristplant.instantiate("stale", guid=other)
    assert f"GUID {other} does not match this FMU's {wristplant.md.guid}" in str(refused.value)
    current = wristplant.instantiate("current")
    current.slave.freeInstance()
