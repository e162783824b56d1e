"""Full host counts: every FMU in other hosts, one new process per cycle.

    python bench/bench_hosts.py [--c 100] [--fmpy 20] [--libcosim 20] [--fmi 2 3]
                                [--only NAME ...] [--python-only | --native-only]
                                [--jobs 1] [--build-dir DIR]

Builds every Python block and every native C twin (``kneecosim build --native``: KneeJointC,
FesControllerC, ...) for each FMI version asked (``--fmi``, default 2.0 and 3.0; a twin that has
no FMI 3.0 build yet is left out of FMI 3.0 and named), then runs ``--c`` cycles of each in the
plain C host started with an empty environment (``env -i``), ``--fmpy`` in ``fmpy.simulate_fmu``
and ``--libcosim`` in libcosim (libcosimpy; FMI 2.0 only, see docs/other_tools.md: libcosim does
not import FMI 3.0 FMUs). Each cycle is a new process; half of them unpack into a folder whose
name has spaces and non-ASCII letters. ``--only`` selects FMUs by name (e.g. ``--only
KneeJointC FesControllerC``). Prints the date, the commit, the command, then ok/runs and the
wall and CPU time per host and FMI version, ok/runs per FMU and every failure (the first three
per FMU). Exit status 1 if any cycle failed.
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from record import recorded

from kneecosim.fmus.build import ADAPTERS, NATIVE_SOURCES, build_fmu
from kneecosim.fmus.native_fmu import NativeBuildError
from kneecosim.tools.host_cycles import run_cycles

#: Hosts and the FMI versions each can import.
HOST_VERSIONS = {"c": ("2", "3"), "fmpy": ("2", "3"), "libcosim": ("2",)}


def children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def select(args: argparse.Namespace) -> list[str]:
    python = sorted(n for n in ADAPTERS if n not in NATIVE_SOURCES)
    native = sorted(NATIVE_SOURCES)
    names = python * (not args.native_only) + native * (not args.python_only)
    if args.only:
        unknown = sorted(set(args.only) - set(ADAPTERS))
        if unknown:
            raise SystemExit(f"bench_hosts: unknown FMU {', '.join(unknown)}")
        names = [n for n in names if n in args.only]
    return names


def build(names: list[str], build_dir: Path, version: str) -> list[Path]:
    """Build each FMU for ``version``; a native twin without that FMI version is named, skipped."""
    built = []
    for name in names:
        try:
            built.append(build_fmu(name, build_dir, fmi_version=version))
        except (NativeBuildError, ValueError, NotImplementedError) as exc:
            if name not in NATIVE_SOURCES:
                raise
            print(f"not built for FMI {version}.0: {name}: {exc}")
    if version == "3":  # a build that silently fell back to FMI 2.0 is not an FMI 3.0 cycle
        import fmpy

        kept = [p for p in built if fmpy.read_model_description(str(p)).fmiVersion[0] == "3"]
        for p in sorted(set(built) - set(kept)):
            print(f"not built for FMI 3.0: {p.stem} (the build gave FMI 2.0)")
        built = kept
    return built


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--c", type=int, default=100, help="cycles per FMU in the C host")
    parser.add_argument("--fmpy", type=int, default=20, help="cycles per FMU in fmpy")
    parser.add_argument("--libcosim", type=int, default=20, help="cycles per FMU in libcosim")
    parser.add_argument("--fmi", nargs="+", choices=("2", "3"), default=["2", "3"])
    parser.add_argument("--only", nargs="+", metavar="NAME", help="only these FMUs")
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--python-only", action="store_true", help="only the Python blocks")
    kind.add_argument("--native-only", action="store_true", help="only the native C twins")
    parser.add_argument("--jobs", type=int, default=1, help="cycles (processes) run side by side")
    parser.add_argument("--build-dir", type=Path, default=None)
    args = parser.parse_args()
    build_dir = args.build_dir or Path(tempfile.mkdtemp(prefix="kneecosim_bench_hosts_"))
    names = select(args)
    fmus = {v: build(names, build_dir, v) for v in args.fmi}
    failed = 0
    print(f"{'host':9s} {'FMI':4s} {'FMUs':>4s} {'exit 0':>11s} {'wall s':>7s} {'CPU s':>7s}")
    for host, n in (("c", args.c), ("fmpy", args.fmpy), ("libcosim", args.libcosim)):
        for version in args.fmi:
            if n <= 0 or not fmus[version]:
                continue
            if version not in HOST_VERSIONS[host]:
                print(
                    f"{host:9s} {version}.0  not run: {host} has no FMI {version}.0 import"
                    " (docs/other_tools.md)"
                )
                continue
            t0, cpu0 = time.perf_counter(), children_cpu()
            tallies = run_cycles(host, fmus[version], n, build_dir, args.jobs)
            wall, cpu = time.perf_counter() - t0, children_cpu() - cpu0
            ok = sum(t.ok for t in tallies.values())
            runs = sum(t.runs for t in tallies.values())
            print(
                f"{host:9s} {version}.0  {len(tallies):4d} {f'{ok}/{runs}':>11s}"
                f" {wall:7.0f} {cpu:7.0f}",
                flush=True,
            )
            for name, tally in tallies.items():
                print(f"    {name:34s} {tally.ok:4d}/{tally.runs}")
                for failure in tally.failures[:3]:
                    print(f"        {failure}")
            sys.stdout.flush()  # each row as soon as it is measured, also into a file
            failed += runs - ok
    return 1 if failed else 0


if __name__ == "__main__":
    with recorded(__file__):
        sys.exit(main())
