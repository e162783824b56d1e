"""Benchmark of the co-simulation cost, printed side by side (not part of the test suite).

    python bench/bench_fes.py [--repeat 3]

Everything is WARM (one untimed run of each first: the first call pays the lazy imports and the
FMU instantiation caches) and measured in CPU time of this process (``time.process_time``), so
that other load on the shared machine does not blur the ratios; each figure is the best of
``--repeat`` runs, co-simulation and plain loop alternating in one process. The co-simulation /
plain ratios are also given in wall time (they differ when an FMU works in other threads).

1. MPC solve time in the loop (median, p99), as reported by the controller FMU every 10 ms;
2. fes_step (10 s simulated) through the master against the same models in one plain Python loop
   (``kneecosim.models.fes_closed_loop``), and the master against the bare FMU calls it makes;
3. aan_assist (49 s at 1 kHz) through the master against its plain loop
   (``kneecosim.models.aan_closed_loop``), and each FMU's doStep cost per step.
The master's figures include instantiation and initialisation (the plain loops' set-up too).
"co-simulation" is the master as a run uses it (``stepping="auto"``: the compiled stepping
kernel calls the FMUs' FMI functions from C when it can, which it says); "Python loop" is the
same run with ``stepping="python"`` (the reference loop), timed in the same alternation.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from record import recorded

from kneecosim.app.resolve import fmu_resolver
from kneecosim.tools.measure import MEASURE_SOLVE_TIME, master_overhead, mpc_solve_times, run_master

REPO = Path(__file__).resolve().parent.parent


WALL: dict[str, list[float]] = {}


def cpu(fn, *args) -> tuple[float, object]:
    """(CPU seconds, result) of one call; its wall time goes to WALL[fn name]."""
    w0, t0 = time.perf_counter(), time.process_time()
    out = fn(*args)
    WALL.setdefault(fn.__name__, []).append(time.perf_counter() - w0)
    return time.process_time() - t0, out


def run_plain() -> None:
    from kneecosim.models.fes_closed_loop import simulate_fes

    simulate_fes()


def run_aan(resolve, stepping: str = "auto") -> dict:
    """aan_assist (49 s at 1 kHz) through the master: its summary (wall time, costs)."""
    from kneecosim.orchestration.runner import run_single
    from kneecosim.orchestration.scenario.schema import load_scenario

    scenario = load_scenario(REPO / "scenarios" / "aan_assist.toml")
    summary, _ = run_single(scenario, None, resolve, stepping=stepping)
    if summary["status"] != "ok":
        raise RuntimeError(summary["message"])
    return summary


def run_master_python(step: Path, resolve, overrides) -> tuple:
    """fes_step through the master's Python loop (``stepping="python"``)."""
    return run_master(step, resolve, overrides, stepping="python")


def run_aan_python(resolve) -> dict:
    """aan_assist through the master's Python loop (``stepping="python"``)."""
    return run_aan(resolve, "python")


def run_plain_aan() -> None:
    from kneecosim.models.aan_closed_loop import assist_schedule, run_aan_closed_loop

    run_aan_closed_loop(49.0, assist_schedule())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    resolve = fmu_resolver()
    step = REPO / "scenarios" / "fes_step.toml"

    used: dict = {}
    run_master(step, resolve, MEASURE_SOLVE_TIME, info=used)  # warm-up: imports, builds, caches
    fes_loop = f"{used['stepping']['loop']} loop"
    run_master_python(step, resolve, MEASURE_SOLVE_TIME)
    run_plain()
    fes, fes_py, plain, solves = [], [], [], []
    for _ in range(args.repeat):
        t, (_, _, data) = cpu(run_master, step, resolve, MEASURE_SOLVE_TIME)
        fes.append(t)
        fes_py.append(cpu(run_master_python, step, resolve, MEASURE_SOLVE_TIME)[0])
        plain.append(cpu(run_plain)[0])
        solves.extend(float(s) for s in mpc_solve_times(data))  # one per 10 ms period
    overhead = master_overhead(step, resolve, args.repeat, MEASURE_SOLVE_TIME, "python")

    run_aan(resolve)
    run_aan_python(resolve)
    run_plain_aan()
    aan, aan_py, aan_plain, summaries = [], [], [], []
    for _ in range(args.repeat):
        t, summary = cpu(run_aan, resolve)
        aan.append(t)
        summaries.append(summary)
        aan_py.append(cpu(run_aan_python, resolve)[0])
        aan_plain.append(cpu(run_plain_aan)[0])
    best = min(summaries, key=lambda s: s["wall_time"])
    loops = f"{summaries[0]['stepping']['loop']} loop"
    per_step = {n: w / best["steps"] * 1e6 for n, w in best["fmu_step_wall_time"].items()}

    solve_ms = np.array(solves) * 1e3
    rows = [
        ("MPC solve time, median", f"{statistics.median(solve_ms):.3f} ms", "< 0.2 ms"),
        ("MPC solve time, p99", f"{np.percentile(solve_ms, 99):.3f} ms", ""),
        (f"fes_step co-simulation ({fes_loop}), CPU (10 s simulated)", f"{min(fes):.3f} s", ""),
        ("fes_step co-simulation (Python loop), CPU", f"{min(fes_py):.3f} s", ""),
        ("fes_step plain Python loop, CPU", f"{min(plain):.3f} s", ""),
        ("fes_step co-simulation / plain loop", f"{min(fes) / min(plain):.2f}", "<= 1.5"),
        (
            "fes_step co-simulation (Python loop) / plain loop",
            f"{min(fes_py) / min(plain):.2f}",
            "",
        ),
        (
            "fes_step master (Python loop) / bare FMU calls (CPU)",
            f"{overhead['ratio']:.3f}",
            "< 1.3",
        ),
        (
            "fes_step co-simulation / plain loop (wall)",
            f"{min(WALL['run_master']) / min(WALL['run_plain']):.2f}",
            "",
        ),
        (f"aan_assist co-simulation ({loops}), CPU (49 s at 1 kHz)", f"{min(aan):.3f} s", ""),
        ("aan_assist co-simulation (Python loop), CPU", f"{min(aan_py):.3f} s", ""),
        ("aan_assist plain Python loop, CPU", f"{min(aan_plain):.3f} s", ""),
        ("aan_assist co-simulation / plain loop", f"{min(aan) / min(aan_plain):.2f}", "<= 1.3"),
        (
            "aan_assist co-simulation (Python loop) / plain loop",
            f"{min(aan_py) / min(aan_plain):.2f}",
            "",
        ),
        (
            "aan_assist co-simulation / plain loop (wall)",
            f"{min(WALL['run_aan']) / min(WALL['run_plain_aan']):.2f}",
            "",
        ),
        ("aan_assist real-time factor (wall)", f"{best['real_time_factor']:.1f} x", ">= 3 x"),
        *((f"  {n}: doStep cost per step (wall)", f"{c:.1f} us", "") for n, c in per_step.items()),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'measure':<{width}}  {'value':>12}  target   (best of {args.repeat}, warm)")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>12}  {target}")


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
