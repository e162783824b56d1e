"""Speed-up of ``kneecosim sweep`` on a local Dask cluster over the same runs one after another.

    python bench/sweep_speedup.py [--base knee|fes|both] [--runs 32] [--workers 2] [--repeat 3]

For each base, one sweep of ``--runs`` runs is executed three ways into separate folders:

1. one after another in this process, no Dask (``workers = 0``: the same code per run);
2. a fresh LocalCluster of ``--workers`` processes, started and stopped by the sweep
   (what ``kneecosim sweep`` does by default; cluster start-up and worker imports included);
3. the same work sent to an already running cluster (``--scheduler``) whose workers have
   already run a few cases, like this process before 1.: start-up and first imports excluded.

Bases: ``knee`` (the KneeJoint FMU swinging freely for 30 s, written here) and ``fes``
(``scenarios/fes_step.toml``: 16 virtual patients x MPC / pole placement). The three runs.csv
must be byte-identical; the script says so. Each way is timed ``--repeat`` times, interleaved,
and the best and the median are reported (the 2 cores are shared: the best is the least
disturbed). Not part of the test suite (speed is not asserted).
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from dask.distributed import LocalCluster
from record import recorded

from kneecosim.orchestration.sweep.run import run_sweep

REPO = Path(__file__).resolve().parent.parent

KNEE_SCENARIO = """
record = ["knee.phi", "knee.dphi"]

[simulation]
name = "knee_swing"
stop_time = 30.0
step = 0.001
output_interval = 0.01

[components.knee]
fmu = "KneeJoint"
parameters = { phi0 = 0.5 }

[[metrics]]
name = "final_deg"
kind = "final_value"
signal = "knee.phi"
scale = 57.29577951308232

[[metrics]]
name = "peak_speed"
kind = "max_abs"
signal = "knee.dphi"
"""

KNEE_SWEEP = """
[sweep]
name = "bench_knee"
base = "knee_swing.toml"
samples = {runs}
seed = 1

[[parameters]]
name = "knee.B"
normal = {{ relative_sd = 0.2 }}

[[parameters]]
name = "knee.K"
normal = {{ relative_sd = 0.2 }}
"""

FES_SWEEP = """
[sweep]
name = "bench_fes"
base = "{base}"
samples = {samples}
seed = 2012
output_interval = 0.01
cases = ["mpc", "pole_placement"]

[[parameters]]
name = "knee.B"
normal = {{ relative_sd = 0.064845 }}

[[parameters]]
name = "knee.J"
normal = {{ relative_sd = 0.10 }}
"""


def write_sweep(kind: str, runs: int, folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{kind}.sweep.toml"
    if kind == "knee":
        (folder / "knee_swing.toml").write_text(KNEE_SCENARIO)
        path.write_text(KNEE_SWEEP.format(runs=runs))
    else:
        base = (REPO / "scenarios" / "fes_step.toml").as_posix()
        path.write_text(FES_SWEEP.format(base=base, samples=max(1, runs // 2)))
    return path


def timed(label: str, **kwargs) -> tuple[float, bytes]:
    """Run the sweep; print its wall time, the mean wall time of one run and the concurrency
    (sum of the runs' wall times / the sweep's: ~1 one after another, ~N if N cores were free)."""
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    report = run_sweep(figure=False, **kwargs)
    wall = time.perf_counter() - t0
    with open(report.out / "timing.csv", newline="") as f:
        per_run = [float(r["wall_time_s"]) for r in csv.DictReader(f)]
    with open(report.out / "runs.csv", newline="") as f:
        reasons = [r["reason"] for r in csv.DictReader(f) if r["status"] != "ok"]
    if reasons:
        print(f"  first failure: {reasons[0][:300]}")
    print(
        f"  {label:<44s} {wall:7.2f} s  ({report.ok} ok, {report.failed} failed; "
        f"{sum(per_run) / len(per_run):.3f} s per run, concurrency {sum(per_run) / wall:.2f}, "
        f"load before {load:.2f})"
    )
    return wall, (report.out / "runs.csv").read_bytes()


def bench(kind: str, runs: int, workers: int, repeat: int, folder: Path) -> dict[str, float]:
    """Best (and median) of ``repeat`` rounds of the three ways; each round in fresh folders."""
    # build the FMUs and warm this process's imports and caches with a 2-run sweep
    run_sweep(write_sweep(kind, 2, folder / "warm"), folder / "warm" / "out", workers=0)
    sweep = write_sweep(kind, runs, folder)
    print(f"{kind}: {runs} runs, best of {repeat}")
    walls: dict[str, list[float]] = {"serial": [], "local": [], "running": []}
    outputs: set[bytes] = set()
    with LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    ) as cluster:
        warm = write_sweep(kind, 2 * workers, folder / "warm-cluster")
        run_sweep(warm, warm.parent / "out", scheduler=cluster.scheduler_address, figure=False)
        for r in range(repeat):
            for way, label, kwargs in [
                ("serial", "one after another (no Dask)", {"workers": 0}),
                ("local", f"new LocalCluster, {workers} workers", {"workers": workers}),
                (
                    "running",
                    f"running cluster, {workers} workers",
                    {"scheduler": cluster.scheduler_address},
                ),
            ]:
                wall, text = timed(label, sweep_file=sweep, out=folder / f"{way}{r}", **kwargs)
                walls[way].append(wall)
                outputs.add(text)
    best = {way: min(w) for way, w in walls.items()}
    median = {way: statistics.median(w) for way, w in walls.items()}
    print(f"  runs.csv identical in all {3 * repeat} sweeps: {len(outputs) == 1}")
    for name, t in (("best", best), ("median", median)):
        print(
            f"  {name:>6s}: one after another {t['serial']:.2f} s, new LocalCluster "
            f"{t['local']:.2f} s, running cluster {t['running']:.2f} s -> speed-up "
            f"{t['serial'] / t['local']:.2f}x with cluster start-up, "
            f"{t['serial'] / t['running']:.2f}x on a running cluster"
        )
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", choices=("knee", "fes", "both"), default="both")
    parser.add_argument("--runs", type=int, default=32)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    kinds = ["knee", "fes"] if args.base == "both" else [args.base]
    with tempfile.TemporaryDirectory(prefix="kneecosim_sweep_bench_") as tmp:
        for kind in kinds:
            bench(kind, args.runs, args.workers, args.repeat, Path(tmp) / kind)


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
