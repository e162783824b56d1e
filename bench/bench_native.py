"""Benchmark of the native C twins, printed side by side; not part of the test suite.

    python bench/bench_native.py [--cycles 100] [--repeat 3]

1. Every native FMU in a C host with an EMPTY environment (no Python anywhere): ``--cycles``
   whole load - instantiate - step 0.2 s - free - exit cycles, each a new process; and
   ``ldd`` of its binary (libpython must not appear).
2. Whole scenarios, the Python FMUs against ``--native`` (every block with a twin swapped),
   through the same master (its default stepping: a run whose FMUs are all native steps in the
   compiled kernel, part 4): CPU time of the run, real-time factor, and the largest
   |delta knee.phi| between the two runs. Best of ``--repeat``.
3. The MPC's solve time, FesController (DAQP through Python) against FesControllerC (DAQP in
   C), each as the FMU reports it (measure_solve_time) over the same 2000 control periods.
4. Stepping ``--native``: the master's Python loop against the compiled stepping kernel
   (orchestration/master/step_kernel.py), side by side: CPU time of ``System.run``
   (initialisation and
   stepping, rows kept in memory; loading the FMUs is not in it) and of the whole run
   (``run_single``: loading, stepping, metrics), the real-time factor of the stepping, the wall
   time spent inside the FMUs' doStep, and whether the rows are identical. Best of ``--repeat``.
   ``--stepping-only`` runs this part alone.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import fmpy
import numpy as np
from record import recorded

from kneecosim.app.native import native_names, native_scenario
from kneecosim.fmus.build import PACKAGE_ROOT, build_fmu
from kneecosim.fmus.host_check import run_in_c_host
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import load_scenario

SCENARIOS = ("fes_step", "fes_disturbance", "aan_assist", "aan_resist")


def host_cycles(fmu: Path, cycles: int, build_dir: Path) -> tuple[int, str]:
    """(successful cycles, ldd verdict) of one native FMU in the C host with env -i."""
    md = fmpy.read_model_description(str(fmu))
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    step = float(md.defaultExperiment.stepSize)  # a sampled controller runs at its period
    n_rows = round(0.2 / step) + 1
    ok = 0
    for _ in range(cycles):
        result = run_in_c_host(fmu, 0.2, step, {}, outputs[:2], {}, build_dir)
        ok += result.returncode == 0 and len(result.stdout.split()) == n_rows
    with tempfile.TemporaryDirectory() as tmp, zipfile.ZipFile(fmu) as zf:
        binary = next(n for n in zf.namelist() if n.startswith("binaries/"))
        zf.extract(binary, tmp)
        if shutil.which("ldd") is None:
            return ok, "ldd not installed"
        linked = subprocess.run(["ldd", os.path.join(tmp, binary)], capture_output=True, text=True)
    libs = [line.split()[0] for line in linked.stdout.splitlines() if line.strip()]
    verdict = "libpython LINKED" if any("python" in lib for lib in libs) else "no libpython"
    return ok, f"{verdict} ({', '.join(libs)})"


def scenario_times(name: str, build_dir: Path, repeat: int) -> dict[str, float]:
    scenario = load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml")
    native, _ = native_scenario(scenario)

    def resolve(fmu: str) -> Path:
        return build_fmu(fmu, build_dir)

    best: dict[str, float] = {}
    phis: dict[str, np.ndarray] = {}
    for label, sc in (("python", scenario), ("native", native)):
        run_single(sc, None, resolve)  # warm: FMUs built, caches filled
        for _ in range(repeat):
            t0 = time.process_time()
            summary, data = run_single(sc, None, resolve)
            cpu = time.process_time() - t0
            if summary["status"] != "ok":
                raise RuntimeError(f"{name} {label}: {summary.get('message')}")
            best[label] = min(best.get(label, float("inf")), cpu)
            phis[label] = data["knee.phi"]
    simulated = scenario.stop_time - scenario.start_time
    return {
        "simulated": simulated,
        "python": best["python"],
        "native": best["native"],
        "dphi": float(np.max(np.abs(phis["python"] - phis["native"]))),
    }


def mpc_solve_times(fmu: Path, n: int = 2000) -> np.ndarray:
    """solve_time of n MPC steps: a knee swinging around a set point that steps every 0.5 s."""
    from kneecosim.orchestration.master.fmi import FmuFile, Slave

    f = FmuFile(fmu)
    slave = Slave(f, "controller")
    v = f.variables
    times = []
    try:
        slave.set_value(v["measure_solve_time"], True)
        slave.setup(0.0, n * 0.01 + 1.0)
        slave.exit_initialization()
        for k in range(n):
            t = k * 0.01
            phi = 1.1 + 0.35 * np.sin(2.0 * t)
            values = {
                "phi": phi,
                "dphi": 0.7 * np.cos(2.0 * t),
                "phi_ref": 0.8 if (k // 50) % 2 else 1.3,
                "Kc": 2000.0 + 500.0 * np.sin(t),
                "Fc": 150.0 + 40.0 * np.sin(t),
            }
            for name, value in values.items():
                slave.set_value(v[name], float(value))
            slave.do_step(t, 0.01)
            times.append(slave.get_value(v["solve_time"]))
    finally:
        slave.free()
        f.cleanup()
    return np.array(times)


def stepping_times(name: str, build_dir: Path, repeat: int) -> dict[str, dict]:
    """Per stepping ("python", "auto"): best CPU of System.run and of run_single, the FMUs'
    doStep wall time, the loop that ran (and why not the kernel), the recorded rows."""
    from kneecosim.orchestration.master.system import System
    from kneecosim.orchestration.outputs.recorder import Recorder

    scenario, _ = native_scenario(load_scenario(PACKAGE_ROOT / "scenarios" / f"{name}.toml"))

    def resolve(fmu: str) -> Path:
        return build_fmu(fmu, build_dir)

    out: dict[str, dict] = {}
    for stepping in ("python", "auto"):  # auto: the kernel, unless it says why it cannot
        best = {"run": math.inf, "whole": math.inf, "in_fmus": math.inf}
        run_single(scenario, None, resolve, stepping=stepping)  # warm: built, caches filled
        for _ in range(repeat):
            system = System(scenario, resolve, stepping=stepping)
            recorder = Recorder(None, system.recorded_names)
            try:
                t0 = time.process_time()
                result = system.run(recorder)
                cpu = time.process_time() - t0
            finally:
                system.free()
            if result.status != "ok":
                raise RuntimeError(f"{name} {stepping}: {result.message}")
            best["run"] = min(best["run"], cpu)
            best["in_fmus"] = min(best["in_fmus"], sum(result.step_wall_time.values()))
            t0 = time.process_time()
            run_single(scenario, None, resolve, stepping=stepping)
            best["whole"] = min(best["whole"], time.process_time() - t0)
        out[stepping] = {
            **best,
            "loop": system.stepping,
            "rows": np.column_stack(list(recorder.arrays().values())),
        }
    out["simulated"] = scenario.stop_time - scenario.start_time
    return out


def print_stepping(repeat: int, build_dir: Path) -> None:
    load = os.getloadavg()
    print(
        f"\n4. Stepping --native: Python loop vs compiled kernel, CPU time (best of {repeat}); "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores"
    )
    print(
        f"   {'scenario':16s} {'loop':9s} {'System.run s':>12s} {'x real time':>11s} "
        f"{'whole run s':>11s} {'in doStep s':>11s}  rows"
    )
    for name in SCENARIOS:
        r = stepping_times(name, build_dir, repeat)
        same = np.array_equal(r["python"]["rows"], r["auto"]["rows"], equal_nan=True)
        for stepping in ("python", "auto"):
            x = r[stepping]
            ran = x["loop"]["loop"]
            note = "" if stepping == "python" or ran == "compiled" else f" ({x['loop']['reason']})"
            print(
                f"   {name:16s} {ran:9s} {x['run']:12.4f} {r['simulated'] / x['run']:11.1f} "
                f"{x['whole']:11.4f} {x['in_fmus']:11.4f}  "
                f"{'identical' if same else 'DIFFER'}{note}"
            )
        print(f"   {'':16s} {'speed-up':9s} {r['python']['run'] / r['auto']['run']:12.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=100)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--build-dir", type=Path, default=PACKAGE_ROOT / "build" / "fmus")
    parser.add_argument(
        "--stepping-only", action="store_true", help="only part 4 (Python loop vs kernel)"
    )
    args = parser.parse_args()
    if args.stepping_only:
        print_stepping(args.repeat, args.build_dir)
        return

    print(f"1. C host, empty environment, {args.cycles} load-step-free-exit cycles each")
    for name in native_names():
        fmu = build_fmu(name, args.build_dir)
        ok, ldd = host_cycles(fmu, args.cycles, args.build_dir)
        size = fmu.stat().st_size / 1024
        print(f"   {name:22s} {ok:4d}/{args.cycles}  {size:6.1f} KiB  {ldd}")

    print(f"\n2. Scenarios through the master, CPU time (best of {args.repeat})")
    print(
        f"   {'scenario':16s} {'sim s':>6s} {'python s':>9s} {'native s':>9s} "
        f"{'speed-up':>8s} {'native x real time':>18s} {'max |dphi| rad':>15s}"
    )
    for name in SCENARIOS:
        r = scenario_times(name, args.build_dir, args.repeat)
        print(
            f"   {name:16s} {r['simulated']:6.1f} {r['python']:9.3f} {r['native']:9.3f} "
            f"{r['python'] / r['native']:8.2f} {r['simulated'] / r['native']:18.1f} "
            f"{r['dphi']:15.3g}"
        )

    print("\n3. MPC solve time per control period (the FMU's solve_time), 2000 periods")
    for name in ("FesController", "FesControllerC"):
        times = mpc_solve_times(build_fmu(name, args.build_dir)) * 1e6
        print(
            f"   {name:16s} median {np.median(times):8.1f} us   p99 "
            f"{np.percentile(times, 99):8.1f} us   max {times.max():8.1f} us"
        )
    print_stepping(args.repeat, args.build_dir)


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
