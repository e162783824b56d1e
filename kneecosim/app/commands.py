"""The core sub-commands: ``build``, ``run``, ``export-ssp`` and ``sweep`` (parser and action).

Each ``register_*`` adds its sub-parser; each action returns the exit status. Bad input raises
:class:`~kneecosim.errors.UsageError` (exit 2); the command line maps everything else.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from kneecosim.app.live import check_streams
from kneecosim.app.native import add_native_argument, apply_native, native_build_names
from kneecosim.app.options import (
    ALGORITHMS,
    RunOptions,
    claim_output_folder,
    load_any,
    load_params_file,
    make_output_folder,
    parse_overrides,
    with_run_options,
)
from kneecosim.app.progress import build_progress
from kneecosim.app.realtime import (
    add_realtime_arguments,
    realtime_from_arguments,
    realtime_line,
    select_cases,
)
from kneecosim.app.resolve import check_build_dir, fmu_resolver, known_fmus
from kneecosim.errors import EXIT_FAILED, EXIT_OK, UsageError, reported
from kneecosim.orchestration.outputs.run_folder import release_output_folder

#: Run statuses that are no failure (see kneecosim.orchestration.runner.ENDED_NORMALLY).
ENDED_NORMALLY = ("ok", "terminated")


# -- build ---------------------------------------------------------------------------------------
def _cmd_build(args: argparse.Namespace) -> int:
    from kneecosim.fmus.build import build_all
    from kneecosim.fmus.native_fmu import NativeBuildError

    check_build_dir(args.build_dir)
    known = known_fmus()
    names = native_build_names(args.names) if args.native else (args.names or known)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UsageError(f"unknown FMU(s) {', '.join(unknown)} (known: {', '.join(known)})")
    with build_progress(len(names), enabled=not args.quiet and sys.stderr.isatty()) as step:
        for name in names:
            step(name)
            try:
                print(build_all([name], args.build_dir, args.force, args.fmi)[0], flush=True)
            except NativeBuildError as exc:  # deliberate: the others still build
                if len(names) == 1:
                    raise
                print(f"kneecosim: warning: {name} not built: {exc}", file=sys.stderr)
    return EXIT_OK


def register_build(sub: Any) -> None:
    p = sub.add_parser("build", help="build the kneecosim FMUs (only those out of date)")
    p.add_argument("names", nargs="*", help="FMU names (default: all)")
    p.add_argument("--build-dir", type=Path, default=None, help="where to put the .fmu files")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--fmi",
        choices=("2", "3"),
        default="2",
        help="FMI version: 2 (default) or 3 (FMI 3.0 co-simulation, into <build-dir>/fmi3/)",
    )
    add_native_argument(p, "build")
    p.set_defaults(func=_cmd_build)


# -- run -----------------------------------------------------------------------------------------
def add_fmi_argument(parser: argparse.ArgumentParser, command: str) -> None:
    """``--fmi 2|3`` of ``run`` and ``export-ssp``: the FMI version of the kneecosim FMUs a
    scenario names (built as ``kneecosim build --fmi``; components given as .fmu files stay)."""
    what = "run" if command == "run" else "package"
    parser.add_argument(
        "--fmi",
        choices=("2", "3"),
        default="2",
        help=f"FMI version of the kneecosim FMUs to {what}: 2 (default) or 3 (FMI 3.0, the "
        "native twins with --native too); components given as .fmu files stay as they are",
    )


def add_override_arguments(parser: argparse.ArgumentParser) -> None:
    """``--set INSTANCE.VARIABLE=VALUE`` (repeatable) and ``--stop-time T``."""
    parser.add_argument(
        "--set",
        action="append",
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a start value (repeatable)",
    )
    parser.add_argument("--stop-time", type=float, default=None, help="simulated stop time, s")


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """fmpy-style options (see :class:`~kneecosim.app.options.RunOptions`)."""
    parser.add_argument("--start-time", type=float, default=None, help="simulated start time, s")
    parser.add_argument("--step-size", type=float, default=None, help="base step, s")
    parser.add_argument(
        "--step",
        action="append",
        metavar="INSTANCE=H",
        help="communication step of one instance, s (a multiple of the base step; repeatable)",
    )
    parser.add_argument("--algorithm", choices=ALGORITHMS, default=None, help="co-simulation")
    parser.add_argument(
        "--output-interval", type=float, default=None, help="time between recorded rows, s"
    )
    parser.add_argument(
        "--output-variables",
        action="append",
        metavar="INST.VAR[,INST.VAR...]",
        help="record only these variables (comma-separated or repeated)",
    )
    parser.add_argument(
        "--fmu",
        action="append",
        metavar="INSTANCE=PATH",
        help="swap an instance's FMU for another FMU file (or kneecosim FMU name); repeatable",
    )


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """``--format csv|mat|parquet`` and ``--figure-format svg|pdf`` (see ``output_formats``)."""
    from kneecosim.orchestration.outputs.formats import FIGURE_FORMATS, FORMATS

    parser.add_argument(
        "--format",
        choices=list(FORMATS),
        default="csv",
        help="results file: csv (default, streamed), mat (MATLAB, one struct per instance) or "
        "parquet; the units of every column are in results.json beside it",
    )
    parser.add_argument(
        "--figure-format",
        action="append",
        choices=list(FIGURE_FORMATS),
        help="also save the figure in this format besides figure.png (repeatable)",
    )


def _print_outcome(summary: dict[str, Any], name: str, out: Path, debug: bool) -> bool:
    """The one-line outcome, the failing instance's FMU messages and the criteria."""
    status = summary["status"]
    ended_normally = status in ENDED_NORMALLY
    line = f"{name}: {status} ({summary.get('message', '')}); results in {out}"
    print(line, file=sys.stdout if ended_normally else sys.stderr, flush=True)
    for case in summary.get("cases", [summary]):
        log = case.get("fmu_log") or []
        if case.get("status") not in ENDED_NORMALLY and log:
            who = case.get("failed_instance") or "the FMU"
            prefix = f"[{case['case']}] " if "case" in case else ""
            print(f"  {prefix}{who} logged (last {len(log)}):", file=sys.stderr)
            for message in log:
                print(f"    {' '.join(str(message).split())}", file=sys.stderr)
        if debug and case.get("traceback"):  # a bug in the master stopped the run
            print(case["traceback"], file=sys.stderr, end="")
    for case in summary.get("cases", [summary]):
        for crit in case.get("criteria", []):
            mark = "PASS" if crit["passed"] else "FAIL"
            value = crit["value"]
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            prefix = f"[{case['case']}] " if "case" in case else ""
            print(f"  {mark} {prefix}{crit['label']}: {shown}")
    return ended_normally


