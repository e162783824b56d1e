"""sweeps/fes_sensitivity.toml: the whole command's time on a local cluster of 2 workers, and the
same indices from an external ``dask scheduler`` with two ``dask worker`` processes.

    python bench/bench_sensitivity.py [--samples 1024] [--workers 2] [--no-external]


1. ``kneecosim sweep sweeps/fes_sensitivity.toml --samples N --workers 2`` in a new process:
   wall and CPU time (the workers' included), runs, and the indices (the 3 most influential
   parameters of each output, ST with its interval).
2. Unless ``--no-external``: a ``dask scheduler`` and two ``dask worker --nthreads 1`` processes
   started here (and ended by their pid), the same sweep into a new folder with
   ``--scheduler``; whether sensitivity.json is the same, value for value.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchlib import ROOT, header, kneecosim, measure
from record import recorded


def run(samples: int, out: Path, env: dict, extra: list[str]) -> dict:
    sweep = ROOT / "sweeps" / "fes_sensitivity.toml"
    words = [str(sweep), "--samples", str(samples), "--out", str(out), "--quiet", *extra]
    return measure(kneecosim("sweep", *words), env)


def external_cluster(tmp: Path, workers: int) -> tuple[str, list[subprocess.Popen]]:
    """A dask scheduler and ``workers`` single-threaded workers; (address, processes)."""
    address_file = tmp / "scheduler.json"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--port", "0",
             "--dashboard-address", ":0", "--scheduler-file", str(address_file)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    for _ in range(100):
        if address_file.exists():
            break
        time.sleep(0.2)
    address = json.loads(address_file.read_text())["address"]
    for _ in range(workers):
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                 "1", "--nworkers", "1", "--no-nanny", "--dashboard-address", ":0"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        )  # fmt: skip
    time.sleep(5)
    return address, procs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1024)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-external", action="store_true")
    args = parser.parse_args()
    load0 = os.getloadavg()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    with tempfile.TemporaryDirectory(prefix="kneecosim-sensitivity-") as tmp:
        tmp = Path(tmp)
        env["KNEECOSIM_BENCH_CWD"] = str(tmp)
        build = ["--build-dir", str(tmp / "build")]
        warm = tmp / "warm"
        run(1, warm, env, ["--workers", "0", *build])  # builds the twins
        local = run(args.samples, tmp / "local", env, ["--workers", str(args.workers), *build])
        result = json.loads((tmp / "local" / "sensitivity.json").read_text())
        runs = sum(1 for _ in open(tmp / "local" / "runs.csv")) - 1
        same = None
        if not args.no_external:
            address, procs = external_cluster(tmp, args.workers)
            try:
                remote = run(args.samples, tmp / "external", env, ["--scheduler", address])
            finally:
                for proc in reversed(procs):
                    proc.terminate()
                    proc.wait(timeout=30)
            other = json.loads((tmp / "external" / "sensitivity.json").read_text())
            same = other == result
    load1 = os.getloadavg()
    lines = header("fes_sensitivity: time and indices", "(none: one configuration)", load0, load1)
    lines += [
        f"`kneecosim sweep sweeps/fes_sensitivity.toml --samples {args.samples}` (native twins, "
        f"instances reused), {runs} runs. Target: <= 10 minutes at 1024 base samples on 2 cores.",
        "",
        "| where | wall s | CPU s (workers included) | runs / min (wall) |",
        "|---|---|---|---|",
        f"| LocalCluster, {args.workers} workers | {local['wall']:.1f} | {local['cpu']:.1f} | "
        f"{runs / local['wall'] * 60:.0f} |",
    ]
    if same is not None:
        lines.append(
            f"| external scheduler, {args.workers} workers | {remote['wall']:.1f} | "
            f"{remote['cpu']:.1f} (the client only) | {runs / remote['wall'] * 60:.0f} |"
        )
        lines += ["", f"sensitivity.json identical on both: **{same}**."]
    lines += [
        "",
        "Most influential parameters (total index ST ± its 95 % half-width):",
        "",
        "| output | 1st | 2nd | 3rd |",
        "|---|---|---|---|",
    ]
    for name, entry in result["outputs"].items():
        if "error" in entry:
            lines.append(f"| {name} | {entry['error']} | | |")
            continue
        top = sorted(entry["ST"], key=lambda p: -(entry["ST"][p] or 0))[:3]
        cells = [f"{p} {entry['ST'][p]:.3f} ± {entry['ST_conf'][p]:.3f}" for p in top]
        lines.append(f"| {name} | {' | '.join(cells)} |")
    text = "\n".join(lines) + "\n"
    print(text)
    return 0


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
