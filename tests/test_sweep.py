"""Parameter sweeps on a real dask.distributed LocalCluster: draws, results, resume, failures.

The runs use a knee-only scenario (the KneeJoint FMU swinging freely from phi0), written here.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from dask.distributed import LocalCluster

from kneecosim.api import sweep as run_sweep
from kneecosim.app.commands import register_sweep
from kneecosim.fmus.build import build_fmu
from kneecosim.models.parameters import (
    FES_HEALTHY,
    FES_HEALTHY_RELATIVE_SD,
    FES_PARAMETER_SPREAD,
)
from kneecosim.orchestration.outputs.recorder import read_results
from kneecosim.orchestration.scenario.schema import ScenarioError
from kneecosim.orchestration.sweep.run import expand_cases, load_sweep

ROOT = Path(__file__).resolve().parent.parent

SCENARIO = """
record = ["knee.phi", "knee.dphi"]

[simulation]
name = "knee_swing"
stop_time = 1.0
step = 0.001
output_interval = 0.01

[components.knee]
fmu = "{fmu}"
parameters = {{ phi0 = 0.5 }}

[[metrics]]
name = "final_deg"
kind = "final_value"
signal = "knee.phi"
scale = 57.29577951308232

[[criteria]]
metric = "final_deg"
max = 100.0
"""

SWEEP = """
[sweep]
name = "swing"
base = "knee.toml"
samples = {samples}
seed = {seed}
{extra}

[[parameters]]
name = "knee.B"
normal = {{ relative_sd = 0.2 }}

[[parameters]]
name = "knee.phi0"
values = [0.4, 0.9]

