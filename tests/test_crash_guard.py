"""A crashing native FMU, SIGTERM and SIGHUP do not lose a run.

A C FMU built here (from the fault FMU of test_faults, plus three crash modes) segfaults,
aborts or calls exit(0) inside fmi2DoStep at t = 0.05 s. ``kneecosim run`` must exit 1, with a
summary.json naming the crash, the instance and the time, a results.csv of whole rows (header
included) up to the crash, one line on stderr, and no temporary folder left. Without the guard
(``KNEECOSIM_CRASH_GUARD=0``) the same run dies with the signal: what the guard is for.

SIGTERM or SIGHUP sent mid-run stop it as Ctrl-C does: summary.json, whole rows, exit 1.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
from test_faults import CLI, NATIVE_DESCRIPTION, NATIVE_SOURCE, scenario_text
from waiting import rows_written, wait_for

from kneecosim.fmus.native_fmu import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

CRASHES = r"""
        if (c->fail_status == 5) { volatile int *p = NULL; *p = 1; }  /* segmentation fault */
        if (c->fail_status == 6) abort();
        if (c->fail_status == 7) exit(0);
        if (c->fail_status > 0) {"""

#: An instance named boom_instantiate, boom_terminate or boom_free segfaults in that call.
SEGFAULT = "{ volatile int *p = NULL; *p = 1; }"
LIFE_CYCLE_CRASHES = [
    (
        "    Inst *c = calloc(1, sizeof(Inst));",
        f'    if (strcmp(name, "boom_instantiate") == 0) {SEGFAULT}\n'
        "    Inst *c = calloc(1, sizeof(Inst));",
    ),
    (
        "fmi2Terminate(fmi2Component c) { return fmi2OK; }",
        "fmi2Terminate(fmi2Component c) {\n"
        f'    if (strcmp(((Inst *)c)->name, "boom_terminate") == 0) {SEGFAULT}\n'
        "    return fmi2OK;\n}",
    ),
    (
        "fmi2FreeInstance(fmi2Component c) { free(c); }",
        "fmi2FreeInstance(fmi2Component c) {\n"
        f'    if (strcmp(((Inst *)c)->name, "boom_free") == 0) {SEGFAULT}\n'
        "    free(c);\n}",
    ),
]

MODES = {"segfault": (5, "SIGSEGV"), "abort": (6, "SIGABRT"), "exit0": (7, "exit 0")}


@pytest.fixture(scope="module")
def crash_fmu(tmp_path_factory) -> Path:
    return build_crash_fmu(tmp_path_factory.mktemp("crash_fmu"))


def build_crash_fmu(work: Path) -> Path:
    """RelCrash.fmu in ``work``: the C fault FMU with fail_status 5 (segfault), 6 (abort) and
    7 (exit(0)) in doStep from t >= fail_at (also used by bench/reliability_table.py)."""
    from kneecosim.fmus.native_fmu import compile_shared, package_fmu, shared_library_suffix

    work.mkdir(parents=True, exist_ok=True)
    source = NATIVE_SOURCE.replace("        if (c->fail_status > 0) {", CRASHES, 1)
    for old, new in LIFE_CYCLE_CRASHES:
        assert old in source
        source = source.replace(old, new, 1)
    assert source != NATIVE_SOURCE
    (work / "rel_crash.c").write_text(source)
    lib = compile_shared([work / "rel_crash.c"], work / f"RelCrash{shared_library_suffix()}")
    description = (
        NATIVE_DESCRIPTION.replace("RelNative", "RelCrash")
        .replace('max="4"', 'max="7"')
        .replace("0e1000000001", "0e1000000013")
    )
    return package_fmu(work / "RelCrash.fmu", description.encode(), lib, "RelCrash")


def _scenario(
    folder: Path, fmu: Path, fail_status: int, fail_at: float = 0.05, **simulation
) -> Path:
    components = {
        "good": {"fmu": fmu},
        "bad": {"fmu": fmu, "parameters": {"fail_status": fail_status, "fail_at": fail_at}},
    }
    path = folder / "scenario.toml"
    path.write_text('record = ["good.y", "bad.y"]\n' + scenario_text(components, **simulation))
    return path


def _cli(args: list[str], tmp: Path, **env: str) -> subprocess.Popen:
    tmp.mkdir(exist_ok=True)
    environment = {**os.environ, "TMPDIR": str(tmp), **env}
    return subprocess.Popen(
        [*CLI, *args], env=environment, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _whole_rows(results: Path) -> tuple[list[str], list[list[float]]]:
    text = results.read_text()
    assert text.endswith("\n"), "results.csv ends in a partial row"
    header, *lines = text.splitlines()
    rows = [[float(x) for x in line.split(",")] for line in lines]
    assert all(len(r) == len(header.split(",")) for r in rows)
    return header.split(","), rows


@pytest.mark.parametrize("mode", list(MODES))
def test_a_crashing_fmu_fails_the_run_cleanly(crash_fmu, tmp_path, mode):
    status, cause = MODES[mode]
    scenario = _scenario(tmp_path, crash_fmu, status)
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    proc = _cli(["run", str(scenario), "--out", str(out), "--quiet"], tmp)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, (proc.returncode, stderr)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["fault"] == "crash"
    assert summary["crash"] == cause
    assert summary["failed_instance"] == "bad"
    assert summary["failed_time"] == pytest.approx(0.05)
    assert "instance 'bad' at t=0.05 s" in summary["message"]
    header, rows = _whole_rows(out / "results.csv")
    assert header == ["time", "good.y", "bad.y"]
    assert [round(r[0], 9) for r in rows] == [round(0.01 * i, 9) for i in range(6)]
    assert summary["rows"] == 6
    assert stderr.strip().count("\n") == 0 and summary["message"] in stderr, stderr
    assert "Traceback" not in stderr
    assert list(tmp.iterdir()) == []  # the extracted FMUs and the guard's own folder are gone


def test_without_the_guard_the_crash_takes_the_command_with_it(crash_fmu, tmp_path):
    """The control: the same segfault with KNEECOSIM_CRASH_GUARD=0 kills kneecosim itself."""
    scenario = _scenario(tmp_path, crash_fmu, MODES["segfault"][0])
    proc = _cli(
        ["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"],
        tmp_path / "tmp",
        KNEECOSIM_CRASH_GUARD="0",
    )
    proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGSEGV
    assert not (tmp_path / "out" / "summary.json").exists()


def test_a_crash_in_a_case_writes_both_summaries(crash_fmu, tmp_path):
    scenario = _scenario(tmp_path, crash_fmu, 0)
    text = scenario.read_text()
    text += '[[cases]]\nname = "fine"\n[[cases]]\nname = "crash"\nset = { "bad.fail_status" = 5 }\n'
    scenario.write_text(text)
    out = tmp_path / "out"
    proc = _cli(["run", str(scenario), "--out", str(out), "--quiet"], tmp_path / "tmp")
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 1, stderr
    top = json.loads((out / "summary.json").read_text())
    assert top["status"] == "failed" and "case 'crash'" in top["message"]
    assert [c["status"] for c in top["cases"]] == ["ok", "failed"]
    assert json.loads((out / "crash" / "summary.json").read_text())["crash"] == "SIGSEGV"
    assert len(_whole_rows(out / "fine" / "results.csv")[1]) == 11


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_stop_a_run_as_ctrl_c_does(crash_fmu, tmp_path, sig):
    scenario = _scenario(tmp_path, crash_fmu, 0, stop_time=2000.0, step=0.0001)
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    proc = _cli(["run", str(scenario), "--out", str(out), "--quiet"], tmp)
    results = out / "results.csv"
    wait_for(lambda: rows_written(results) > 10, "more than 10 rows", proc)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted", summary
    assert summary["message"].startswith(f"interrupted by {sig.name} at t=")
    header, rows = _whole_rows(results)
    assert len(rows) == summary["rows"] > 10
    assert rows[-1][0] == pytest.approx(summary["end_time"])
    assert "Traceback" not in stderr
    assert list(tmp.iterdir()) == []


# -- a full disk, two runs into one folder, outputs of an earlier run --
def test_a_full_disk_fails_the_run_with_whole_rows(crash_fmu, tmp_path):
    """RLIMIT_FSIZE (a real kernel limit, EFBIG on the write that passes it) at 64 KiB:
    results.csv stops at the last whole row below it, summary.json says so, exit 1."""
    import resource

    limit = 64 * 1024
    scenario = _scenario(tmp_path, crash_fmu, 0, stop_time=2.0, step=0.0001)
    out = tmp_path / "out"

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run(
        [*CLI, "run", str(scenario), "--out", str(out), "--quiet"],
        env={**os.environ, "TMPDIR": str(tmp_path)},
        preexec_fn=small_files,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["fault"] == "disk-full", summary
    assert "File too large" in summary["message"]
    header, rows = _whole_rows(out / "results.csv")
    assert (out / "results.csv").stat().st_size <= limit
    assert len(rows) == summary["rows"] > 100
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr


def _slow_run(crash_fmu: Path, folder: Path, out: Path) -> subprocess.Popen:
    folder.mkdir(exist_ok=True)
    scenario = _scenario(folder, crash_fmu, 0, stop_time=2000.0, step=0.0001)
    proc = _cli(["run", str(scenario), "--out", str(out), "--quiet"], folder / "tmp")
    results = out / "results.csv"
    wait_for(lambda: results.exists() and results.stat().st_size > 0, "results.csv begun", proc)
    return proc


def test_a_second_run_into_a_busy_folder_is_refused(crash_fmu, tmp_path):
    out = tmp_path / "out"
    first = _slow_run(crash_fmu, tmp_path / "a", out)
    try:
        second = _cli(
            ["run", str(_scenario(tmp_path, crash_fmu, 0)), "--out", str(out), "--quiet"],
            tmp_path / "tmp",
        )
        _, stderr = second.communicate(timeout=60)
        assert second.returncode == 2, stderr
        assert "another kneecosim run (process" in stderr and stderr.count("\n") == 1
        assert first.poll() is None  # the first run goes on, its results untouched
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    assert first.returncode == 1
    header, rows = _whole_rows(out / "results.csv")
    assert len(rows) == json.loads((out / "summary.json").read_text())["rows"]
    again = _cli(
        ["run", str(_scenario(tmp_path, crash_fmu, 0)), "--out", str(out), "--quiet"],
        tmp_path / "tmp",
    )
    assert again.wait(timeout=60) == 0  # free again once the first run ended


PLOT = '[plot]\ntitle = "y"\n[[plot.panels]]\nsignals = ["good.y"]\nylabel = "y (s)"\n'


def test_a_rerun_that_fails_leaves_no_outputs_of_the_earlier_run(crash_fmu, tmp_path):
    from test_faults import run_cli

    fine = _scenario(tmp_path, crash_fmu, 0)
    fine.write_text(fine.read_text() + PLOT)
    out = tmp_path / "out"
    assert run_cli(["run", str(fine)], out).code == 0
    assert (out / "figure.png").is_file() and (out / "results.json").is_file()
    (tmp_path / "f").mkdir()
    failing = _scenario(tmp_path / "f", crash_fmu, 3, 0.0)  # fmi2Error at the first step
    failing.write_text(failing.read_text() + PLOT)
    outcome = run_cli(["run", str(failing)], out)
    assert outcome.code == 1, outcome.stderr
    assert outcome.summary["status"] == "failed"
    assert not (out / "figure.png").exists()  # the earlier run's figure is gone
    assert len(outcome.rows()[1]) == 1


# -- long runs ----------------------------------------------------------------
def test_a_very_long_run_needing_memory_is_refused_up_front(crash_fmu, tmp_path):
    """1e6 s at 1 ms with a metric: 1e9 rows cannot be kept for the metric: exit 2 at once.
    (1e7 s at 1 ms, 1e10 steps, is over the schema's step limit: exit 2 as well.)"""
    from test_faults import run_cli

    for stop, message in ((1e6, "1,000,000,001 rows"), (1e7, "must be a whole number")):
        scenario = _scenario(tmp_path, crash_fmu, 0, stop_time=stop, step=0.001)
        metric = '[[metrics]]\nname = "end"\nkind = "final_value"\nsignal = "good.y"\n'
        scenario.write_text(scenario.read_text() + metric)
        outcome = run_cli(["run", str(scenario)], tmp_path / "out")
        assert outcome.code == 2, outcome.stderr
        assert message in outcome.stderr and outcome.stderr.count("\n") == 1, outcome.stderr
        assert not (tmp_path / "out" / "results.csv").exists()


def test_a_run_without_metrics_streams_and_keeps_no_rows(crash_fmu, tmp_path, monkeypatch):
    """Over the cap with nothing needing memory: results.csv gets every row, memory none."""
    from kneecosim.cli import main
    from kneecosim.orchestration.outputs import recorder as recorder_module

    monkeypatch.setenv("KNEECOSIM_MAX_VALUES", "100")  # 11 rows x 3 columns = 33 fits
    monkeypatch.setenv("KNEECOSIM_CRASH_GUARD", "0")  # in this process, to see the Recorder
    kept: list[int] = []
    original = recorder_module.Recorder.close

    def spy(self):
        kept.append(self.kept)
        original(self)

    monkeypatch.setattr(recorder_module.Recorder, "close", spy)
    scenario = _scenario(tmp_path, crash_fmu, 0, stop_time=1.0, step=0.01)  # 101 rows: over
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert kept == [0]
    assert len(_whole_rows(tmp_path / "out" / "results.csv")[1]) == 101
    short = _scenario(tmp_path / "s", crash_fmu, 0) if (tmp_path / "s").mkdir() is None else None
    assert main(["run", str(short), "--out", str(tmp_path / "out2"), "--quiet"]) == 0
    assert kept == [0, 11]  # under the cap: kept, as always
