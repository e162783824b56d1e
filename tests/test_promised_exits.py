"""Exit statuses as promised, from the command line on real files: bad input is 2 (one line,
nothing written), a failed or incomplete run is 1, never an internal error (3)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from test_crash_guard import _scenario, build_crash_fmu
from test_faults import run_cli

CLI = [sys.executable, "-m", "kneecosim.cli"]


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    return build_crash_fmu(tmp_path_factory.mktemp("exits_fmu"))


def cli(*argv: str, **kwargs) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *argv], capture_output=True, text=True, timeout=300, **kwargs)


@pytest.mark.parametrize("what", ["not an FMU", "a folder", "missing"])
def test_doctor_on_something_that_is_not_an_fmu_is_exit_2(tmp_path, what):
    target = {"not an FMU": tmp_path / "x.fmu", "a folder": tmp_path, "missing": tmp_path / "m"}
    (tmp_path / "x.fmu").write_text("hello\n")
    proc = cli("doctor", str(target[what]), "--no-host")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "internal error" not in proc.stderr


@pytest.mark.parametrize(
    "argv",
    [
        ["--set", "good.fail_at=1" + "0" * 400],  # beyond any float
        ["--set", "good.fail_status=" + "9" * 30],  # beyond 64 bits
    ],
)
def test_huge_integers_are_exit_2(tmp_path, fmu, argv):
    outcome = run_cli(["run", str(_scenario(tmp_path, fmu, 0)), *argv], tmp_path / "out")
    assert outcome.code == 2 and outcome.stderr.count("\n") == 1, outcome.stderr
    assert "internal error" not in outcome.stderr


def test_a_plot_scale_of_1e308_is_exit_2(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, 0)
    path.write_text(
        path.read_text() + '[[plot.panels]]\nsignals = ["good.y"]\nscale = 1e308\nylabel = "y"\n'
    )
    outcome = run_cli(["run", str(path)], tmp_path / "out")
    assert outcome.code == 2 and "scale 1e+308" in outcome.stderr, outcome.stderr


def test_closed_stdout_is_exit_2_and_a_full_stdout_exit_1(tmp_path, fmu):
    path = _scenario(tmp_path, fmu, 0)
    closed = subprocess.run(
        [*CLI, "run", str(path), "--out", str(tmp_path / "a"), "--quiet"],
        stdout=None,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
        preexec_fn=lambda: os.close(1),
    )
    assert closed.returncode == 2 and "standard output is closed" in closed.stderr
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [*CLI, "run", str(path), "--out", str(tmp_path / "b")],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=300,
        )
    assert proc.returncode == 1, proc.stderr
    assert "cannot write to standard output" in proc.stderr and "internal" not in proc.stderr
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["status"] == "ok"


def test_sweep_with_a_malformed_scheduler_writes_nothing(tmp_path):
    out = tmp_path / "out"
    proc = cli("sweep", "fes_patients", "--scheduler", "foo", "--out", str(out))
    assert proc.returncode == 2 and "--scheduler foo" in proc.stderr
    assert not out.exists()


def test_export_ssp_never_overwrites_its_input_or_a_foreign_file(tmp_path):
    scenario = tmp_path / "knee.toml"
    scenario.write_text(
        '[simulation]\nstop_time = 0.1\nstep = 0.001\n[components.knee]\nfmu = "KneeJoint"\n'
    )
    before = scenario.read_bytes()
    assert cli("export-ssp", str(scenario), "--out", str(scenario)).returncode == 2
    assert scenario.read_bytes() == before
    foreign = tmp_path / "mine.ssp"
    foreign.write_text("the user's\n")
    assert cli("export-ssp", str(scenario), "--out", str(foreign)).returncode == 2
    assert foreign.read_text() == "the user's\n"
    ours = tmp_path / "k.ssp"
    assert cli("export-ssp", str(scenario), "--out", str(ours)).returncode == 0
    assert cli("export-ssp", str(scenario), "--out", str(ours)).returncode == 0  # its own: again
    assert "SystemStructure.ssd" in zipfile.ZipFile(ours).namelist()
    assert cli("export-ssp", str(ours)).returncode == 2  # the default --out is the input


@pytest.mark.parametrize(
    "instances, message",
    [(["knee", "knee"], "given twice"), (["../x"], "not a component name"),
     (["a.b"], "not a component name")],
)  # fmt: skip
def test_identify_refuses_duplicate_and_unsafe_instance_names(tmp_path, instances, message):
    data = tmp_path / "d.csv"
    data.write_text("time,phi\n0,0\n")
    argv = ["identify", "pendulum", str(data), "--mass", "70", "--height", "1.75"]
    for name in instances:
        argv += ["--instance", name]
    proc = cli(*argv, "--out", str(tmp_path / "p.toml"))
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert not (tmp_path / "p.toml").exists()


def test_an_unwritable_out_between_cases_is_a_failed_run(tmp_path, fmu):
    """The second case's folder cannot be made: exit 1 with the first case's results kept."""
    path = _scenario(tmp_path, fmu, 0)
    path.write_text(path.read_text() + '[[cases]]\nname = "a"\n[[cases]]\nname = "b"\n')
    out = tmp_path / "out"
    out.mkdir()
    hook = tmp_path / "sitecustomize.py"  # b's folder is made read-only-parented when a ends
    hook.write_text(
        "import os, kneecosim.orchestration.runner as r\n"
        "real = r.run_single\n"
        "def run_single(sc, out_dir, *a, **k):\n"
        "    if out_dir is not None and out_dir.name == 'b':\n"
        "        raise PermissionError(13, 'Permission denied', str(out_dir))\n"
        "    return real(sc, out_dir, *a, **k)\n"
        "r.run_single = run_single\n"
    )
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}:{os.environ.get('PYTHONPATH', '')}"}
    proc = cli("run", str(path), "--out", str(out), "--quiet", env=env)
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "cannot write into" in summary["message"]
    assert json.loads((out / "a" / "summary.json").read_text())["status"] == "ok"


def _fmu_with(tmp_path: Path, fmu: Path, members: dict[str, bytes]) -> Path:
    copy = tmp_path / "Extra.fmu"
    copy.write_bytes(fmu.read_bytes())
    with zipfile.ZipFile(copy, "a") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return copy


def test_an_fmu_of_too_many_members_is_refused_and_the_cap_overridable(tmp_path, fmu):
    many = _fmu_with(tmp_path, fmu, {f"resources/m{i}": b"" for i in range(10_001)})
    path = _scenario(tmp_path, many, 0)
    proc = cli("run", str(path), "--out", str(tmp_path / "a"), "--quiet")
    assert proc.returncode == 2 and "10" in proc.stderr and "members" in proc.stderr
    env = {**os.environ, "KNEECOSIM_MAX_ZIP_MEMBERS": "20000"}
    proc = cli("run", str(path), "--out", str(tmp_path / "b"), "--quiet", env=env)
    assert proc.returncode == 0, proc.stderr


def test_a_full_temp_folder_while_unpacking_is_a_failed_run_not_bad_input(tmp_path, fmu):
    import resource

    big = _fmu_with(tmp_path, fmu, {"resources/blob": os.urandom(400_000)})
    path = _scenario(tmp_path, big, 0)
    tmp = tmp_path / "tmp"
    tmp.mkdir()

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    proc = subprocess.run(
        [*CLI, "run", str(path), "--out", str(tmp_path / "out"), "--quiet"],
        env={**os.environ, "TMPDIR": str(tmp)},
        preexec_fn=small_files,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1, proc.stderr
    assert "cannot extract" in proc.stderr and "internal" not in proc.stderr
