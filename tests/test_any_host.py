"""Every FMU runs in any FMI host with nothing set up (fast versions of the counts).

Built by the real build (FMI 2.0 and 3.0, kneecosim's own loader compiled with the system C
compiler). Each cycle is a new process: the plain C hosts (``fmus/native/fmi2_host.c`` and
``fmi3_host.c``) started with an EMPTY environment, ``fmpy.simulate_fmu``, and libcosim (FMI 2.0;
libcosim has no FMI 3.0 import). Every second cycle unpacks into a folder named with spaces and
non-ASCII letters. ``bench/bench_hosts.py`` runs the full 100 / 20 / 20 counts.
"""

from __future__ import annotations

import ctypes.util
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from kneecosim.fmus.build import ADAPTERS, LIVE_FMUS, NATIVE_SOURCES, build_all, build_script_fmu
from kneecosim.fmus.host_check import run_in_c_host
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.orchestration.master.fmi import FmiError, FmuFile, Slave
from kneecosim.tools.host_cycles import AWKWARD, run_cycles

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

PYTHON_FMUS = sorted(n for n in ADAPTERS if n not in NATIVE_SOURCES and n not in LIVE_FMUS)
CYCLES = 3  # per FMU and host in the suite; bench/bench_hosts.py runs 100 / 20 / 20


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="module")
def fmus(build_dir) -> dict[str, list[Path]]:
    """Every Python block for FMI 2.0 and 3.0, and the native KneeJointC (FMI 2.0); the native
    twins have their own host tests (tests/test_native_twins.py, bench/bench_native.py)."""
    return {
        "2": build_all([*PYTHON_FMUS, "KneeJointC"], build_dir, fmi_version="2"),
        "3": build_all(PYTHON_FMUS, build_dir, fmi_version="3"),
    }


def pick(fmus: dict[str, list[Path]], version: str, name: str) -> Path:
    return next(p for p in fmus[version] if p.stem == name)


def _assert_all_ok(tallies) -> None:
    bad = {k: t.failures for k, t in tallies.items() if t.ok != t.runs}
    assert not bad, bad
    assert all(t.runs == CYCLES for t in tallies.values())


@pytest.mark.slow
@pytest.mark.parametrize("version", ["2", "3"])
def test_every_fmu_cycles_in_a_c_host_with_an_empty_environment(version, fmus, build_dir):
    _assert_all_ok(run_cycles("c", fmus[version], CYCLES, build_dir))


@pytest.mark.slow
@pytest.mark.parametrize("version", ["2", "3"])
def test_every_fmu_cycles_in_fmpy(version, fmus):
    _assert_all_ok(run_cycles("fmpy", fmus[version], CYCLES))


@pytest.mark.slow
def test_every_fmi2_fmu_cycles_in_libcosim(fmus):
    pytest.importorskip("libcosimpy")
    _assert_all_ok(run_cycles("libcosim", fmus["2"], CYCLES))


@pytest.mark.parametrize("version", ["2", "3"])
def test_two_instances_in_one_c_host_process(version, fmus, build_dir, tmp_path):
    fmu = pick(fmus, version, "KneeJoint")
    sets = {"phi0": 0.4, "tau_disturbance": -12.0}
    folder = tmp_path / AWKWARD
    two = run_in_c_host(fmu, 0.2, 1e-3, sets, ["phi"], {}, build_dir, folder, instances=2)
    one = run_in_c_host(fmu, 0.2, 1e-3, sets, ["phi"], {}, build_dir, folder)
    assert two.returncode == one.returncode == 0, two.stderr + one.stderr
    rows2 = np.array([[float(x) for x in r.split(",")] for r in two.stdout.split()])
    rows1 = np.array([[float(x) for x in r.split(",")] for r in one.stdout.split()])
    assert np.array_equal(rows2[:, 1], rows2[:, 2]) and np.array_equal(rows2[:, 1], rows1[:, 1])
    assert rows1[-1, 1] > 0.4  # the flexion torque lifts the shank


