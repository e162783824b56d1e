"""Paced runs against the wall clock, side by side; writes bench/results/realtime_pacing.md.

    python bench/realtime_pacing.py [--stop-time 5] [--aan-stop-time 49] [--sched-fifo]

1. The machine's floor: a bare C loop (clock_nanosleep TIMER_ABSTIME, 1 kHz, ``--stop-time``
   s) records how late each wake-up is: the least lateness any paced master can have here.
2. ``kneecosim run fes_step --native --case mpc --realtime --stop-time S`` as a user runs it:
   wall time of the paced stepping (summary.json's realtime) and of the whole command, lateness
   p50 / p99 / max of each base step, deadline misses, overruns.
3. The same system in both masters from one SSP (fes_step, native twins, Jacobi, 1 kHz):
   kneecosim ``run SSP --realtime`` and libcosim's real-time mode (libcosimpy:
   real_time_simulation_enabled, real_time_factor_target 1) stepped with simulate_until in
   0.1 s chunks; libcosim exposes no per-step lateness, so its figure is how late each chunk
   end returns.
4. ``kneecosim run aan_assist --case realistic --realtime`` with the Python FMUs: the same
   figures, the mean wall time per step of each block and its overruns: the limiting block is
   the one with the largest mean step.
5. Loopback through LSL: ``kneecosim stream 5Nsen`` and ``kneecosim run aan_live --native
   --realtime`` against it, a listener on the command stream: latency from each EMG sample's
   stamp to the published command's (p50 / p99 / max), the inlet's holds and skips.

The machine is shared: the load average (``os.getloadavg``) is printed before and after each
part, beside its figures.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
KNEECOSIM = [sys.executable, "-m", "kneecosim.cli"]
FLOOR_C = r"""
#define _POSIX_C_SOURCE 200112L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static int64_t now(void) {
    struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}
