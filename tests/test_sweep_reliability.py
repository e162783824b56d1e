"""Reliability of ``kneecosim sweep``: schedulers, stop signals, lost workers, limits.

- a ``--scheduler`` that is not a Dask scheduler (a dashboard, a silent port, a garbage peer)
  is refused with exit 2 within the handshake timeout (KNEECOSIM_SCHEDULER_TIMEOUT, here 2 s);
- a run that segfaults its worker (isolation = "worker") fails alone: the runs that shared its
  worker are retried, each in a process of its own, and finish; Dask's log stays off stderr;
- ``--workers 1000`` is capped at the core count with one warning;
- SIGTERM mid-sweep stops it as Ctrl-C does: runs.csv written, no temporary folder left.
"""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
from test_crash_guard import crash_fmu  # noqa: F401 - the fixture: a C FMU that can segfault
from test_faults import CLI
from waiting import rows_written, wait_for

from kneecosim.orchestration.sweep.cluster import worker_count

BASE = """
record = ["good.y", "bad.y"]
[simulation]
name = "crashy"
stop_time = {stop}
step = {step}
output_interval = 0.01
[components.good]
fmu = "{fmu}"
[components.bad]
fmu = "{fmu}"
parameters = {{ fail_at = 0.05 }}
"""

SWEEP = """
[sweep]
name = "crashes"
base = "base.toml"

[[parameters]]
name = "bad.fail_status"
values = {values}
"""


def _sweep(folder: Path, fmu: Path, values: list[int], stop=0.1, step=0.01) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "base.toml").write_text(BASE.format(fmu=fmu, stop=stop, step=step))
    path = folder / "sweep.toml"
    path.write_text(SWEEP.format(values=values))
    return path


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "runs.csv", newline="") as f:
        return {r["run_id"]: r for r in csv.DictReader(f)}


def serve_fake_scheduler(behaviour: str) -> tuple[str, threading.Event]:
    """A TCP server on a free port: "garbage" answers like an HTTP server, "silent" never."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    server.settimeout(0.2)
    stop = threading.Event()

    def loop() -> None:
        conns = []
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            conns.append(conn)
            if behaviour == "garbage":
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
        for conn in conns:
            conn.close()
        server.close()

    threading.Thread(target=loop, daemon=True).start()
    return f"tcp://127.0.0.1:{server.getsockname()[1]}", stop


@pytest.mark.parametrize("behaviour", ["garbage", "silent", "closed"])
def test_a_scheduler_that_is_not_dask_is_refused_quickly(crash_fmu, tmp_path, behaviour):  # noqa: F811
    if behaviour == "closed":
        probe = socket.socket()
        probe.bind(("127.0.0.1", 0))
        address, stop = f"tcp://127.0.0.1:{probe.getsockname()[1]}", threading.Event()
        probe.close()
    else:
        address, stop = serve_fake_scheduler(behaviour)
    sweep = _sweep(tmp_path, crash_fmu, [0])
    try:
        t0 = time.monotonic()
        proc = subprocess.run(
            [*CLI, "sweep", str(sweep), "--out", str(tmp_path / "o"), "--scheduler", address],
            env={**os.environ, "KNEECOSIM_SCHEDULER_TIMEOUT": "2"},
            capture_output=True,
            text=True,
            timeout=60,
        )
        took = time.monotonic() - t0
    finally:
        stop.set()
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and f"--scheduler {address}" in proc.stderr
    assert "not a Dask scheduler" in proc.stderr or "cannot connect" in proc.stderr
    assert "MemoryError" not in proc.stderr
    assert took < 30


def test_workers_are_capped_at_the_cores(capsys):
    cores = os.cpu_count() or 1
    assert worker_count(1000, 5000) == cores
    assert f"--workers 1000 is more than the {cores} cores" in capsys.readouterr().err
    assert worker_count(None, 1) == 1 and worker_count(1, 10) == 1
    assert capsys.readouterr().err == ""


def test_a_segfaulting_run_fails_alone_and_dask_stays_quiet(crash_fmu, tmp_path):  # noqa: F811
    sweep = _sweep(tmp_path, crash_fmu, [0, 5, 0, 0, 0, 0])
    out = tmp_path / "out"
    proc = subprocess.run(
        [*CLI, "sweep", str(sweep), "--out", str(out), "--workers", "1000", "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    rows = _rows(out)
    statuses = {r["bad.fail_status"]: r["status"] for r in rows.values()}
    assert statuses == {"0": "ok", "5": "failed"}, rows
    assert [r["status"] for r in rows.values()].count("ok") == 5
    crashed = next(r for r in rows.values() if r["bad.fail_status"] == "5")
    assert "signal 11" in crashed["reason"], crashed
    cores = os.cpu_count() or 1
    expected = [f"kneecosim: warning: --workers 1000 is more than the {cores} cores"] * (
        cores < 1000
    )
    lines = proc.stderr.strip().splitlines()
    assert [line[: len(expected[0])] for line in lines] == expected, proc.stderr
    assert not list((out / "runs").glob(".*"))


def sigterm_a_sweep(sweep: Path, out: Path) -> tuple[subprocess.Popen, str, str]:
    """``kneecosim sweep SWEEP --out OUT --workers 2`` sent SIGTERM once a run has written rows;
    the ended process, its stdout and its stderr."""
    proc = subprocess.Popen(
        [*CLI, "sweep", str(sweep), "--out", str(out), "--workers", "2", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    runs = out / "runs"

    def under_way() -> bool:
        return any(rows_written(run / "results.csv") > 0 for run in runs.glob(".*.tmp-*"))

    wait_for(under_way, "a run writing rows", proc)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    return proc, stdout, stderr


def test_sigterm_stops_a_sweep_as_ctrl_c_does(crash_fmu, tmp_path):  # noqa: F811
    # long runs: through the compiled stepping kernel 30 s of this one take well under 1 s
    sweep = _sweep(tmp_path, crash_fmu, [0, 0, 0, 0, 0, 0], stop=3000.0, step=0.0001)
    out = tmp_path / "out"
    proc, stdout, stderr = sigterm_a_sweep(sweep, out)
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr
    rows = _rows(out)
    assert len(rows) == 6 and "pending" in {r["status"] for r in rows.values()}
    assert not list((out / "runs").glob(".*"))  # no temporary run folder left