def test_each_instance_logs_to_its_own_logger(fmus):
    """A refused step logs through the instance that refused it, not the newest one."""
    fmu = FmuFile(pick(fmus, "2", "FesController"))
    a, b = Slave(fmu, "first"), Slave(fmu, "second")  # b created last
    try:
        for s in (a, b):
            s.setup(0.0, 1.0)
            s.exit_initialization()
        with pytest.raises(FmiError, match="differs from the control period") as refused:
            a.do_step(0.0, 1e-3)  # FesController is stepped at Ts = 10 ms only
        assert refused.value.status == 3  # an error, not a silent stop
        assert any("first: doStep" in m for m in a.messages)
        assert not any("differs" in m for m in b.messages)
        b.do_step(0.0, 0.01)
    finally:
        a.free()
        b.free()
        fmu.cleanup()


@pytest.mark.parametrize("version", ["2", "3"])
def test_every_fmu_validates_in_fmpy(version, fmus):
    """fmpy validate: no problem in any FMU, FMI 2.0 and 3.0; every variable described."""
    from fmpy.validation import validate_fmu

    for path in fmus[version]:
        assert validate_fmu(str(path)) == [], path.name
        md = fmpy.read_model_description(str(path))
        assert md.fmiVersion.startswith(version), path.name
        assert all(v.description for v in md.modelVariables), path.name


def test_fes_controller_declares_its_fixed_step(fmus):
    for path in (pick(fmus, "2", "FesController"), pick(fmus, "3", "FesController")):
        md = fmpy.read_model_description(str(path))
        assert md.modelName == "FesController"
        assert md.coSimulation.canHandleVariableCommunicationStepSize is False
        ts = next(v for v in md.modelVariables if v.name == "Ts")
        assert float(md.defaultExperiment.stepSize) == float(ts.start) == 0.01
    with pytest.raises(Exception, match="failed with status 3"):  # fmpy at the wrong step
        fmpy.simulate_fmu(str(pick(fmus, "2", "FesController")), output_interval=1e-3)