[[metrics]]
name = "peak_speed"
kind = "max_abs"
signal = "knee.dphi"
"""


def write_sweep(folder: Path, fmu: str, samples=3, seed=7, extra="", body=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "knee.toml").write_text(SCENARIO.format(fmu=fmu))
    path = folder / "swing.toml"
    text = body if body is not None else SWEEP.format(samples=samples, seed=seed, extra=extra)
    path.write_text(text)
    return path


def read_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("fmus")
    build_fmu("KneeJoint", folder)
    return folder


@pytest.fixture(scope="module")
def knee_fmu(build_dir: Path) -> str:
    """A fixed KneeJoint FMU (by path), so that rebuilds elsewhere cannot change it mid-test."""
    copy = build_dir / "fixed" / "KneeJoint.fmu"
    copy.parent.mkdir()
    shutil.copyfile(build_dir / "KneeJoint.fmu", copy)
    return str(copy)


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as c:
        yield c


@pytest.fixture(scope="module")
def two_worker_sweep(tmp_path_factory, cluster, build_dir):
    """A 6-run sweep (3 random B x 2 phi0) through the 2-worker cluster, FMU built by name."""
    folder = tmp_path_factory.mktemp("swing")
    spec = write_sweep(folder, "KneeJoint")
    out = folder / "out"
    report = run_sweep(spec, out, scheduler=cluster.scheduler_address, build_dir=build_dir)
    return spec, out, report


# -- the sweep description -------------------------------------------------------------------
def test_draws_follow_the_declared_distributions(tmp_path):
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(
        '[sweep]\nbase = "b.toml"\nsamples = 4000\nseed = 3\n'
        '[[parameters]]\nname = "knee.J"\nnormal = { relative_sd = 0.1 }\n'
        '[[parameters]]\nname = "knee.B"\nuniform = { low = 0.05, high = 0.1 }\n'
        '[[parameters]]\nname = "knee.K"\nnormal = { mean = 0.2, sd = 0.01 }\n'
        '[[parameters]]\nname = "controller.mode"\nvalues = ["mpc", "pole_placement"]\n'
    )
    spec = load_sweep(spec_path)
    cases = expand_cases(spec, {"knee.J": FES_HEALTHY.J, "knee.B": None, "knee.K": None})
    assert len(cases) == 8000
    assert [c.run_id for c in cases] == sorted(c.run_id for c in cases)
    by_mode = {m: [c for c in cases if c.values["controller.mode"] == m] for m in ("mpc",)}
    j = np.array([c.values["knee.J"] for c in by_mode["mpc"]])
    b = np.array([c.values["knee.B"] for c in by_mode["mpc"]])
    k = np.array([c.values["knee.K"] for c in by_mode["mpc"]])
    # mean within 4 standard errors, sd within 5 % (4000 draws)
    assert abs(j.mean() - FES_HEALTHY.J) < 4 * 0.1 * FES_HEALTHY.J / math.sqrt(4000)
    assert j.std() == pytest.approx(0.1 * FES_HEALTHY.J, rel=0.05)
    assert abs(k.mean() - 0.2) < 4 * 0.01 / math.sqrt(4000) and k.std() == pytest.approx(
        0.01, rel=0.05
    )
    assert 0.05 <= b.min() and b.max() <= 0.1 and b.mean() == pytest.approx(0.075, abs=0.002)
    # every sample runs with both modes on the same patient
    for s in range(0, 4000, 997):
        pair = [c for c in cases if c.sample == s]
        assert [c.values["controller.mode"] for c in pair] == ["mpc", "pole_placement"]
        assert pair[0].values["knee.J"] == pair[1].values["knee.J"]
    # same seed, same draws; another seed, other draws; another parameter leaves these alone
    again = expand_cases(load_sweep(spec_path), {"knee.J": FES_HEALTHY.J})
    assert [c.values for c in again] == [c.values for c in cases]
    spec_path.write_text(spec_path.read_text().replace("seed = 3", "seed = 4"))
    other = expand_cases(load_sweep(spec_path), {"knee.J": FES_HEALTHY.J})
    assert other[0].values["knee.J"] != cases[0].values["knee.J"]
    spec_path.write_text(
        spec_path.read_text().replace("seed = 4", "seed = 3")
        + '[[parameters]]\nname = "knee.tau_g"\nnormal = { mean = 9.0, sd = 1.0 }\n'
    )
    more = expand_cases(load_sweep(spec_path), {"knee.J": FES_HEALTHY.J})
    assert [c.values["knee.J"] for c in more] == [c.values["knee.J"] for c in cases]


@pytest.mark.parametrize(
    "parameter, message",
    [
        ('name = "knee.J"\nnormal = { relative_sd = 0.1 }\nvalues = [1]', "exactly one of"),
        ('name = "knee.J"\nnormal = { spread = 0.1 }', "parameters[0].normal.spread: unknown key"),
        ('name = "knee.J"\nuniform = { low = 2.0, high = 1.0 }', "high is below low"),
        ('name = "knee.J"\ngrid = { start = 0.1, stop = 0.2 }', "parameters[0].grid.num: missing"),
        ('name = "kneeJ"\nvalues = [1]', "instance.variable"),
    ],
)
def test_bad_sweep_files_are_one_line_errors(tmp_path, parameter, message):
    path = tmp_path / "s.toml"
    path.write_text(
        f'[sweep]\nbase = "b.toml"\nsamples = 2\nseed = 1\n[[parameters]]\n{parameter}\n'
    )
    with pytest.raises(ScenarioError, match=re.escape(message)):
        load_sweep(path)


def test_unknown_parameter_is_rejected_before_any_run(tmp_path, knee_fmu):
    body = SWEEP.format(samples=2, seed=1, extra="").replace('"knee.phi0"', '"knee.phi_zero"')
    spec = write_sweep(tmp_path, knee_fmu, body=body)
    with pytest.raises(ScenarioError, match="no variable 'phi_zero'"):
        run_sweep(spec, tmp_path / "out")
    assert not (tmp_path / "out" / "runs.csv").exists()


def test_fes_patients_sweep_is_200_patients_times_two_controllers():
    spec = load_sweep(ROOT / "sweeps" / "fes_patients.toml")
    assert spec.base == (ROOT / "scenarios" / "fes_step.toml").resolve()
    centers = {"knee.J": FES_HEALTHY.J, "knee.tau_g": FES_HEALTHY.tau_g}
    centers |= {"knee.B": FES_HEALTHY.B, "knee.K": FES_HEALTHY.K}
    assert spec.sweep.cases == ["mpc", "pole_placement"]  # fes_step's two paper laws
    cases = expand_cases(spec, centers, spec.sweep.cases)
    assert len(cases) == 400 and len({c.run_id for c in cases}) == 400
    assert [c.case for c in cases[:2]] == ["mpc", "pole_placement"]
    assert cases[0].values == cases[1].values  # both laws on the same patient
    # the spreads are those of models/parameters.py ([FES] Table 4, and the chosen default)
    spread = {p.name: p.options["relative_sd"] for p in spec.parameters if p.kind == "normal"}
    assert spread == {
        "knee.B": FES_HEALTHY_RELATIVE_SD["B"],
        "knee.K": FES_HEALTHY_RELATIVE_SD["K"],
        "knee.J": FES_PARAMETER_SPREAD,
        "knee.tau_g": FES_PARAMETER_SPREAD,
    }
    for name, rel in spread.items():
        x = np.array([c.values[name] for c in cases[::2]])
        assert abs(x.mean() / centers[name] - 1) < 4 * rel / math.sqrt(200)
        assert 0.75 * rel < x.std() / centers[name] < 1.25 * rel


# -- running on the cluster ----------------------------------------------------------------------
def test_sweep_runs_every_case_on_the_cluster(two_worker_sweep):
    spec, out, report = two_worker_sweep
    assert (report.runs, report.ok, report.failed, report.pending) == (6, 6, 0, 0)
    rows = read_rows(out / "runs.csv")
    assert [r["run_id"] for r in rows] == [
        "0000-0",
        "0000-1",
        "0001-0",
        "0001-1",
        "0002-0",
        "0002-1",
    ]
    assert list(rows[0])[:6] == ["run_id", "sample", "knee.B", "knee.phi0", "status", "reason"]
    assert {"criteria_passed", "final_deg", "peak_speed"} <= set(rows[0])
    for row in rows:
        data = read_results(out / "runs" / row["run_id"] / "results.csv")
        summary = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
        assert summary["status"] == "ok" and summary["sweep"]["run_id"] == row["run_id"]
        # each run got its own parameters: it starts at its phi0 and ends where its metric says
        assert data["knee.phi"][0] == float(row["knee.phi0"])
        assert math.degrees(data["knee.phi"][-1]) == pytest.approx(float(row["final_deg"]))
        assert np.max(np.abs(data["knee.dphi"])) == pytest.approx(float(row["peak_speed"]))
    # the same patient (sample) has the same B for both phi0
    assert rows[0]["knee.B"] == rows[1]["knee.B"] != rows[2]["knee.B"]
    # less damping leaves more of the swing: compare the two extreme B at phi0 = 0.4
    first = [r for r in rows if r["knee.phi0"] == "0.4"]
    speeds = sorted((float(r["knee.B"]), float(r["peak_speed"])) for r in first)
    assert speeds[0][1] > speeds[-1][1]
    timing = read_rows(out / "timing.csv")
    assert len(timing) == 6 and all(float(t["wall_time_s"]) > 0 for t in timing)
    # 6 runs on the 2 workers: both worked, and each ran several FMU instances in one process
    per_worker = Counter(t["worker"] for t in timing)
    assert len(per_worker) == 2 and max(per_worker.values()) >= 3
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "fmus" / "KneeJoint.fmu").exists()
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["runs"] == 6 and "KneeJoint.fmu" in manifest["fmus"]


def test_same_seed_gives_identical_runs_csv_with_one_or_two_workers(
    tmp_path, two_worker_sweep, build_dir
):
    spec, out2, _ = two_worker_sweep
    out1 = tmp_path / "one"
    report = run_sweep(spec, out1, workers=1, build_dir=build_dir)  # its own LocalCluster
    assert report.ok == 6
    assert len({t["worker"] for t in read_rows(out1 / "timing.csv")}) == 1
    assert (out1 / "runs.csv").read_bytes() == (out2 / "runs.csv").read_bytes()
    out0 = tmp_path / "here"  # no Dask: one after another in this process
    assert run_sweep(spec, out0, workers=0, build_dir=build_dir).ok == 6
    assert (out0 / "runs.csv").read_bytes() == (out2 / "runs.csv").read_bytes()


def test_other_seed_gives_other_runs(tmp_path, cluster, knee_fmu):
    a = run_sweep(
        write_sweep(tmp_path / "a", knee_fmu, 2, 1),
        tmp_path / "a" / "out",
        scheduler=cluster.scheduler_address,
    )
    b = run_sweep(
        write_sweep(tmp_path / "b", knee_fmu, 2, 2),
        tmp_path / "b" / "out",
        scheduler=cluster.scheduler_address,
    )
    assert a.ok == b.ok == 4
    assert (a.out / "runs.csv").read_text() != (b.out / "runs.csv").read_text()


def test_resume_skips_finished_runs(tmp_path, cluster, knee_fmu):
    spec = write_sweep(tmp_path, knee_fmu)
    out = tmp_path / "out"
    first = run_sweep(spec, out, scheduler=cluster.scheduler_address)
    assert first.ok == 6 and first.skipped == 0
    before = (out / "runs.csv").read_bytes()
    stamps = {
        p.parent.name: (p.stat().st_mtime_ns, json.loads(p.read_text())["sweep"]["finished_at"])
        for p in (out / "runs").glob("*/summary.json")
    }
    # an interruption: two runs never finished, one was killed while running
    shutil.rmtree(out / "runs" / "0001-0")
    shutil.rmtree(out / "runs" / "0002-1")
    (out / "runs" / "0000-1" / "summary.json").unlink()
    (out / "runs" / ".0002-1.tmp-999-deadbeef").mkdir()
    second = run_sweep(spec, out, scheduler=cluster.scheduler_address)
    assert (second.ok, second.skipped, second.pending) == (6, 3, 0)
    redone = {"0001-0", "0002-1", "0000-1"}
    for p in (out / "runs").glob("*/summary.json"):
        now = (p.stat().st_mtime_ns, json.loads(p.read_text())["sweep"]["finished_at"])
        assert (now != stamps[p.parent.name]) == (p.parent.name in redone)
    assert not list((out / "runs").glob(".*"))
    assert (out / "runs.csv").read_bytes() == before
    # nothing left to do: no cluster needed, nothing rerun
    third = run_sweep(spec, out, scheduler="tcp://127.0.0.1:1")
    assert (third.skipped, third.ok) == (6, 6)


def test_failing_runs_are_recorded_and_the_sweep_goes_on(tmp_path, cluster, knee_fmu, capsys):
    body = """
