"""Live signals through a real Lab Streaming Layer loopback: ``kneecosim stream`` replays the
shipped UCI excerpt, ``aan_live`` runs paced against it, a listener reads its command stream.

Each test names its streams uniquely (engineers and CI may run the suite side by side on one
machine: LSL streams are visible machine-wide) and checks that none is left when it ends.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import uuid
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from kneecosim.cli import main
from kneecosim.fmus.emg_torque_estimator import MUSCLE_PARAMETERS, muscle_params_from_vars
from kneecosim.fmus.lsl_link import find_stream, pylsl
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.models.emg_estimator import UCI_CHANNEL_MAP, EmgTorqueEstimator
from kneecosim.models.geometry import MUSCLE_NAMES, SEATED
from kneecosim.models.parameters import AAN_LITERATURE
from kneecosim.models.uci_emg import read_uci, shipped_recordings

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")
STREAM = [sys.executable, "-m", "kneecosim.cli"]


def unique(tag: str) -> str:
    return f"kneecosim-test-{tag}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def replay(name: str, duration: float) -> subprocess.Popen:
    """``kneecosim stream 5Nsen`` in its own process (it starts when the run's inlet opens)."""
    cmd = [*STREAM, "stream", "5Nsen", "--name", name, "--duration", str(duration)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stopped(proc: subprocess.Popen) -> str:
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return err


def assert_gone(name: str) -> None:
    with pytest.raises(LookupError):
        find_stream(name, 0.5)


class Listener(threading.Thread):
    """Every sample of a stream (channels and LSL time stamps) until it is lost."""

    def __init__(self, name: str) -> None:
        super().__init__(daemon=True)
        self.name_, self.samples, self.stamps = name, [], []
        self.ready = threading.Event()

    def run(self) -> None:
        lsl = pylsl()
        inlet = lsl.StreamInlet(find_stream(self.name_, 60.0), recover=False)
        inlet.open_stream(30.0)
        self.ready.set()
        while True:
            try:
                values, stamp = inlet.pull_sample(1.0)
            except lsl.util.LostError:
                return
            if stamp is not None:
                self.samples.append(values)
                self.stamps.append(stamp)


def live_run(tmp_path: Path, emg: str, command: str, stop: float, *extra: str) -> int:
    names = ["--set", f"emg_in.stream_name={emg}", "--set", f"command_out.stream_name={command}"]
    return main(["run", "aan_live", "--native", "--realtime", "--stop-time", str(stop),
                 "--quiet", "--out", str(tmp_path / "out"), *names, *extra])  # fmt: skip


@pytest.mark.slow
def test_loopback_delivers_every_sample_in_order_and_estimates_as_offline(tmp_path, capsys):
    emg, command = unique("emg"), unique("command")
    stream = replay(emg, 5.0)
    listener = Listener(command)
    listener.start()
    # no sample dropped however late the run starts stepping (the machine may be loaded)
    wait = ["--set", "command_out.wait_for_consumer=30", "--set", "emg_in.max_backlog=60"]
    code = live_run(tmp_path, emg, command, 4.0, *wait)
    listener.join(timeout=30)
    err = stopped(stream)
    assert code == 0, capsys.readouterr().err
    assert "sent 5000 samples" in err
    data = pd.read_csv(tmp_path / "out" / "live" / "results.csv")
    summary = json.loads((tmp_path / "out" / "live" / "summary.json").read_text())
    rec = read_uci(shipped_recordings()["5Nsen"])

    # in order, none lost: each row's values are the recording's sample number
    # (samples used) - 1 + (those skipped at the first step, that came during initialisation)
    used = data["emg_in.samples"].to_numpy().astype(int)
    first = int(data["emg_in.skipped"].iloc[-1])
    assert (data["emg_in.skipped"].iloc[1:] == first).all() and np.all(np.diff(used) >= 0)
    assert np.all(np.diff(used) <= 1) and used[-1] > 3000
    rows = used > 0
    index = first + used[rows] - 1
    live = data.loc[rows, [f"emg_in.value_{k}" for k in range(1, 5)]].to_numpy()
    assert np.array_equal(live, rec.emg[index])
    assert np.all(np.diff(data.loc[rows, "emg_in.sample_time"].to_numpy()) >= 0)

    # the estimator's torque against the offline estimate on the same samples (first use of
    # each, with the knee state the live estimator read at that step)
    est = load_scenario_parameters("estimator")
    assert est["muscle_set"] == "literature" and est["channel_map"] == "0,2,2,2,3,3,1,1"
    names = [f"{n}_{m}" for n in MUSCLE_PARAMETERS for m in MUSCLE_NAMES]
    overrides = {name: est.get(name, 0.0) for name in names}
    muscles = muscle_params_from_vars(SimpleNamespace(**overrides), AAN_LITERATURE)
    offline = EmgTorqueEstimator(
        muscles, SEATED, UCI_CHANNEL_MAP,
        mvc=[est[f"mvc_{k}"] for k in range(1, 5)], rest=[est[f"rest_{k}"] for k in range(1, 5)],
    )  # fmt: skip
    new = np.flatnonzero(np.diff(used, prepend=0) == 1)
    phi, dphi = data["encoder.phi_measured"].to_numpy(), data["encoder.dphi_measured"].to_numpy()
    tau = [offline.update(0.001, rec.emg[first + used[i] - 1], phi[i], dphi[i])[0] for i in new]
    r = np.corrcoef(tau, data["estimator.tau_h"].to_numpy()[new])[0, 1]
    assert r >= 0.99, r

    # the command stream: one sample per step, in order; latency from the EMG sample's stamp
    samples = np.array(listener.samples)
    # one sample per step, in order (the last ones may still be in flight when the run ends and
    # its outlet closes)
    n = len(samples)
    assert 0.9 * summary["steps"] <= n <= summary["steps"]
    assert np.allclose(samples[:, 0], np.arange(n) * 0.001, rtol=0, atol=1e-12)
    has_emg = samples[:, 3] > 0
    latency = np.array(listener.stamps)[has_emg] - samples[has_emg, 3]
    p99 = float(np.percentile(latency, 99))
    print(f"stream sample -> published command latency: p50 {np.median(latency) * 1e3:.3f} ms, "
          f"p99 {p99 * 1e3:.3f} ms, holds {int(data['emg_in.holds'].iloc[-1])}, "
          f"lateness p99 {summary['realtime']['lateness_us']['p99']} us")  # fmt: skip
    assert 0 <= latency.min() and np.isfinite(p99)
    assert_gone(emg)
    assert_gone(command)


def load_scenario_parameters(instance: str) -> dict:
    from kneecosim.app.options import load_any

    return dict(load_any("aan_live").components[instance].parameters)


def test_a_stream_that_never_appears_is_bad_input_after_a_bounded_wait(tmp_path, capsys):
    emg = unique("absent")
    code = live_run(tmp_path, emg, unique("cmd"), 1.0, "--set", "emg_in.connect_timeout=0.5")
    err = capsys.readouterr().err
    assert code == 2
    assert f"instance 'emg_in': LSL stream '{emg}' not found within 0.5 s" in err


@pytest.mark.slow
def test_a_stream_that_stops_mid_run_fails_with_whole_rows_and_says_when(tmp_path, capsys):
    emg, command = unique("short"), unique("cmd")
    stream = replay(emg, 0.5)
    code = live_run(tmp_path, emg, command, 3.0)
    err = stopped(stream)
    assert code == 1 and "sent 500 samples" in err
    summary = json.loads((tmp_path / "out" / "live" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["failed_instance"] == "emg_in"
    assert f"LSL stream '{emg}' was lost (its outlet closed) after sample" in summary["message"]
    text = (tmp_path / "out" / "live" / "results.csv").read_text()
    assert text.endswith("\n")
    data = pd.read_csv(tmp_path / "out" / "live" / "results.csv")
    assert len(data) > 100 and not data.isna().any().any()
    assert data["time"].iloc[-1] == pytest.approx(summary["failed_time"], abs=2e-3)
    assert data["emg_in.samples"].iloc[-1] + data["emg_in.skipped"].iloc[-1] == 500
    assert_gone(emg)
    assert_gone(command)
