"""Full acceptance counts of issue 17: every FMU in other hosts, one new process per cycle.

    python bench/bench_hosts.py [--c 100] [--fmpy 20] [--libcosim 20] [--build-dir DIR]

Builds every Python block for FMI 2.0 and FMI 3.0 and the native KneeJointC (FMI 2.0; the
other native twins: bench/bench_native.py), then runs ``--c`` cycles of each in the plain C host
with an empty environment, ``--fmpy`` in fmpy.simulate_fmu and ``--libcosim`` in libcosim
(FMI 2.0 only: libcosim has no FMI 3.0 import). Half of the cycles unpack into a folder whose
name has spaces and non-ASCII letters. Prints ok/runs per FMU and host, and every failure.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from kneecosim.fmus.build import ADAPTERS, NATIVE_SOURCES, build_all
from kneecosim.tools.host_cycles import run_cycles


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--c", type=int, default=100, help="cycles per FMU in the C host")
    parser.add_argument("--fmpy", type=int, default=20, help="cycles per FMU in fmpy")
    parser.add_argument("--libcosim", type=int, default=20, help="cycles per FMU in libcosim")
    parser.add_argument("--build-dir", type=Path, default=None)
    args = parser.parse_args()
    build_dir = args.build_dir or Path(tempfile.mkdtemp(prefix="kneecosim_bench_hosts_"))
    python = sorted(n for n in ADAPTERS if n not in NATIVE_SOURCES)  # every Python block
    fmus = {
        "2": build_all([*python, "KneeJointC"], build_dir, fmi_version="2"),
        "3": build_all(python, build_dir, fmi_version="3"),
    }
    failed = 0
    for host, n, versions in (
        ("c", args.c, ("2", "3")),
        ("fmpy", args.fmpy, ("2", "3")),
        ("libcosim", args.libcosim, ("2",)),
    ):
        if n <= 0:
            continue
        for version in versions:
            t0 = time.perf_counter()
            tallies = run_cycles(host, fmus[version], n, build_dir)
            took = time.perf_counter() - t0
            ok = sum(t.ok for t in tallies.values())
            runs = sum(t.runs for t in tallies.values())
            print(f"{host:9s} FMI {version}.0: {ok}/{runs} cycles exit 0 ({took:.0f} s)")
            for name, tally in tallies.items():
                print(f"    {name:34s} {tally.ok:4d}/{tally.runs}")
                for failure in tally.failures[:3]:
                    print(f"        {failure}")
            failed += runs - ok
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