[sweep]
name = "failures"
base = "knee.toml"
set = { "knee.phi0" = 2.4, "knee.k_stop" = 100000.0 }   # start inside the stiff flexion stop

[[parameters]]
name = "knee.J"
values = [0.1682, -1.0, 0.0001, 0.2]   # -1: below the FMU's minimum; 1e-4: RK4 diverges
"""
    spec = write_sweep(tmp_path, knee_fmu, body=body)
    out = tmp_path / "out"
    parser = argparse.ArgumentParser()
    register_sweep(parser.add_subparsers())
    args = parser.parse_args(
        ["sweep", str(spec), "--out", str(out), "--scheduler", cluster.scheduler_address, "--quiet"]
    )
    assert args.func(args) == 0
    assert "4 runs, 2 ok, 2 failed, 0 not finished" in capsys.readouterr().out
    rows = {r["knee.J"]: r for r in read_rows(out / "runs.csv")}
    assert rows["0.1682"]["status"] == rows["0.2"]["status"] == "ok"
    assert rows["-1.0"]["status"] == "failed"
    assert "below the declared minimum" in rows["-1.0"]["reason"]
    assert rows["0.0001"]["status"] == "failed" and "knee" in rows["0.0001"]["reason"]
    assert rows["-1.0"]["final_deg"] == rows["-1.0"]["criteria_passed"] == ""
    for row in rows.values():
        summary = json.loads((out / "runs" / row["run_id"] / "summary.json").read_text())
        assert summary["status"] == row["status"]
    # the diverging run kept its results up to the failure
    diverged = read_results(out / "runs" / rows["0.0001"]["run_id"] / "results.csv")
    assert 1 < len(diverged["time"]) < 101
    # failed runs are finished runs: a second start redoes nothing
    assert run_sweep(spec, out, scheduler=cluster.scheduler_address).skipped == 4


def test_process_isolation_gives_the_same_results(tmp_path, cluster, knee_fmu):
    worker = write_sweep(tmp_path / "w", knee_fmu, samples=1)
    process = write_sweep(tmp_path / "p", knee_fmu, samples=1, extra='isolation = "process"')
    a = run_sweep(worker, tmp_path / "w" / "out", scheduler=cluster.scheduler_address)
    b = run_sweep(process, tmp_path / "p" / "out", scheduler=cluster.scheduler_address)
    assert a.ok == b.ok == 2
    assert (a.out / "runs.csv").read_bytes() == (b.out / "runs.csv").read_bytes()


def test_sweep_figure_has_readable_names_units_and_y_labels(tmp_path, monkeypatch):
    """Histograms titled by the sweep file's labels (with units), y axes labelled."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from kneecosim.orchestration.sweep.figure import plot_sweep

    drawn = []
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: drawn.append(self))
    header = ["run_id", "sample", "status", "reason", "settling_time", "peak_torque_Nm"]
    rows = []
    for i in range(4):
        folder = tmp_path / f"{i:04d}"
        folder.mkdir()
        (folder / "results.csv").write_text(f"time,knee.phi\n0.0,1.5\n1.0,{1.0 + 0.1 * i}\n")
        rows.append([f"{i:04d}", str(i), "ok", "", repr(0.5 + i), repr(10.0 + i)])
    labels = {"settling_time": "settling time after the step (s)"}
    with pytest.raises(FileNotFoundError):  # savefig is captured: no file to rename
        plot_sweep(
            tmp_path / "sweep.png", tmp_path, header, rows, [""] * 4, signal="knee.phi",
            scale=57.3, ylabel="knee angle (deg)", reference=None, percentiles=(5.0, 95.0),
            metrics=["settling_time", "peak_torque_Nm"], title="t", metric_labels=labels,
            signal_label="knee angle",
        )  # fmt: skip
    (fig,) = drawn
    envelope, *hists = fig.axes
    assert envelope.get_ylabel() == "knee angle (deg)" and "knee angle" in envelope.get_title()
    assert hists[0].get_title() == "settling time after the step (s)"
    assert hists[1].get_title() == "peak torque Nm"  # no label given: the name, readable
    assert all(h.get_ylabel() == "runs" and h.get_xlabel() for h in hists)


