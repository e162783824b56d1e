"""The FMI 2.0 and 3.0 state machines, FMU states and start-up, from C hosts of our own.

Every FMU (the Python FMUs through their loader, and the native twins) is driven by
tests/c_hosts/conformance_fmi2.c / conformance_fmi3.c, which dlopen it RTLD_LOCAL as hosts do:

- every call that the standard's state machine forbids in the state reached is answered with
  Error and one logged line naming the call and the state; setting an output, or a fixed
  parameter after initialisation, is refused and leaves the value as it was;
  FreeFMUstate with a NULL state is ignored;
- states got again and again into one slot serialise to the current state: restored through
  their bytes in a second instance, that instance's output is the first's, bit for bit;
- two different Python FMUs instantiated at the same moment from two threads start one
  interpreter between them and run clean, round after round (fresh processes, so that each
  one's first round races the interpreter's start; bench/fmi_threads.py runs more).
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import fmpy
import pytest

from kneecosim.fmus.build import ADAPTERS, LIVE_FMUS, NATIVE_SOURCES, build_fmu
from kneecosim.fmus.native_fmu import find_compiler, fmi_headers_dir

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

HOSTS = Path(__file__).resolve().parent / "c_hosts"
# an FMU that needs a live stream to initialise (LIVE_FMUS) cannot run the life cycle alone
PYTHON_FMUS = sorted(n for n in ADAPTERS if n not in NATIVE_SOURCES and n not in LIVE_FMUS)
NATIVE_FMUS = sorted(NATIVE_SOURCES)


def compile_host(version: str, folder: Path) -> Path:
    """The conformance host for FMI ``version`` ("2" or "3"), compiled into ``folder``."""
    exe = folder / f"conformance_fmi{version}"
    if not exe.exists():
        source = HOSTS / f"conformance_fmi{version}.c"
        cmd = [find_compiler(), "-std=c99", "-O1", "-Wall", f"-I{fmi_headers_dir()}"]
        cmd += ["-o", str(exe), str(source), "-ldl", "-lpthread"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    return exe


def fmu_spec(name: str, version: str, build_dir: Path, unpack: Path) -> str:
    """ "DIR,ID,TOKEN,STEP,IN,OUT,FIXED" of a built FMU (extracted into ``unpack``)."""
    fmu = build_fmu(name, build_dir, fmi_version=f"{version}.0")
    md = fmpy.read_model_description(str(fmu))
    folder = unpack / f"{name}-fmi{version}"
    if not folder.exists():
        zipfile.ZipFile(fmu).extractall(folder)

    def first(causality: str, variability: str | None = None) -> int:
        for v in md.modelVariables:
            if v.type in ("Real", "Float64") and v.causality == causality:
                if variability is None or v.variability == variability:
                    return v.valueReference
        return -1

    token = md.guid if version == "2" else md.instantiationToken
    step = md.defaultExperiment.stepSize if md.defaultExperiment else None
    refs = (first("input"), first("output"), first("parameter", "fixed"))
    return ",".join([str(folder), md.coSimulation.modelIdentifier, token, str(step or 1e-3)]) + (
        "," + ",".join(map(str, refs))
    )


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("conformance")


def run_host(exe: Path, *args: str) -> subprocess.CompletedProcess:
    """In an empty environment, as a C host that is not Python runs (the loader starts it)."""
    return subprocess.run(
        [str(exe), *args], env={}, capture_output=True, text=True, timeout=600, cwd=exe.parent
    )


@pytest.mark.slow
@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("kind", ["python", "native"])
def test_illegal_calls_and_exact_states(kind, version, fmu_dir, work):
    names = PYTHON_FMUS if kind == "python" else NATIVE_FMUS
    specs = [fmu_spec(n, version, fmu_dir, work) for n in names]
    result = run_host(compile_host(version, work), "check", "12", *specs)
    report = result.stdout + result.stderr
    assert result.returncode == 0, report[-4000:]
    assert report.count("ok ") == 2 * len(names), report[-4000:]


@pytest.mark.slow
@pytest.mark.parametrize("version", ["2", "3"])
def test_two_python_fmus_started_from_two_threads(version, fmu_dir, work):
    """4 processes x 25 rounds: 100 runs of KneeJoint and DemarQuadriceps instantiated at the
    same moment, each process's first round racing the interpreter's start."""
    first = fmu_spec("KneeJoint", version, fmu_dir, work)
    second = fmu_spec("DemarQuadriceps", version, fmu_dir, work)
    exe = compile_host(version, work)
    for _ in range(4):
        result = run_host(exe, "threads", "25", first, second)
        assert result.returncode == 0, (result.stdout + result.stderr)[-4000:]
        assert "ok 25 rounds" in result.stdout
