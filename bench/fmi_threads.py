"""Two different Python FMUs instantiated at the same moment from two threads, one fresh C-host
process per run, so that every run races the interpreter's start-up.

    python bench/fmi_threads.py [--runs 100] [--fmi 2 3] [--pair KneeJoint DemarQuadriceps]

Each run is tests/c_hosts/conformance_fmi<N>.c's ``threads`` mode with one round, in an empty
environment. Prints the date, the commit and the command, then per FMI version the runs that
exited clean, the wall and CPU time, and the first failures. Exit status 1 if any run failed.
"""

from __future__ import annotations

import argparse
import datetime
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_fmi_conformance import compile_host, fmu_spec  # noqa: E402

from kneecosim.fmus.build import default_build_dir  # noqa: E402


def commit() -> str:
    result = subprocess.run(
        ["git", "-C", str(ROOT), "describe", "--always", "--dirty", "--abbrev=12"],
        capture_output=True,
        text=True,
    )
    return result.stdout.strip() or "unknown"


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--fmi", nargs="+", choices=("2", "3"), default=["2", "3"])
    parser.add_argument("--pair", nargs=2, default=["KneeJoint", "DemarQuadriceps"])
    args = parser.parse_args()
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    print(f"{stamp}, commit {commit()}")
    print(f"$ python bench/fmi_threads.py {shlex.join(sys.argv[1:])}")
    bad = 0
    with tempfile.TemporaryDirectory(prefix="kneecosim_threads_") as tmp:
        work = Path(tmp)
        for version in args.fmi:
            specs = [fmu_spec(n, version, default_build_dir(), work) for n in args.pair]
            exe = compile_host(version, work)
            failures: list[str] = []
            t0, cpu0 = time.perf_counter(), children_cpu()
            for _ in range(args.runs):
                r = subprocess.run(
                    [str(exe), "threads", "1", *specs], env={}, capture_output=True, text=True
                )
                if r.returncode != 0:
                    failures.append(f"exit {r.returncode}: {(r.stdout + r.stderr).strip()[-300:]}")
            wall, cpu = time.perf_counter() - t0, children_cpu() - cpu0
            ok = args.runs - len(failures)
            print(
                f"FMI {version}.0  {' + '.join(args.pair)}: {ok}/{args.runs} clean, "
                f"wall {wall:.0f} s, CPU {cpu:.0f} s"
            )
            for failure in failures[:3]:
                print(f"    {failure}")
            bad += len(failures)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