def test_the_shipped_sweep_labels_every_metric_it_draws():
    spec = load_sweep(ROOT / "sweeps" / "fes_patients.toml")
    assert spec.figure.metrics and set(spec.figure.metrics) == set(spec.figure.labels)
    assert all("(" in label and label.endswith(")") for label in spec.figure.labels.values())


def test_figure_labels_of_unknown_metrics_exit_2_before_any_run(tmp_path, knee_fmu):
    body = SWEEP.format(samples=2, seed=1, extra="") + '\n[figure]\nlabels = { nope = "x (s)" }\n'
    spec = write_sweep(tmp_path, knee_fmu, body=body)
    with pytest.raises(ScenarioError, match="figure.labels: no metric nope"):
        run_sweep(spec, tmp_path / "out")
    assert not (tmp_path / "out" / "runs.csv").exists()


# -- a base scenario with [[cases]] --------------------------------------------------------------
CASES = """
[[cases]]
name = "stiff"
set = { "knee.K" = 2.0 }

[[cases]]
name = "loose"
set = { "knee.K" = 0.0 }

[[criteria]]
metric = "final_deg"
min = 1000.0
label = "stiff only: cannot pass"
cases = ["stiff"]
"""


def cases_sweep(folder: Path, fmu: str, sweep_extra: str = "", varied: str = "knee.B") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "knee.toml").write_text(SCENARIO.format(fmu=fmu) + CASES)
    path = folder / "cases.toml"
    path.write_text(
        f'[sweep]\nbase = "knee.toml"\nsamples = 2\nseed = 5\n{sweep_extra}\n'
        f'[[parameters]]\nname = "{varied}"\nnormal = {{ relative_sd = 0.1 }}\n'
    )
    return path


