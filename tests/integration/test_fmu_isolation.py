"""Isolated, portable FMUs: every project FMU after every other in one Python process (FMPy's
``simulate_fmu``, the way a user scripts a batch), each unpacked into a folder whose path
holds a space, '#' and non-ASCII characters and deleted after its run, as FMPy deletes its
own unpack folders. PythonFMU shares one interpreter and module cache between FMUs; each of
ours imports its own copy of the project code under a package unique to the FMU and build.
"""
import json
import subprocess
import sys
import zipfile

import pytest

from tremorsim.catalog import project_fmus

# every FMU that runs alone (DeviceBridge needs a device to talk to: test_device_bridge.py)
NAMES = [spec.name for spec in project_fmus() if spec.name != "DeviceBridge"]
ALL = [spec.name for spec in project_fmus()]

# runs in a fresh interpreter: a crash (the stock PythonFMU binary on '#' or 'ü') fails one
# test, not the session
HOST = r"""
import json, shutil, sys
from pathlib import Path
from fmpy import extract, simulate_fmu

paths, root = json.loads(sys.argv[1]), Path(sys.argv[2])
done = []
for i, path in enumerate(paths):
    folder = root / f"run {i} #ü Jürgen"
    unzipped = extract(path, unzipdir=str(folder))
    result = simulate_fmu(unzipped, stop_time=0.02, output_interval=0.005)
    assert len(result) == 5, (path, len(result))
    shutil.rmtree(folder)  # the next FMUs must not need anything from here
    done.append(Path(path).stem)
print(json.dumps(done))
"""


def every_ordered_pair(names):
    """A sequence in which every name follows every other at least once (an Eulerian
    circuit of the complete directed graph: len(names) * (len(names) - 1) + 1 items)."""
    edges = {a: [b for b in names if b != a] for a in names}
    stack, circuit = [names[0]], []
    while stack:
        if edges[stack[-1]]:
            stack.append(edges[stack[-1]].pop())
        else:
            circuit.append(stack.pop())
    return circuit[::-1]


def run_in_one_process(paths, tmp_path):
    root = tmp_path / "host folder #1 ü"
    root.mkdir()
    proc = subprocess.run([sys.executable, "-c", HOST, json.dumps([str(p) for p in paths]), str(root)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"host exited with {proc.returncode}:\n{proc.stderr[-3000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_every_fmu_runs_before_and_after_every_other_from_awkward_folders(tmp_path, project_fmu):
    paths = {name: project_fmu(name) for name in NAMES}
    sequence = NAMES + NAMES[::-1]  # each FMU first in a fresh process, then after the others
    assert run_in_one_process([paths[n] for n in sequence], tmp_path) == sequence


@pytest.mark.slow
def test_every_ordered_pair_of_fmus_in_one_process(tmp_path, project_fmu):
    sequence = every_ordered_pair(NAMES)
    assert len(sequence) == len(NAMES) * (len(NAMES) - 1) + 1
    pairs = set(zip(sequence, sequence[1:]))
    assert pairs == {(a, b) for a in NAMES for b in NAMES if a != b}
    assert run_in_one_process([project_fmu(n) for n in sequence], tmp_path) == sequence


def test_each_fmu_carries_its_code_under_its_own_namespace_and_no_tools(project_fmu):
    seen = set()
    for name in ALL:
        with zipfile.ZipFile(project_fmu(name)) as archive:
            info = json.loads(archive.read("resources/tremorcosim_build.json"))
            namespace = info["namespace"]
            assert namespace.startswith(f"tremorcosim_{name.lower()}_") and namespace not in seen
            seen.add(namespace)
            assert archive.read("resources/slavemodule.txt").decode() == f"{namespace}_fmu"
            files = [n for n in archive.namelist() if n.startswith("resources/") and n.endswith(".py")]
            project = [n for n in files if not n.startswith(("resources/pythonfmu/", f"resources/{namespace}"))]
            assert project == [], f"{name}: project code outside its namespace: {project}"
            for tool in ("commands.py", "studies.py", "study.py", "plotting.py", "fmu_build.py", "training.py"):
                assert not [n for n in files if n.endswith("/" + tool)], f"{name} carries {tool}"


@pytest.mark.slow  # imports torch in a fresh interpreter
def test_a_later_copy_of_the_same_build_imports_from_its_own_folder(tmp_path, project_fmu):
    """FMPy's simulate_fmu deletes its unpack folder; a later instance of the same build,
    unpacked elsewhere, loads the modules not imported yet (here the nn backend's) from
    its own folder."""
    path = str(project_fmu("TremorPredictor"))
    script = HOST_NN.replace("PATH", repr(path))
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1] == "ok"


HOST_NN = r"""
from fmpy import simulate_fmu
simulate_fmu(PATH, stop_time=0.01, output_interval=0.005)  # bmflc: tremor_networks not imported
result = simulate_fmu(PATH, stop_time=0.01, output_interval=0.005,
                      start_values={"backend": "nn", "model_file": "inloop_S4", "nn_engine": "torchscript"})
assert len(result) == 3
print("ok")
"""