int main(int argc, char **argv) {
    long n = atol(argv[1]);
    int64_t t0 = now();
    for (long k = 0; k < n; ++k) {
        int64_t r = t0 + k * 1000000;
        struct timespec ts = {r / 1000000000, r % 1000000000};
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
        printf("%.3f\n", 1e-3 * (double)(now() - r));
    }
    return 0;
}
"""


def load() -> str:
    a, b, c = os.getloadavg()
    return f"load {a:.2f} {b:.2f} {c:.2f}"


def stats(late_us: np.ndarray) -> str:
    p50, p99, top = np.percentile(late_us, [50, 99, 100])
    return f"lateness p50 {p50:.1f} us, p99 {p99:.1f} us, max {top:.1f} us"


def floor(tmp: Path, seconds: float) -> str:
    src, exe = tmp / "floor.c", tmp / "floor"
    src.write_text(FLOOR_C)
    subprocess.run(["cc", "-O2", "-o", str(exe), str(src)], check=True)
    out = subprocess.run([str(exe), str(round(seconds * 1000))], capture_output=True, text=True)
    late = np.array([float(v) for v in out.stdout.split()])
    return f"bare C loop, {len(late)} wake-ups at 1 kHz: {stats(late)}"


def kneecosim_run(args: list[str], out: Path) -> tuple[dict, float]:
    t0 = time.perf_counter()
    subprocess.run([*KNEECOSIM, "run", *args, "--quiet", "--out", str(out)], check=True,
                   capture_output=True)  # fmt: skip
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    return summary.get("cases", [summary])[0], wall


def paced_line(case: dict, stop: float) -> str:
    rt = case["realtime"]
    late = rt["lateness_us"]
    error = 100 * (rt["wall_time"] - stop) / stop
    over = ", ".join(f"{k} {v}" for k, v in rt["overruns"].items()) or "none"
    return (
        f"paced stepping {rt['wall_time']:.4f} s for {rt['sim_time']:.3f} s simulated "
        f"({error:+.2f} %); lateness p50 {late['p50']} us, p99 {late['p99']} us, max "
        f"{late['max']} us; {rt['deadline_misses']} of {rt['steps']} deadlines missed "
        f"({100 * rt['deadline_miss_fraction']:.3f} %); overruns: {over}; SCHED_FIFO "
        f"{rt['sched_fifo']}, mlockall {rt['memory_lock']}; stepping {case['stepping']['loop']}"
    )


def libcosim_paced(ssp: Path, stop: float) -> str:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp), step_size=1_000_000)
    execution.real_time_simulation_enabled(True)
    execution.real_time_factor_target(1.0)
    chunks = round(stop / 0.1)
    late, t0 = [], time.perf_counter()
    for i in range(1, chunks + 1):
        execution.simulate_until(i * 100_000_000)
        late.append((time.perf_counter() - t0 - i * 0.1) * 1e6)
    wall = time.perf_counter() - t0
    late_us = np.array(late)
    return (
        f"libcosim real-time mode: {wall:.4f} s for {stop:.3f} s simulated "
        f"({100 * (wall - stop) / stop:+.2f} %); chunk ends ({chunks} of 0.1 s): {stats(late_us)} "
        "(per-step lateness: not exposed)"
    )


def loopback(tmp: Path, stop: float, fifo: list[str]) -> str:
    import threading

    from kneecosim.fmus.lsl_link import find_stream, pylsl

    emg, command = f"bench-emg-{os.getpid()}", f"bench-command-{os.getpid()}"
    replay = subprocess.Popen([*KNEECOSIM, "stream", "5Nsen", "--name", emg, "--duration",
                               str(stop + 1)], stderr=subprocess.DEVNULL)  # fmt: skip
    got: list[tuple[list[float], float]] = []

    def listen() -> None:
        lsl = pylsl()
        inlet = lsl.StreamInlet(find_stream(command, 60.0), recover=False)
        inlet.open_stream(30.0)
        while True:
            try:
                values, stamp = inlet.pull_sample(1.0)
            except lsl.util.LostError:
                return
            if stamp is not None:
                got.append((values, stamp))

    thread = threading.Thread(target=listen, daemon=True)
    thread.start()
    sets = [f"emg_in.stream_name={emg}", f"command_out.stream_name={command}",
            "command_out.wait_for_consumer=30"]  # fmt: skip
    runs = ["aan_live", "--native", "--realtime", "--stop-time", str(stop), *fifo]
    case, _ = kneecosim_run([*runs, *[a for s in sets for a in ("--set", s)]], tmp / "live")
    thread.join(timeout=30)
    replay.wait(timeout=30)
    emg_time = np.array([v[3] for v, _ in got])
    stamps = np.array([t for _, t in got])
    latency_ms = 1e3 * (stamps - emg_time)[emg_time > 0]
    p50, p99, top = np.percentile(latency_ms, [50, 99, 100])
    import pandas as pd

    last = pd.read_csv(tmp / "live" / "live" / "results.csv").iloc[-1]
    return (
        f"{paced_line(case, stop)}\n- {len(got)} commands received; EMG sample -> published "
        f"command latency p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {top:.3f} ms; inlet holds "
        f"{int(last['emg_in.holds'])}, skipped {int(last['emg_in.skipped'])}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--stop-time", type=float, default=5.0)
    parser.add_argument("--aan-stop-time", type=float, default=49.0)
    parser.add_argument("--sched-fifo", action="store_true", help="ask for SCHED_FIFO too")
    args = parser.parse_args()
    fifo = ["--sched-fifo", "--lock-memory"] if args.sched_fifo else []
    stop = args.stop_time
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO,
                            capture_output=True, text=True).stdout.strip()  # fmt: skip
    lines = [
        "# Paced runs: lateness against the wall clock",
        "",
        f"`python bench/realtime_pacing.py {' '.join(sys.argv[1:])}`".replace(" `", "`"),
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, commit {commit}, "
        f"{os.cpu_count()} cores (shared machine: load averages beside each part).",
        "",
    ]

    def part(title: str, body) -> None:
        before = load()
        text = body()
        lines.extend([f"## {title}", "", f"- {text}", f"- {before} before, {load()} after", ""])
        print(f"{title}: {text} ({before})", flush=True)

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        subprocess.run([*KNEECOSIM, "build", "--native", "--quiet"], check=True,
                       capture_output=True)  # fmt: skip
        part("1. The machine's floor", lambda: floor(tmp, stop))
        fes = ["fes_step", "--native", "--case", "mpc", "--realtime", "--stop-time", str(stop)]

        def fes_step() -> str:
            case, wall = kneecosim_run([*fes, *fifo], tmp / "fes")
            return f"{paced_line(case, stop)}; whole command {wall:.2f} s"

        part("2. kneecosim run " + " ".join(fes), fes_step)
        ssp = tmp / "fes_step.ssp"
        subprocess.run([*KNEECOSIM, "export-ssp", "fes_step", "--native", "--algorithm",
                        "jacobi", "--out", str(ssp)], check=True, capture_output=True)  # fmt: skip

        def same_ssp() -> str:
            runs = ["--realtime", "--stop-time", str(stop), *fifo]
            case, _ = kneecosim_run([str(ssp), *runs], tmp / "ssp")
            return f"kneecosim: {paced_line(case, stop)}\n- {libcosim_paced(ssp, stop)}"

        part("3. One SSP (fes_step, native, Jacobi, 1 kHz) in both masters", same_ssp)

        def aan() -> str:
            aan_stop = args.aan_stop_time
            runs = ["aan_assist", "--case", "realistic", "--realtime", "--stop-time",
                    str(aan_stop), *fifo]  # fmt: skip
            case, _ = kneecosim_run(runs, tmp / "aan")
            per_step = {k: 1e6 * v / case["steps"] for k, v in case["fmu_step_wall_time"].items()}
            limit = max(per_step, key=per_step.get)
            blocks = ", ".join(f"{k} {v:.1f} us" for k, v in sorted(per_step.items(),
                               key=lambda kv: -kv[1]))  # fmt: skip
            return (
                f"{paced_line(case, aan_stop)}\n- mean wall time per base step: {blocks}; "
                f"sum {sum(per_step.values()):.1f} us of the 1000 us period; limiting block: "
                f"{limit}"
            )

        part("4. aan_assist (realistic) with the Python FMUs", aan)
        part("5. LSL loopback: aan_live --native --realtime against kneecosim stream",
             lambda: loopback(tmp, stop, fifo))  # fmt: skip
    out = REPO / "bench" / "results" / "realtime_pacing.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines))
    print(f"written: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