def _cmd_run(args: argparse.Namespace) -> int:
    """``kneecosim run``, in a supervised child process (see ``crash_guard``): a crashing
    native FMU ends the child, not the command, which then reports the crash (exit 1)."""
    from kneecosim.orchestration.guard.crash_guard import supervise

    debug = getattr(args, "debug", False)
    return supervise(lambda: reported(lambda: _run(args), debug))


def _run(args: argparse.Namespace) -> int:
    from kneecosim.orchestration.outputs.formats import OutputFormatError, check_formats
    from kneecosim.orchestration.runner import run_scenario
    from kneecosim.orchestration.scenario.schema import apply_overrides

    figure_formats = tuple(dict.fromkeys(args.figure_format or []))
    try:
        check_formats(args.format, figure_formats)
    except OutputFormatError as exc:
        raise UsageError(str(exc)) from None
    scenario = with_run_options(load_any(args.scenario), RunOptions.from_arguments(args))
    scenario = select_cases(apply_native(scenario, args.native), args.case)
    realtime = realtime_from_arguments(args)
    for params_file in args.params or []:  # like the scenario file's own values: later
        # files, then a case's set, then --set win
        scenario = apply_overrides(
            scenario, load_params_file(Path(params_file), scenario), where=f"--params {params_file}"
        )
    overrides = parse_overrides(args.set or [])
    check_streams(scenario, overrides)  # live inputs: a stream that is not there is bad input
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    make_output_folder(out)
    claim_output_folder(out)
    try:
        summary = run_scenario(
            scenario,
            out,
            fmu_resolver(args.build_dir, fmi_version=args.fmi),
            overrides,
            progress=not args.quiet and sys.stderr.isatty(),
            abandon_hung_steps=True,
            output_format=args.format,
            figure_formats=figure_formats,
            stepping="python" if args.python_loop else "auto",
            realtime=realtime,
        )
    finally:
        release_output_folder(out)
    if args.native:  # which loop stepped the twins (the compiled kernel, or why not)
        print(stepping_line(summary), file=sys.stderr)
    if realtime is not None:
        print(realtime_line(summary), file=sys.stderr)
    ok = _print_outcome(summary, scenario.name, out, getattr(args, "debug", False))
    return EXIT_OK if ok else EXIT_FAILED


def stepping_line(summary: dict[str, Any]) -> str:
    """One line: the loop that stepped the run (each case's, when they differ)."""
    loops = []
    for case in summary.get("cases", [summary]):
        stepping = case.get("stepping") or {}
        loop = "compiled stepping kernel" if stepping.get("loop") == "compiled" else "Python loop"
        reason = stepping.get("reason")
        loops.append(f"{loop} ({reason})" if reason and loop == "Python loop" else loop)
    return "stepping: " + "; ".join(dict.fromkeys(loops))


