"""The compiled stepping kernel gives what the Python loop gives, bit for bit.

- the shipped scenarios with ``--native`` (FMI 2.0 and 3.0 twins) whose every block has a native
  twin: results.csv byte-identical between ``stepping="python"`` (the reference) and the
  kernel, and the same summary and metrics (a scenario with a block that still lacks a twin is
  skipped, saying which: it is picked up as soon as the twin exists);
- the fault cases, with a native test FMU (KFault, FMI 2.0 and 3.0), Gauss-Seidel and Jacobi,
  multirate, with an event: a NaN output, Discard / Error / Fatal from doStep, a termination
  request, an Error from the get and from the set call: the same status, message, instance,
  time, FMU log and rows;
- the command line: the same exit status and results with and without ``--python-loop``;
- the kernel is not used where it cannot be (a step timeout), and says why.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
from kernel_fault_fmu import build_kfault, build_kfault3
from loop_checks import assert_same, run_both

from kneecosim import cli
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import load_scenario

SCENARIOS = ("fes_step", "fes_disturbance", "aan_assist", "aan_resist")


def _no_resolver(name: str) -> Path:
    raise AssertionError(f"no kneecosim FMU expected, got {name}")


# -- the shipped scenarios, natively -------------------------------------------------------------
@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_native_scenario_equals_python_loop(name, fmi, fmu_dir, tmp_path):
    from kneecosim.app.native import native_names, native_scenario
    from kneecosim.app.resolve import fmu_resolver
    from kneecosim.fmus.build import PACKAGE_ROOT

    resolve = fmu_resolver(fmu_dir, fmi_version=fmi)

    scenario, _ = native_scenario(load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml"))
    missing = [
        f"{c.name} ({c.fmu})" for c in scenario.components.values() if c.fmu not in native_names()
    ]
    if missing:
        pytest.skip(f"{name}: no native twin yet of {', '.join(missing)}")
    summaries = run_both(scenario, tmp_path, resolve)
    assert summaries["python"]["status"] == "ok"
    assert summaries["python"]["metrics"] == summaries["compiled"]["metrics"]
    assert_same(summaries, tmp_path)


# -- faults --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def kfault(tmp_path_factory) -> Path:
    return build_kfault(tmp_path_factory.mktemp("kfault"))


@pytest.fixture(scope="module")
def kfault3(tmp_path_factory) -> Path:
    return build_kfault3(tmp_path_factory.mktemp("kfault3"))


def _fault_scenario(folder: Path, fmu: Path, algorithm: str, b_parameters: str) -> Path:
    """a and b (b at twice the base step) drive each other; an event changes a's gain."""
    text = f"""
connections = ["a.y -> b.u", "b.y -> a.u"]
record = ["a.y", "b.y"]

[simulation]
stop_time = 0.1
step = 0.001
algorithm = "{algorithm}"

[components.a]
fmu = "{fmu}"
parameters = {{ gain = -0.5 }}

[components.b]
fmu = "{fmu}"
step = 0.002
parameters = {{ {b_parameters} }}

[[events]]
time = 0.03
set = {{ "a.gain" = 2.0 }}
"""
    path = folder / "kfault.toml"
    path.write_text(text)
    return path


FAULTS = {
    "none": "gain = 1.0",
    "nan": "fault = 1, fail_at = 0.06",
    "discard": "fault = 2, fail_status = 2, fail_at = 0.06",
    "error": "fault = 2, fail_status = 3, fail_at = 0.06",
    "fatal": "fault = 2, fail_status = 4, fail_at = 0.06",
    "terminate": "fault = 3, fail_at = 0.06",
    "get_error": "fault = 4, fail_at = 0.06",
    "set_error": "fault = 5, fail_at = 0.06",
}
EXPECTED = {
    "none": ("ok", None),
    "nan": ("failed", "non-finite"),
    "discard": ("failed", "discard"),
    "error": ("failed", "error"),
    "fatal": ("failed", "fatal"),
    "terminate": ("terminated", None),
    "get_error": ("failed", "error"),
    "set_error": ("failed", "error"),
}


@pytest.mark.parametrize("fault_fmu", ["kfault", "kfault3"])  # FMI 2.0, FMI 3.0
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("fault", list(FAULTS))
def test_fault_same_outcome(fault, algorithm, fault_fmu, request, tmp_path):
    fmu = request.getfixturevalue(fault_fmu)
    scenario = load_scenario(_fault_scenario(tmp_path, fmu, algorithm, FAULTS[fault]))
    summaries = run_both(scenario, tmp_path, _no_resolver)
    status, kind = EXPECTED[fault]
    assert (summaries["python"]["status"], summaries["python"]["fault"]) == (status, kind)
    assert_same(summaries, tmp_path)


def _cli(argv: list[str]) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return cli.main(argv)


def test_command_line_same_exit_status_and_rows(kfault, tmp_path, monkeypatch):
    monkeypatch.setenv("KNEECOSIM_CRASH_GUARD", "0")  # in this process
    path = _fault_scenario(tmp_path, kfault, "gauss-seidel", FAULTS["error"])
    codes, loops = {}, {}
    for stepping, extra in (("python", ["--python-loop"]), ("compiled", [])):
        out = tmp_path / stepping
        codes[stepping] = _cli(["run", str(path), "--out", str(out), "--quiet", *extra])
        loops[stepping] = json.loads((out / "summary.json").read_text())["stepping"]["loop"]
    assert codes == {"python": 1, "compiled": 1}
    assert loops == {"python": "python", "compiled": "compiled"}
    a = (tmp_path / "python" / "results.csv").read_bytes()
    assert a == (tmp_path / "compiled" / "results.csv").read_bytes()


