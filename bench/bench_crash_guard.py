"""Cost of the crash guard of ``kneecosim run`` on fes_step, side by side.

    python bench/bench_crash_guard.py [--repeat 3] [--scenario scenarios/fes_step.toml]

Runs the same ``kneecosim run SCENARIO --quiet`` in this process, alternating the guard off
(``KNEECOSIM_CRASH_GUARD=0``: in-process) and on (a forked, supervised child), and prints the
CPU time of each (this process and its children: the supervised child's work counts) and the
wall time, best of ``--repeat``, and their ratio. Both write results.csv row by row unbuffered
(the guard needs that, so it is not switched off here); ``--row-writes`` also times that part
alone against buffered writes.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

from record import recorded

from kneecosim.cli import main as kneecosim

REPO = Path(__file__).resolve().parent.parent


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run_once(scenario: Path, guard: bool, out: Path) -> tuple[float, float]:
    os.environ["KNEECOSIM_CRASH_GUARD"] = "1" if guard else "0"
    cpu0, wall0 = _cpu(), time.perf_counter()
    code = kneecosim(["run", str(scenario), "--out", str(out), "--quiet"])
    cpu, wall = _cpu() - cpu0, time.perf_counter() - wall0
    if code != 0:
        raise SystemExit(f"run failed with exit status {code}")
    return cpu, wall


def row_writes(n: int = 10001, columns: int = 11) -> tuple[float, float]:
    """CPU seconds for ``n`` rows: unbuffered os.write per row, and a buffered text file."""
    row = [0.123456789 * i for i in range(columns)]
    with tempfile.TemporaryDirectory() as tmp:
        fd = os.open(Path(tmp) / "a.csv", os.O_WRONLY | os.O_CREAT)
        t0 = time.process_time()
        for _ in range(n):
            os.write(fd, (",".join(map(repr, row)) + "\n").encode())
        unbuffered = time.process_time() - t0
        os.close(fd)
        with open(Path(tmp) / "b.csv", "w") as f:
            t0 = time.process_time()
            for _ in range(n):
                f.write(",".join(map(repr, row)) + "\n")
            buffered = time.process_time() - t0
    return unbuffered, buffered


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--scenario", type=Path, default=REPO / "scenarios" / "fes_step.toml")
    parser.add_argument("--row-writes", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="kneecosim_bench_guard_") as tmp:
        run_once(args.scenario, False, Path(tmp) / "warm")  # build the FMUs, warm the caches
        results: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
        for i in range(args.repeat):
            for guard in (False, True):
                results[guard].append(run_once(args.scenario, guard, Path(tmp) / f"{guard}{i}"))
    off_cpu, on_cpu = (min(c for c, _ in results[g]) for g in (False, True))
    off_wall, on_wall = (min(w for _, w in results[g]) for g in (False, True))
    print(f"scenario: {args.scenario.name}, best of {args.repeat}")
    print(f"{'':>12} {'CPU s':>8} {'wall s':>8}")
    print(f"{'guard off':>12} {off_cpu:8.3f} {off_wall:8.3f}")
    print(f"{'guard on':>12} {on_cpu:8.3f} {on_wall:8.3f}")
    print(f"{'on / off':>12} {on_cpu / off_cpu:8.3f} {on_wall / off_wall:8.3f}")
    if args.row_writes:
        unbuffered, buffered = row_writes()
        print(f"10001 rows: unbuffered {unbuffered * 1e3:.1f} ms, buffered {buffered * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