def test_a_sweep_runs_every_case_of_its_base_with_the_cases_own_set_and_criteria(
    tmp_path, knee_fmu
):
    out = tmp_path / "out"
    report = run_sweep(cases_sweep(tmp_path, knee_fmu), out, workers=0, figure=False)
    assert (report.runs, report.ok) == (4, 4)
    rows = read_rows(out / "runs.csv")
    assert [(r["run_id"], r["case"]) for r in rows] == [
        ("0000-0", "stiff"),
        ("0000-1", "loose"),
        ("0001-0", "stiff"),
        ("0001-1", "loose"),
    ]
    assert rows[0]["knee.B"] == rows[1]["knee.B"]  # both cases on the same draw
    # the case's own set reached the FMU: the stiff knee ends elsewhere than the loose one
    assert rows[0]["final_deg"] != rows[1]["final_deg"]
    # the criterion naming "stiff" applies to stiff runs only (it cannot pass)
    assert rows[0]["criteria_passed"] == rows[2]["criteria_passed"] == "false"
    labels = {
        r["case"]: [
            c["label"]
            for c in json.loads((out / "runs" / r["run_id"] / "summary.json").read_text())[
                "criteria"
            ]
        ]
        for r in rows[:2]
    }
    assert labels == {"stiff": ["final_deg", "stiff only: cannot pass"], "loose": ["final_deg"]}


