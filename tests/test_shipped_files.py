"""Every shipped scenario and every shipped sweep runs as a user runs it, from the command line.

The files are run as shipped (every case, its criteria, report tables, figure), reduced only in
size: a scenario stops one second after the latest metric window opens or event fires (so every
metric still has samples), and a sweep draws one sample. A shipped file that does not run, or
whose runs fail, fails here.
"""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
import uuid

import pytest

from kneecosim.orchestration.scenario.schema import Scenario, load_scenario
from kneecosim.orchestration.sweep.schema import load_sweep
from kneecosim.resources import shipped_scenarios, shipped_sweeps

pytestmark = pytest.mark.slow


def reduced_stop_time(scenario: Scenario) -> float:
    """One second after the latest metric window start and event; at most the shipped stop."""
    times = [m.start for m in scenario.metrics if m.start is not None]
    times += [e.time for e in scenario.events]
    latest = max(times, default=scenario.start_time)
    return min(scenario.stop_time, float(math.ceil(latest)) + 1.0)


def kneecosim(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "kneecosim.cli", *argv], capture_output=True, text=True
    )


def live_inputs(scenario: Scenario) -> tuple[list[str], subprocess.Popen | None]:
    """For a scenario with LSL inlets: ``kneecosim stream`` of the UCI excerpt under a name of
    this test's own (every inlet reads it, every outlet publishes under its own), and the
    options that pace the run and name the streams; nothing for any other scenario."""
    inlets = [n for n, c in scenario.components.items() if c.fmu == "LslInlet"]
    if not inlets:
        return [], None
    stream = f"kneecosim-test-{uuid.uuid4().hex[:12]}"
    options = ["--realtime"]
    for name, comp in scenario.components.items():
        if comp.fmu in ("LslInlet", "LslOutlet"):
            suffix = "" if comp.fmu == "LslInlet" else f"-{name}"
            options += ["--set", f"{name}.stream_name={stream}{suffix}"]
    cmd = [sys.executable, "-m", "kneecosim.cli", "stream", "5Nsen", "--name", stream]
    return options, subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_runs_from_the_command_line(name, tmp_path, fmu_dir, resolve):
    path = shipped_scenarios()[name]
    scenario = load_scenario(path)
    for component in scenario.components.values():
        resolve(component.fmu)  # built once for the session, not per command
    stop = reduced_stop_time(scenario)
    out = tmp_path / name
    argv = ["run", name, "--stop-time", repr(stop), "--out", str(out), "--quiet"]
    live, replay = live_inputs(scenario)  # a live scenario runs paced against a replay
    try:
        proc = kneecosim(*argv, *live, "--build-dir", str(fmu_dir))
    finally:
        if replay is not None:
            replay.kill()
            replay.communicate()
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok"
    runs = summary.get("cases") or [summary]
    assert len(runs) == max(1, len(scenario.cases))
    for run in runs:
        assert run["status"] == "ok" and run["end_time"] == pytest.approx(stop)
        assert run["metrics"] and run["criteria"] is not None
    if scenario.plot.panels:
        assert (out / "figure.png").is_file()


@pytest.mark.parametrize("name", sorted(shipped_sweeps()))
def test_every_shipped_sweep_runs_from_the_command_line(name, tmp_path, fmu_dir):
    path = shipped_sweeps()[name]
    spec = load_sweep(path)
    stop = reduced_stop_time(load_scenario(spec.base))
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"(?m)^base = .*$", f"base = {json.dumps(str(spec.base))}", text)
    text = re.sub(r"(?m)^samples = \d+", "samples = 1", text)
    text = re.sub(r"(?m)^stop_time = .*$", "", text)
    text = text.replace("[sweep]\n", f"[sweep]\nstop_time = {stop!r}\n", 1)
    reduced = tmp_path / f"{name}.toml"
    reduced.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    argv = ["sweep", str(reduced), "--out", str(out), "--workers", "0"]
    proc = kneecosim(*argv, "--build-dir", str(fmu_dir))
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "runs.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    cases = spec.sweep.cases or [c.name for c in load_scenario(spec.base).cases] or [""]
    per_case = load_sweep(reduced).design_rows  # 1, or the points of a sensitivity design
    assert [r.get("case", "") for r in rows] == cases * per_case
    assert all(r["status"] == "ok" for r in rows), [r["reason"] for r in rows]
    assert (out / ("sweep.png" if spec.method == "random" else "sensitivity.png")).is_file()