def register_run(sub: Any) -> None:
    p = sub.add_parser("run", help="run a co-simulation scenario")
    p.add_argument(
        "scenario", help="scenario file (.toml, or an SSP package .ssp), or a shipped scenario name"
    )
    p.add_argument("--out", help="output folder (default: runs/<scenario>)")
    add_override_arguments(p)
    add_run_options(p)
    p.add_argument(
        "--params",
        action="append",
        metavar="FILE",
        help='TOML file of "instance.variable" = value start values, e.g. from '
        "'kneecosim identify' (repeatable; --set wins)",
    )
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_fmi_argument(p, "run")
    add_output_arguments(p)
    add_native_argument(p, "run")
    p.add_argument(
        "--python-loop",
        action="store_true",
        help="step in the master's Python loop even when every FMU is native (by default such "
        "runs step in the compiled kernel; the Python loop is the reference it equals)",
    )
    add_realtime_arguments(p)
    p.set_defaults(func=_cmd_run)


# -- export-ssp ----------------------------------------------------------------------------------
def _cmd_export(args: argparse.Namespace) -> int:
    from kneecosim.orchestration.scenario.schema import apply_overrides
    from kneecosim.orchestration.ssp.read import export_ssp

    options = RunOptions(stop_time=args.stop_time, algorithm=args.algorithm)
    scenario = with_run_options(load_any(args.scenario), options)
    scenario = apply_native(scenario, args.native)
    scenario = apply_overrides(scenario, parse_overrides(args.set or []))
    out = Path(args.out) if args.out else Path(args.scenario).with_suffix(".ssp")
    _check_ssp_target(out, Path(args.scenario))
    export_ssp(scenario, out, fmu_resolver(args.build_dir, fmi_version=args.fmi))
    print(out)
    return EXIT_OK


def _check_ssp_target(out: Path, source: Path) -> None:
    """export-ssp replaces only a package it wrote before: never its input, a link, or a file
    of someone else's (exit 2)."""
    import zipfile

    if out.is_symlink():
        raise UsageError(f"--out {out}: is a symbolic link; give the package's own path")
    if not out.exists():
        return
    if source.exists() and out.resolve() == source.resolve():
        raise UsageError(f"--out {out}: is the scenario being exported; choose another --out")
    try:
        with zipfile.ZipFile(out) as package:
            ssd = package.read("SystemStructure.ssd")[:4096].decode("utf-8", "replace")
    except (OSError, KeyError, zipfile.BadZipFile, ValueError):
        ssd = ""
    if 'generationTool="kneecosim' not in ssd:
        raise UsageError(
            f"--out {out}: exists and is not an SSP package kneecosim wrote; move it away or "
            "choose another --out"
        )


def register_export_ssp(sub: Any) -> None:
    p = sub.add_parser(
        "export-ssp",
        help="write a scenario as an SSP 1.0 package (SystemStructure.ssd + FMUs)",
        description="Write SCENARIO as an SSP 1.0 package that libcosim and other SSP tools run; "
        "`kneecosim run X.ssp` runs it again.",
    )
    p.add_argument("scenario", help="scenario file (.toml or .ssp)")
    p.add_argument("--out", help="the .ssp to write (default: SCENARIO with .ssp)")
    add_override_arguments(p)
    p.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        default=None,
        help="coupling to record in the package (default: the scenario's)",
    )
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    add_fmi_argument(p, "export-ssp")
    add_native_argument(p, "export-ssp")
    p.set_defaults(func=_cmd_export)


# -- sweep ---------------------------------------------------------------------------------------
def _cmd_sweep(args: argparse.Namespace) -> int:
    from kneecosim.api import sweep

    if args.workers is not None and args.workers < 0:
        raise UsageError("--workers must be 0 (no Dask: one run after another) or more")
    if args.samples is not None and args.samples < 1:
        raise UsageError("--samples must be 1 or more")
    report = sweep(
        args.sweep,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        build_dir=args.build_dir,
        progress=not args.quiet,
        samples=args.samples,
        native=True if args.native else None,
    )
    print(
        f"{report.name}: {report.runs} runs, {report.ok} ok, {report.failed} failed, "
        f"{report.pending} not finished ({report.skipped} kept from before); "
        f"results in {report.out}"
    )
    if report.sensitivity is not None:
        print(f"{report.name}: sensitivity indices in {report.sensitivity}")
    return EXIT_OK if report.pending == 0 and not report.interrupted else EXIT_FAILED


def register_sweep(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="run many co-simulations of a scenario with varied parameters (Dask)",
        description="Run a sweep file's cases in parallel: a local Dask cluster using all cores, "
        "or an existing one (--scheduler). Started again with the same --out, finished runs are "
        "kept. Exit status 0 when every run finished (some may have failed: see runs.csv).",
    )
    p.add_argument("sweep", help="sweep file (.toml), e.g. sweeps/fes_patients.toml")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/<name>)")
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="address of a running Dask scheduler"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: all cores; 0: no Dask, one run after another)",
    )
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help="replace the file's samples (random draws, or a sobol / morris design's base samples)",
    )
    p.add_argument(
        "--native",
        action="store_true",
        help="run every block that has a native C twin as that twin (as native = true does)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)