def test_a_sweep_runs_the_cases_it_names(tmp_path, knee_fmu):
    spec = cases_sweep(tmp_path, knee_fmu, 'cases = ["loose"]')
    report = run_sweep(spec, tmp_path / "out", workers=0, figure=False)
    rows = read_rows(tmp_path / "out" / "runs.csv")
    assert report.ok == 2 and [r["case"] for r in rows] == ["loose", "loose"]


@pytest.mark.parametrize(
    "extra, varied, message",
    [
        ('cases = ["lose"]', "knee.B", "sweep.cases: no case 'lose'"),
        ("", "knee.K", "case 'stiff' of .* sets knee.K, which the sweep also varies"),
        ('set = { "knee.K" = 1.0 }', "knee.B", "sets knee.K, which the sweep also varies or sets"),
    ],
)
def test_sweep_cases_that_cannot_be_run_exit_2_before_any_run(
    tmp_path, knee_fmu, extra, varied, message
):
    spec = cases_sweep(tmp_path, knee_fmu, extra, varied)
    argv = ["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "0"]
    from kneecosim.cli import main

    assert main(argv) == 2
    with pytest.raises(ScenarioError, match=message):
        run_sweep(spec, tmp_path / "out2", workers=0)
    assert not (tmp_path / "out2" / "runs.csv").exists()


def test_a_dask_sweep_leaves_nothing_in_the_temp_folder(tmp_path, knee_fmu):
    import os
    import subprocess
    import sys

    spec = write_sweep(tmp_path, knee_fmu, samples=1)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "kneecosim.cli", "sweep", str(spec), "--out", str(tmp_path / "o")]
        + ["--workers", "1"],
        env={**os.environ, "TMPDIR": str(tmp)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in tmp.iterdir()) == []
