"""Sweep throughput: fes_step runs (10 s each, results at 100 Hz) per minute per core, as the
whole ``kneecosim sweep`` command measures it, the baseline's way (Python FMUs) against this
tree's ``--native`` (native twins, instances reused in each worker), side by side in one sitting.

    python bench/bench_sweep_native.py [--baseline REV] [--python-runs 40] [--native-runs 400]
                                       [--workers 2]

Each sweep is the shipped fes_patients design (B, K, J, tau_g around the healthy subject; the
MPC and pole-placement cases) with ``samples`` = runs / 2, run by ``kneecosim sweep --workers
N`` in a new process (a LocalCluster of N workers, started and stopped by the command: cluster
start-up, imports, FMU copies and the figure included). Runs per minute per core = runs / (the
command's CPU seconds, its workers' included) x 60; also by wall time x N cores.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
from pathlib import Path

from benchlib import ROOT, environments, header, kneecosim, measure
from record import recorded

DEFAULT_BASELINE = "011a0a5"  # main before the native sweeps and instance reuse

SWEEP = """
[sweep]
name = "fes_bench"
base = "{base}"
samples = {samples}
seed = 2012
output_interval = 0.01
cases = ["mpc", "pole_placement"]

[[parameters]]
name = "knee.B"
normal = {{ relative_sd = 0.064845 }}

[[parameters]]
name = "knee.K"
normal = {{ relative_sd = 0.02266 }}

[[parameters]]
name = "knee.J"
normal = {{ relative_sd = 0.10 }}

[[parameters]]
name = "knee.tau_g"
normal = {{ relative_sd = 0.10 }}
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=DEFAULT_BASELINE)
    parser.add_argument("--python-runs", type=int, default=40)
    parser.add_argument("--native-runs", type=int, default=400)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="kneecosim-sweep-bench-") as tmp:
        tmp = Path(tmp)
        envs = environments(args.baseline, tmp)
        ways = [
            ("baseline", "Python FMUs", args.python_runs, []),
            ("this tree", "Python FMUs", args.python_runs, []),
            ("this tree", "--native (instances reused)", args.native_runs, ["--native"]),
        ]
        for tree, label, runs, extra in ways:
            env = envs[tree]
            pkg = Path(env.get("PYTHONPATH", "")) if tree == "baseline" else None
            scenarios = pkg / "kneecosim" / "data" / "scenarios" if pkg else ROOT / "scenarios"
            folder = tmp / f"{tree.replace(' ', '-')}-{len(extra)}"
            folder.mkdir()
            sweep = folder / "fes_bench.toml"
            text = SWEEP.format(base=(scenarios / "fes_step.toml").as_posix(), samples=runs // 2)
            sweep.write_text(text)
            build = tmp / f"build-{tree.replace(' ', '-')}"
            warm = folder / "warm.toml"  # builds the FMUs outside the measured command
            warm.write_text(text.replace(f"samples = {runs // 2}", "samples = 1"))
            words = ["--workers", "0", "--quiet", "--build-dir", str(build), *extra]
            measure(kneecosim("sweep", str(warm), "--out", str(folder / "warm"), *words), env)
            words = ["--workers", str(args.workers), "--quiet", "--build-dir", str(build), *extra]
            m = measure(kneecosim("sweep", str(sweep), "--out", str(folder / "out"), *words), env)
            with open(folder / "out" / "runs.csv", newline="") as f:
                ok = sum(r["status"] == "ok" for r in csv.DictReader(f))
            per_cpu = runs / m["cpu"] * 60
            per_wall = runs / (m["wall"] * args.workers) * 60
            rows.append((tree, label, runs, ok, m, per_cpu, per_wall))
    load1 = os.getloadavg()
    lines = header(
        "Sweep throughput: fes_step runs per minute per core", args.baseline, load0, load1
    )
    lines += [
        f"`kneecosim sweep` of fes_step (10 s at 1 kHz, results at 100 Hz, MPC and pole placement "
        f"cases), {args.workers} local workers, whole command. Target: >= 1000 runs per minute "
        "per core with the native twins.",
        "",
        "| tree | FMUs | runs (ok) | CPU s | wall s | runs / min / core (CPU) | "
        "runs / min / core (wall) |",
        "|---|---|---|---|---|---|---|",
    ]
    for tree, label, runs, ok, m, per_cpu, per_wall in rows:
        lines.append(
            f"| {tree} | {label} | {runs} ({ok}) | {m['cpu']:.1f} | {m['wall']:.1f} | "
            f"{per_cpu:.0f} | {per_wall:.0f} |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    return 0


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
