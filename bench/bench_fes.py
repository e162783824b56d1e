"""Benchmark of the FES chain, printed side by side (not part of the test suite).

    python bench/bench_fes.py [--repeat 3]

1. MPC solve time in the loop (median, p99), as reported by the controller FMU every 10 ms;
2. wall time and real-time factor of ``fes_step`` (10 s simulated) through the master;
3. the master's overhead: its stepping-loop time against a bare loop making exactly the same
   fmi2SetReal / fmi2DoStep / fmi2GetReal calls on the same FMUs (the FMUs' own work included);
4. co-simulation against the same models integrated in one plain Python loop
   (``kneecosim.models.fes_closed_loop``).
Each figure is the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from kneecosim.orchestration.cli import fmu_resolver
from kneecosim.orchestration.master import System
from kneecosim.orchestration.recorder import Recorder
from kneecosim.orchestration.scenario import load_scenario

REPO = Path(__file__).resolve().parent.parent


def run_master(path: Path, resolve) -> tuple[float, float, dict]:
    """(total wall s, stepping-loop wall s, recorded arrays) for one run through the master."""
    scenario = load_scenario(path)
    system = System(scenario, resolve)
    recorder = Recorder(None, system.recorded_names)
    t0 = time.perf_counter()
    result = system.run(recorder)
    total = time.perf_counter() - t0
    system.free()
    assert result.status == "ok", result.message
    return total, result.wall_time, recorder.arrays()


def run_bare(path: Path, resolve) -> float:
    """The same FMU calls as the master, in a minimal loop; returns the loop's wall time."""
    scenario = load_scenario(path)
    system = System(scenario, resolve)
    system.initialise()
    base = scenario.step
    n = round((scenario.stop_time - scenario.start_time) / base)
    plan = [(c.slave, c.inputs, c.input_sources, c.outputs, c.multiple) for c in system.order]
    t0 = time.perf_counter()
    for k in range(n):
        t = k * base
        for slave, inputs, sources, outputs, m in plan:
            if k % m:
                continue
            if inputs is not None:
                vals = inputs.values
                for i, (src, idx) in enumerate(sources):
                    vals[i] = src.outputs.values[idx]
                slave._set_real(slave._component, inputs.vrs, inputs.n, vals)
            slave._do_step(slave._component, t, m * base, 1)
            if outputs is not None:
                slave._get_real(slave._component, outputs.vrs, outputs.n, outputs.values)
    wall = time.perf_counter() - t0
    system.free()
    return wall


def run_plain() -> float:
    from kneecosim.models.fes_closed_loop import simulate_fes

    t0 = time.perf_counter()
    simulate_fes()
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    resolve = fmu_resolver()
    step = REPO / "scenarios" / "fes_step.toml"
    resolve("KneeJoint")  # build once, outside the timings

    totals, loops, bares, plains, solves = [], [], [], [], []
    for _ in range(args.repeat):
        total, loop, data = run_master(step, resolve)
        totals.append(total)
        loops.append(loop)
        bares.append(run_bare(step, resolve))
        plains.append(run_plain())
        st = data["controller.solve_time"][1::10]  # one sample per 10 ms control period
        solves.extend(float(s) for s in st if s > 0)

    simulated = 10.0
    solve_ms = np.array(solves) * 1e3
    rows = [
        ("MPC solve time, median", f"{statistics.median(solve_ms):.3f} ms", "< 0.2 ms ([FES]: 20 ms)"),
        ("MPC solve time, p99", f"{np.percentile(solve_ms, 99):.3f} ms", ""),
        ("fes_step wall time (10 s simulated)", f"{min(totals):.3f} s", "< 2 s"),
        ("fes_step real-time factor", f"{simulated / min(totals):.1f} x", ""),
        ("master loop / bare FMU calls", f"{min(loops) / min(bares):.3f}", "< 1.3"),
        ("co-simulation / plain Python loop", f"{min(totals) / min(plains):.2f}", ""),
        ("  (plain Python loop wall time)", f"{min(plains):.3f} s", ""),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':>12}  target")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>12}  {target}")


if __name__ == "__main__":
    main()
