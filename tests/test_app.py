"""The app layer: layering, exit codes, the Python API, fmpy-style run
options, scenarios by name, FMU messages on a failure, progress bars."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

import kneecosim
from kneecosim import cli
from kneecosim.orchestration import runner
from kneecosim.orchestration.outputs.recorder import read_results

ORCHESTRATION = Path(runner.__file__).resolve().parent
APP_MODULES = ("kneecosim.app", "kneecosim.cli", "kneecosim.api", "kneecosim.tools")


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_orchestration_never_imports_the_app_layer():
    """Every import, also inside functions; and only the doctor names FMUs."""
    for path in sorted(ORCHESTRATION.glob("*.py")):
        imported = _imports(path)
        up = sorted(n for n in imported if n.startswith(APP_MODULES))
        assert not up, f"{path.name} imports {up}"
        if path.name != "doctor.py":
            fmus = sorted(n for n in imported if n.startswith("kneecosim.fmus"))
            assert not fmus, f"{path.name} imports {fmus}"


def run_folders(out: Path) -> list[Path]:
    """The folders holding a run's results.csv: ``out`` itself, or one per case."""
    if (out / "results.csv").is_file():
        return [out]
    folders = sorted(p.parent for p in out.glob("*/results.csv"))
    assert folders, f"no results in {out}"
    return folders


def run_cli(*argv: str, capsys) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_internal_errors_exit_3_never_2(monkeypatch, tmp_path, capsys):
    """A KeyError (before: exit 2) or a TypeError from metric code (before: a ScenarioError,
    exit 2) is a bug: exit 3, one line."""

    def broken(*args, **kwargs):
        raise KeyError("internal")

    monkeypatch.setattr(runner, "run_scenario", broken)
    code, _, err = run_cli("run", "fes_step", "--out", str(tmp_path / "a"), capsys=capsys)
    assert code == 3 and "internal error: KeyError" in err, err
    monkeypatch.undo()

    def bad_metric(*args, **kwargs):
        raise TypeError("a bug in a metric")

    monkeypatch.setattr(runner, "compute_metrics", bad_metric)
    knee = tmp_path / "knee.toml"  # a metric whose window holds samples of this short run
    knee.write_text(
        '[simulation]\nstop_time = 0.05\nstep = 0.001\n[components.knee]\nfmu = "KneeJoint"\n'
        '[[metrics]]\nname = "end"\nkind = "final_value"\nsignal = "knee.phi"\n'
    )
    args = ("run", str(knee), "--out", str(tmp_path / "b"), "--quiet")
    code, _, err = run_cli(*args, capsys=capsys)
    assert code == 3 and "internal error: TypeError: a bug in a metric" in err, err


def test_a_scenario_by_name_from_any_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli("run", "fes_step", "--quiet", capsys=capsys)
    assert code == 0, err
    assert run_folders(tmp_path / "runs" / "fes_step")
    code, _, err = run_cli("run", "fes_stp", capsys=capsys)
    assert code == 2 and "neither a scenario file nor a shipped scenario" in err
    assert "fes_step" in err