@pytest.mark.parametrize("version", ["2", "3"])
def test_wrong_guid_is_refused_with_a_reason(version, fmus, build_dir, tmp_path):
    from kneecosim.fmus.host_check import host_executable

    fmu = pick(fmus, version, "KneeJoint")
    md = fmpy.read_model_description(str(fmu))
    fmpy.extract(str(fmu), str(tmp_path))
    exe = host_executable(build_dir, version)
    args = [str(exe), str(tmp_path), "KneeJoint", "{not-this-fmu}", "0.01", "0.001"]
    result = subprocess.run(args, env={}, capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    token = md.instantiationToken if version == "3" else md.guid
    assert "instantiate refused: GUID/instantiationToken '{not-this-fmu}'" in result.stderr
    assert token in result.stderr and "nstantiat" in result.stderr.splitlines()[-1]


@pytest.mark.parametrize(
    "env, expected",
    [
        ({"KNEECOSIM_LIBPYTHON": "/no/libpython3.so"}, "cannot load the Python library"),
        ({"KNEECOSIM_PYTHONHOME": "/nonexistent"}, "set KNEECOSIM_PYTHONHOME"),
    ],
    ids=["missing Python", "mismatched home"],
)
def test_a_missing_python_is_one_clear_line(env, expected, fmus, build_dir):
    fmu = pick(fmus, "2", "KneeJoint")
    result = run_in_c_host(fmu, 0.01, 1e-3, None, None, env, build_dir)
    assert result.returncode == 1  # no crash: instantiate returned NULL
    logged = [line for line in result.stderr.splitlines() if line.startswith("[host1|3|")]
    assert len(logged) == 1 and expected in logged[0] and "KNEECOSIM_" in logged[0]


def other_libpython() -> str | None:
    """A shared libpython of another Python 3 version on this machine (nearest first), if any."""
    mine = sys.version_info[:2]
    found: dict[tuple[int, int], str] = {}
    roots = [Path(sys.base_prefix).parent, Path("/usr/lib"), Path("/usr/local/lib")]
    patterns = ["*/lib/libpython3.*.so*", "libpython3.*.so*", "*-linux-gnu/libpython3.*.so*"]
    for root in roots:
        for pattern in patterns:
            for lib in root.glob(pattern):
                m = re.match(r"libpython3\.(\d+)m?\.so", lib.name)
                version = (3, int(m.group(1))) if m else None
                if version and version != mine and version >= (3, 8) and lib.is_file():
                    found.setdefault(version, str(lib))
    return found[min(found, key=lambda v: abs(v[1] - mine[1]))] if found else None


def test_a_library_that_is_not_python_is_one_clear_line(fmus, build_dir):
    libm = ctypes.util.find_library("m")  # a real shared library without the CPython API
    assert libm is not None
    result = run_in_c_host(pick(fmus, "3", "KneeJoint"), 0.01, 1e-3, None, None,
                           {"KNEECOSIM_LIBPYTHON": libm}, build_dir)  # fmt: skip
    assert result.returncode == 1, result.stderr
    logged = [line for line in result.stderr.splitlines() if line.startswith("[host1|3|")]
    assert len(logged) == 1, result.stderr
    assert f"{libm} is not a usable CPython 3 library" in logged[0]
    assert "KNEECOSIM_LIBPYTHON" in logged[0]


def test_a_python_of_another_version_is_one_clear_line(fmus, build_dir):
    other = other_libpython()
    if other is None:
        pytest.skip("no shared libpython of another Python 3 version on this machine")
    mine = f"{sys.version_info.major}.{sys.version_info.minor}"
    result = run_in_c_host(pick(fmus, "2", "KneeJoint"), 0.01, 1e-3, None, None,
                           {"KNEECOSIM_LIBPYTHON": other}, build_dir)  # fmt: skip
    assert result.returncode == 1, result.stderr
    logged = [line for line in result.stderr.splitlines() if line.startswith("[host1|3|")]
    assert len(logged) == 1, result.stderr
    assert f"but the FMU was built with Python {mine}" in logged[0]
    assert "KNEECOSIM_PYTHONPATH" in logged[0]


_PYTHON_HOST_WITHOUT = """
import sys
class Missing:  # this Python host lacks one package
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] == sys.argv[2]:
            raise ModuleNotFoundError(f"No module named '{name}'", name=name)
sys.meta_path.insert(0, Missing())
import fmpy
try:
    fmpy.simulate_fmu(sys.argv[1], stop_time=0.01)
except Exception as exc:
    print("fmpy:", exc)
"""


@pytest.mark.parametrize("version", ["2", "3"])
def test_a_python_host_without_a_package_is_one_clear_line(version, fmus):
    """In a Python host the FMU runs in the host's own interpreter: the line says to install the
    package there (the KNEECOSIM_* variables apply only where the FMU starts Python itself)."""
    fmu = pick(fmus, version, "KneeJoint")
    args = [sys.executable, "-c", _PYTHON_HOST_WITHOUT, str(fmu), "pythonfmu"]
    result = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr  # the host goes on: instantiate returned NULL
    out = (result.stdout + result.stderr).splitlines()
    logged = [line for line in out if "cannot import the FMU's Python code" in line]
    assert len(logged) == 1, out
    assert "No module named 'pythonfmu'" in logged[0]
    assert "in the host's own Python" in logged[0]
    assert "install what is missing in the Python that runs this host" in logged[0]
    assert any(re.fullmatch("fmpy: Failed to instantiate (model|FMU)", line) for line in out), out


@pytest.mark.parametrize("version", ["2", "3"])
def test_a_refused_step_in_a_c_host_is_an_error_with_its_reason(version, fmus, build_dir):
    """FesController stepped at 1 ms (Ts = 10 ms): one logged reason, an Error status, no crash."""
    result = run_in_c_host(pick(fmus, version, "FesController"), 0.01, 1e-3, None, None, {},
                           build_dir)  # fmt: skip
    assert result.returncode == 1, result.stderr
    logged = [line for line in result.stderr.splitlines() if line.startswith("[host1|3|")]
    assert len(logged) == 1, result.stderr
    assert (
        "doStep at t=0 s failed: ValueError: communication step 0.001 s differs from the "
        "control period Ts = 0.01 s" in logged[0]
    )
    assert f"fmi{version}DoStep returned status 3" in result.stderr  # Error, not a silent stop


_REFUSER = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Refuser(Fmi2Slave):
    description = "test slave that refuses every step without saying why"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return False
"""


def test_a_refusal_without_a_reason_is_a_discard(tmp_path, build_dir):
    """A plain pythonfmu slave that returns False: Discard, logged, and not a silent end."""
    from fmpy.fmi2 import FMU2Slave, fmi2Terminated

    block = tmp_path / "kneecosim_refuser.py"
    block.write_text(_REFUSER)
    fmu = build_script_fmu(block, "Refuser", tmp_path / "Refuser.fmu")
    result = run_in_c_host(fmu, 0.01, 1e-3, None, None, {}, build_dir)
    assert result.returncode == 1 and "fmi2DoStep returned status 2" in result.stderr
    logged = [line for line in result.stderr.splitlines() if line.startswith("[host1|")]
    assert logged == ["[host1|2|logStatusDiscard] host1: doStep at t=0 s (step 0.001 s) was "
                      "refused by the model"], result.stderr  # fmt: skip
    md = fmpy.read_model_description(str(fmu))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(fmu), str(tmp_path / "x")),
                      modelIdentifier="Refuser", instanceName="refuser")  # fmt: skip
    slave.instantiate()
    try:
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        with pytest.raises(Exception, match="status 2"):
            slave.doStep(0.0, 1e-3)
        assert slave.getBooleanStatus(fmi2Terminated) is False  # refused, not terminated
    finally:
        slave.terminate()
        slave.freeInstance()


@pytest.mark.parametrize("version", ["2", "3"])
def test_doctor_needs_nothing_set_on_the_building_machine(version, fmus, build_dir, capsys):
    from kneecosim.cli import main

    fmu = pick(fmus, version, "Stimulator")
    assert main(["doctor", str(fmu), "--build-dir", str(build_dir)]) == 0
    out = capsys.readouterr().out
    assert f"[ok] {fmu.name} in a C host, empty environment: ran to t = 0.1 s" in out
    assert "FAIL" not in out and "all checks passed" in out


def test_a_missing_package_is_one_clear_line(tmp_path, build_dir, capsys):
    block = tmp_path / "kneecosim_test_block.py"
    block.write_text(
        "from kneecosim.fmus.base import BlockAdapter, Var\n"
        "class NeedsMissing(BlockAdapter):\n"
        "    MODEL_DESCRIPTION = 'test block whose FMU imports a package that is not installed'\n"
        "    VARIABLES = (Var('y', 'output', 0.0, '1', 'an output'),)\n"
        "    def advance(self, t, h):\n"
        "        self.y = t + h\n"
    )
    fmu = build_script_fmu(block, "NeedsMissing", tmp_path / "NeedsMissing.fmu")
    broken = tmp_path / "broken.fmu"  # its entry module now needs a package that is missing
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == f"resources/{block.name}":
                data = b"import kneecosim_no_such_package  # noqa: F401\n" + data
            dst.writestr(item, data)
    result = run_in_c_host(broken, 0.01, 1e-3, None, None, {}, build_dir)
    assert result.returncode == 1
    logged = [line for line in result.stderr.splitlines() if line.startswith("[host1|3|")]
    assert len(logged) == 1, result.stderr
    assert "No module named 'kneecosim_no_such_package'" in logged[0]
    assert "KNEECOSIM_PYTHONPATH" in logged[0]
    from kneecosim.cli import main  # doctor sees it too, and says which

    assert main(["doctor", str(broken), "--build-dir", str(build_dir)]) == 1
    out = capsys.readouterr().out
    failed = [line for line in out.splitlines() if "[FAIL]" in line]
    assert len(failed) == 1 and "in a C host, empty environment" in failed[0], out
    assert "kneecosim_no_such_package" in failed[0]


def test_two_clean_builds_are_byte_identical(tmp_path):
    for version in ("2", "3"):
        names = PYTHON_FMUS[:2] + (["KneeJointC"] if version == "2" else [])
        first = build_all(names, tmp_path / "a", force=True, fmi_version=version)
        second = build_all(names, tmp_path / "b", force=True, fmi_version=version)
        for x, y in zip(first, second, strict=True):
            assert x.read_bytes() == y.read_bytes(), f"{x.name} differs between two builds"
        guids = {fmpy.read_model_description(str(p)).guid for p in first}
        assert len(guids) == len(first)  # one GUID per model description


def test_the_guid_follows_the_model_description(tmp_path):
    from kneecosim.fmus.python_fmu import derive_guid

    fmu = build_all(["KneeJoint"], tmp_path, force=True)[0]
    md = fmpy.read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as zf:
        xml = zf.read("modelDescription.xml")
    blank = xml.replace(md.guid.encode(), b"00000000-0000-0000-0000-000000000000")
    assert derive_guid(blank) == md.guid
    assert derive_guid(blank.replace(b"Knee", b"Knea")) != md.guid
