"""Benchmark of the FES chain, printed side by side (not part of the test suite).

    python bench/bench_fes.py [--repeat 3]

1. MPC solve time in the loop (median, p99), as reported by the controller FMU every 10 ms;
2. wall time and real-time factor of ``fes_step`` (10 s simulated) through the master;
3. the master's overhead: its run's CPU time against a bare loop making exactly the same
   fmi2SetReal / fmi2DoStep / fmi2GetReal calls on the same FMUs (the FMUs' own work included);
   CPU time, so that other load on the machine does not blur the ratio;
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

from kneecosim.app.resolve import fmu_resolver
from kneecosim.tools.measure import (
    MEASURE_SOLVE_TIME,
    master_overhead,
    mpc_solve_times,
    run_master,
)

REPO = Path(__file__).resolve().parent.parent


def run_plain() -> float:
    from kneecosim.models.fes_closed_loop import simulate_fes

    t0 = time.perf_counter()
    simulate_fes()
    return time.perf_counter() - t0


def run_aan(resolve) -> dict:
    """aan_assist (49 s at 1 kHz) through the master: wall time and each FMU's cost per step."""
    from kneecosim.orchestration.runner import run_single
    from kneecosim.orchestration.scenario import load_scenario

    summary, _ = run_single(load_scenario(REPO / "scenarios" / "aan_assist.toml"), None, resolve)
    if summary["status"] != "ok":
        raise RuntimeError(summary["message"])
    return summary


def run_plain_aan() -> float:
    from kneecosim.models.aan_closed_loop import assist_schedule, run_aan_closed_loop

    t0 = time.perf_counter()
    run_aan_closed_loop(49.0, assist_schedule())
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    resolve = fmu_resolver()
    step = REPO / "scenarios" / "fes_step.toml"
    resolve("KneeJoint")  # build once, outside the timings

    totals, plains, solves = [], [], []
    for _ in range(args.repeat):
        total, _, data = run_master(step, resolve, MEASURE_SOLVE_TIME)
        totals.append(total)
        plains.append(run_plain())
        solves.extend(float(s) for s in mpc_solve_times(data))  # one per 10 ms period
    overhead = master_overhead(step, resolve, args.repeat, MEASURE_SOLVE_TIME)
    aan = min((run_aan(resolve) for _ in range(args.repeat)), key=lambda s: s["wall_time"])
    aan_plain = min(run_plain_aan() for _ in range(args.repeat))
    per_step = {name: wall / aan["steps"] * 1e6 for name, wall in aan["fmu_step_wall_time"].items()}

    simulated = 10.0
    solve_ms = np.array(solves) * 1e3
    rows = [
        (
            "MPC solve time, median",
            f"{statistics.median(solve_ms):.3f} ms",
            "< 0.2 ms ([FES]: 20 ms)",
        ),
        ("MPC solve time, p99", f"{np.percentile(solve_ms, 99):.3f} ms", ""),
        ("fes_step wall time (10 s simulated)", f"{min(totals):.3f} s", "< 2 s"),
        ("fes_step real-time factor", f"{simulated / min(totals):.1f} x", ""),
        ("master loop / bare FMU calls (CPU time)", f"{overhead['ratio']:.3f}", "< 1.3"),
        ("co-simulation / plain Python loop", f"{min(totals) / min(plains):.2f}", ""),
        ("  (plain Python loop wall time)", f"{min(plains):.3f} s", ""),
        ("aan_assist wall time (49 s at 1 kHz)", f"{aan['wall_time']:.2f} s", ""),
        ("aan_assist real-time factor", f"{aan['real_time_factor']:.1f} x", ">= 3 x"),
        ("aan_assist co-simulation / plain Python loop", f"{aan['wall_time'] / aan_plain:.2f}", ""),
        *(
            (f"  {name}: doStep cost per step", f"{cost:.1f} us", "")
            for name, cost in per_step.items()
        ),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':>12}  target")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>12}  {target}")


if __name__ == "__main__":
    main()