def test_output_interval_and_variables_give_exactly_those(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", "fes_step", "--stop-time", "0.5", "--out", str(out), "--quiet"]
    args += ["--output-interval", "0.01", "--output-variables", "knee.phi"]
    code, _, err = run_cli(*args, capsys=capsys)
    assert code == 0, err
    for folder in run_folders(out):  # every case
        header = (folder / "results.csv").read_text().splitlines()[0]
        assert header == "time,knee.phi"
        data = read_results(folder / "results.csv")
        assert np.allclose(data["time"], np.arange(51) * 0.01, rtol=0, atol=1e-12)


def test_run_options_reach_the_run(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["run", "fes_step", "--out", str(out), "--quiet", "--start-time", "2.0"]
    args += ["--stop-time", "2.1", "--step-size", "0.0005", "--step", "controller=0.01"]
    args += ["--algorithm", "jacobi", "--output-variables", "knee.phi,controller.alpha"]
    args += ["--output-interval", "0.0005"]
    code, _, err = run_cli(*args, capsys=capsys)
    assert code == 0, err
    folder = run_folders(out)[0]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["algorithm"] == "jacobi" and summary["step"] == 0.0005
    assert summary["start_time"] == 2.0 and summary["steps"] == 200
    data = read_results(folder / "results.csv")
    assert data["time"][0] == 2.0 and list(data) == ["time", "knee.phi", "controller.alpha"]
    # the controller holds its output for 10 ms = 20 base steps
    changes = np.flatnonzero(np.diff(data["controller.alpha"]) != 0)
    assert len(changes) <= 10


@pytest.mark.parametrize(
    "args,text",
    [
        (("--step", "nosuch=0.01"), "--step nosuch=...: no component 'nosuch'"),
        (("--step", "controller=0.0015"), "is not a whole multiple of the base step"),
        (("--step", "controller"), "expected INSTANCE=VALUE"),
        (("--fmu", "knee=missing.fmu"), "--fmu ...=missing.fmu: no such FMU file"),
        (("--fmu", "nosuch=KneeJoint"), "--fmu nosuch=...: no component 'nosuch'"),
        (("--output-interval", "0.0015"), "output_interval 0.0015 s must be a whole multiple"),
        (("--step-size", "0"), "--step-size 0.0: must be a positive number"),
        (("--output-variables", "phi"), "expected instance.variable names"),
        (("--output-variables", "knee.phii"), "recorded variable 'knee.phii'"),
    ],
)
def test_bad_run_options_exit_2_naming_the_option(tmp_path, capsys, args, text):
    argv = ["run", "fes_step", "--out", str(tmp_path / "o"), "--quiet", *args]
    code, _, err = run_cli(*argv, capsys=capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and text in err, err


def test_swap_a_block_for_another_fmu(tmp_path, capsys, resolve):
    """``--fmu knee=build/fmus/KneeJointC.fmu``: the native knee runs in the FES loop and gives
    the same bits as the Python one (same equations, strict IEEE arithmetic)."""
    from kneecosim.fmus.native_fmu import find_compiler

    if find_compiler() is None:
        pytest.skip("no C compiler: KneeJointC cannot be built")
    native = resolve("KneeJointC")
    runs = {}
    for name, extra in (("py", []), ("c", ["--fmu", f"knee={native}"])):
        out = tmp_path / name
        args = ["run", "fes_step", "--stop-time", "3", "--out", str(out), "--quiet", *extra]
        code, _, err = run_cli(*args, capsys=capsys)
        assert code == 0, err
        runs[name] = [read_results(f / "results.csv") for f in run_folders(out)]
    for py, c in zip(runs["py"], runs["c"], strict=True):
        assert np.array_equal(py["knee.phi"], c["knee.phi"])
    result = kneecosim.run("fes_step", stop_time=2.05, fmus={"knee": native}, progress=False)
    assert result.ok and result.scenario.components["knee"].fmu == str(native)


def test_fmu_messages_reach_the_user(tmp_path, capsys):
    """``--set controller.mode=pid``: the controller's own log says what is valid."""
    out = tmp_path / "out"
    argv = ["run", "fes_step", "--set", "controller.mode=pid", "--out", str(out), "--quiet"]
    code, _, err = run_cli(*argv, capsys=capsys)
    assert code == 1
    said = "unknown FES control mode 'pid'; valid: mpc, pole_placement"
    assert "logged no message" not in err
    assert "controller logged" in err and said in err
    summary = json.loads((out / "summary.json").read_text())
    failed = summary["cases"][0] if "cases" in summary else summary
    assert failed["failed_instance"] == "controller"
    assert any(said in line for line in failed["fmu_log"])


def test_python_api(tmp_path, capsys):
    """kneecosim.run / scenarios / build / Result, printing nothing."""
    assert "fes_step" in kneecosim.scenarios()
    result = kneecosim.run("fes_step", stop_time=3, progress=False)
    assert result.ok and result.status == "ok"
    frame = result.to_pandas()
    assert result.cases, "fes_step has [[cases]]"
    width = len(next(iter(result.cases.values())).data) + 1  # + the case column
    assert frame.shape == (3001 * len(result.cases), width) and "knee.phi" in frame
    for name, case in result.cases.items():
        assert set(case.metrics) == {m.name for m in case.scenario.metrics}
        assert result.metrics[name] == case.metrics
    assert [c["label"] for c in result.criteria] == [
        c["label"] for case in result.summary["cases"] for c in case["criteria"]
    ]
    fig = result.plot(tmp_path / "f.png")
    assert (tmp_path / "f.png").is_file() and fig.axes
    single = kneecosim.run("fes_models", progress=False)
    assert not single.cases and single.to_pandas().shape == (4001, len(single.data))
    changed = kneecosim.run(
        "fes_step", set={"knee.phi0": 1.2}, stop_time=0.01, output_variables=["knee.phi"],
        progress=False,
    )  # fmt: skip
    for case in changed.cases.values():
        assert case.data["knee.phi"][0] == 1.2 and list(case.data) == ["time", "knee.phi"]
    assert kneecosim.build(["Reference"])[0].name == "Reference.fmu"
    with pytest.raises(kneecosim.errors.UsageError):
        kneecosim.build(["NoSuchFMU"])
    assert capsys.readouterr().out == ""


def test_the_single_run_progress_bar_stays():
    sc = kneecosim.api.load_any("fes_step")
    update, bar = runner._progress_bar(sc, True)
    try:
        assert bar.leave is True
    finally:
        bar.close()


def test_build_shows_progress(capsys):
    from kneecosim.app.progress import build_progress

    with build_progress(2) as step:
        step("A")
        step("B")
    err = capsys.readouterr().err
    assert "build" in err and "2/2" in err