def test_kernel_is_built_in_the_build_dir_given(kfault, tmp_path, monkeypatch):
    """``--build-dir`` is where the compiled kernel goes too, not the default build folder."""
    monkeypatch.setenv("KNEECOSIM_CRASH_GUARD", "0")
    default = tmp_path / "default"
    monkeypatch.setenv("KNEECOSIM_FMU_DIR", str(default))
    path = _fault_scenario(tmp_path, kfault, "gauss-seidel", FAULTS["none"])
    build_dir = tmp_path / "chosen"
    argv = ["run", str(path), "--out", str(tmp_path / "out"), "--build-dir", str(build_dir)]
    assert _cli([*argv, "--quiet"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["stepping"]["loop"] == "compiled"
    assert list(build_dir.glob("step_kernel-*.so"))
    assert not default.exists()


def test_kernel_not_used_where_it_cannot_be(kfault, tmp_path):
    path = _fault_scenario(tmp_path, kfault, "gauss-seidel", FAULTS["none"])
    scenario = load_scenario(path)
    sim = scenario.simulation.model_copy(update={"step_timeout": 5.0})
    summary, _ = run_single(scenario.model_copy(update={"simulation": sim}), None, _no_resolver)
    assert summary["status"] == "ok"
    assert summary["stepping"]["loop"] == "python"
    assert "step_timeout" in summary["stepping"]["reason"]
    auto, _ = run_single(scenario, None, _no_resolver)  # the same scenario without it: the kernel
    assert auto["stepping"] == {"loop": "compiled", "reason": None}
    forced, _ = run_single(
        scenario.model_copy(update={"simulation": sim}), None, _no_resolver, stepping="compiled"
    )
    assert forced["status"] == "failed"  # asked for, and it cannot: a failed run saying why
    assert "compiled stepping kernel cannot run this" in forced["message"]
    assert "step_timeout" in forced["message"]


def test_overrides_and_progress_same_as_python_loop(kfault, tmp_path):
    """A manipulator holding a value from t = 0.04 s on (applied before every step: the kernel
    then steps one base step per call) and the progress observer: the same rows and reports."""
    from kneecosim.orchestration.master.manipulators import Overrides
    from kneecosim.orchestration.master.system import System
    from kneecosim.orchestration.outputs.recorder import Recorder

    scenario = load_scenario(_fault_scenario(tmp_path, kfault, "gauss-seidel", FAULTS["none"]))
    rows, reports = {}, {}
    for stepping in ("python", "compiled"):
        system = System(scenario, _no_resolver, stepping=stepping)
        held = Overrides([("b", "gain", -3.0)], system.set_variable, start=0.04)
        system.extra_manipulators.append(held)
        recorder, seen = Recorder(None, system.recorded_names), []
        try:
            result = system.run(recorder, seen.append)
        finally:
            system.free()
        assert result.status == "ok" and system.stepping["loop"] == stepping
        rows[stepping], reports[stepping] = recorder.arrays(), seen
    assert reports["python"] == reports["compiled"] and len(reports["python"]) > 10
    for name, column in rows["python"].items():
        assert column.tobytes() == rows["compiled"][name].tobytes(), name
    _, plain = run_single(scenario, None, _no_resolver)  # the override did change the run
    assert plain["b.y"][-1] != rows["python"]["b.y"][-1]


def test_run_native_says_which_loop_stepped(resolve, fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("KNEECOSIM_CRASH_GUARD", "0")
    lines = {}
    for extra in ([], ["--python-loop"]):
        err = io.StringIO()
        argv = ["run", "fes_disturbance", "--native", "--stop-time", "5.5", "--quiet"]
        argv += ["--build-dir", str(fmu_dir), "--out", str(tmp_path / str(len(extra)))]
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            assert cli.main([*argv, *extra]) == 0
        lines[len(extra)] = [x for x in err.getvalue().splitlines() if x.startswith("stepping:")]
    assert lines[0] == ["stepping: compiled stepping kernel"]
    assert lines[1] == ["stepping: Python loop (the Python loop was asked for)"]


def test_no_compiler_means_the_python_loop(kfault, tmp_path, monkeypatch):
    """Without a C compiler (and no kernel built yet) the run steps in the Python loop, and
    its summary says why."""
    from kneecosim.orchestration.master import kernel_build as build

    monkeypatch.setattr(build, "kernel_path", lambda build_dir=None: tmp_path / "k.so")
    monkeypatch.setattr(build, "find_compiler", lambda: None)
    build.kernel_library.cache_clear()
    try:
        scenario = load_scenario(_fault_scenario(tmp_path, kfault, "jacobi", FAULTS["none"]))
        summary, _ = run_single(scenario, None, _no_resolver)
    finally:
        build.kernel_library.cache_clear()
    assert summary["status"] == "ok"
    assert summary["stepping"] == {
        "loop": "python",
        "reason": "no C compiler found (set $CC, or install cc/gcc/clang)",
    }


def test_kernel_builds_where_and_with_what_the_fmus_build(tmp_path, monkeypatch):
    """The master finds the build folder and the compiler without the fmus package: the same
    answers as kneecosim.fmus (with and without $KNEECOSIM_FMU_DIR, $CC)."""
    from kneecosim.fmus.build import default_build_dir
    from kneecosim.fmus.native_fmu import find_compiler
    from kneecosim.orchestration.master import kernel_build as step_kernel

    for env in ({}, {"KNEECOSIM_FMU_DIR": str(tmp_path), "CC": "gcc"}):
        for key in ("KNEECOSIM_FMU_DIR", "CC"):
            monkeypatch.delenv(key, raising=False)
        for key, value in env.items():
            monkeypatch.setenv(key, value)
        assert step_kernel.build_folder() == default_build_dir()
        assert step_kernel.find_compiler() == find_compiler()
