"""``kneecosim`` command line: build the FMUs, run scenarios, and the commands other modules add.

Exit status: 0 success, 1 a run failed or was interrupted (results kept), 2 bad input (one
line on stderr), 3 an internal error (one line; ``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from pathlib import Path
from typing import Any, NoReturn

from kneecosim import __version__
from kneecosim.orchestration.native import (
    add_native_argument,
    apply_native,
    native_build_names,
)
from kneecosim.orchestration.scenario import (
    ScenarioError,
    apply_overrides,
    load_scenario,
    parse_override,
    with_stop_time,
)

#: Modules under kneecosim.orchestration that add sub-commands with ``register(subparsers)``.
COMMAND_MODULES: list[str] = [
    "sweep",
    "ssp",
    "doctor",
    "kneecosim.tools.geometry",
    "kneecosim.tools.report",
    "kneecosim.tools.identify",
    "kneecosim.tools.catalogue",
]


#: ``--debug`` was given: tracebacks of internal errors are shown.
DEBUG = False


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``kneecosim: error: ...``), like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"kneecosim: error: {message} (see '{self.prog} --help')\n")


def fmu_resolver(build_dir: Path | None = None, force: bool = False):
    """Resolve a kneecosim FMU name to a built FMU, building it when missing or stale."""
    from kneecosim.fmus.build import ADAPTERS, build_fmu

    check_build_dir(build_dir)

    def resolve(name: str) -> Path:
        if name not in ADAPTERS:
            raise ScenarioError(
                f"unknown FMU '{name}': not a kneecosim FMU ({', '.join(sorted(ADAPTERS))}) "
                "and not a path to a .fmu file"
            )
        return build_fmu(name, build_dir, force)

    return resolve


def check_build_dir(build_dir: Path | None) -> None:
    """``--build-dir`` must be a folder, or a path where one can be made (exit 2 otherwise)."""
    if build_dir is None:
        return
    build_dir = Path(build_dir)
    for folder in (build_dir, *build_dir.parents):
        if folder.exists():
            if not folder.is_dir():
                raise UsageError(f"--build-dir {build_dir}: {folder} is a file, not a folder")
            break


def _cmd_build(args: argparse.Namespace) -> int:
    from kneecosim.fmus.build import ADAPTERS, build_all

    check_build_dir(args.build_dir)

    names = args.names or sorted(ADAPTERS)
    if args.native:
        names = native_build_names(args.names)
    unknown = [n for n in names if n not in ADAPTERS]
    if unknown:
        raise UsageError(
            f"unknown FMU(s) {', '.join(unknown)} (known: {', '.join(sorted(ADAPTERS))})"
        )
    for path in build_all(names, args.build_dir, args.force):
        print(path)
    return 0


def parse_overrides(items: list[str]) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for item in items:
        instance, variable, value = parse_override(item)
        overrides[f"{instance}.{variable}"] = value
    return overrides


def load_any(path: Path):
    """A scenario from TOML (or, when registered, another format by extension)."""
    loader = SCENARIO_LOADERS.get(path.suffix.lower())
    if loader is None:
        raise UsageError(
            f"{path}: unsupported scenario format '{path.suffix}' "
            f"(supported: {', '.join(sorted(SCENARIO_LOADERS))})"
        )
    return loader(path)


def _load_ssp(path: Path):
    from kneecosim.orchestration.ssp import load_ssp

    return load_ssp(path)


SCENARIO_LOADERS: dict[str, Any] = {".toml": load_scenario, ".ssp": _load_ssp}


def load_params_file(path: Path, scenario) -> dict[str, Any]:
    """``--params FILE``: start values for components of ``scenario`` (see params_file)."""
    from kneecosim.orchestration.params_file import load_params_file as load

    return load(path, scenario)


def apply_stop_time(scenario: Any, stop_time: float | None) -> Any:
    """``--stop-time``: a new scenario with a checked stop time (None: the same scenario)."""
    if stop_time is None:
        return scenario
    return with_stop_time(scenario, stop_time)


def add_override_arguments(parser: argparse.ArgumentParser) -> None:
    """``--set INSTANCE.VARIABLE=VALUE`` (repeatable) and ``--stop-time T``, as run and
    export-ssp take them (see :func:`parse_overrides`, :func:`apply_stop_time`)."""
    parser.add_argument(
        "--set",
        action="append",
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a start value (repeatable)",
    )
    parser.add_argument("--stop-time", type=float, default=None, help="simulated stop time, s")


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    """``--format csv|mat|parquet`` and ``--figure-format svg|pdf`` (see ``output_formats``)."""
    from kneecosim.orchestration.output_formats import FIGURE_FORMATS, FORMATS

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


def _cmd_run(args: argparse.Namespace) -> int:
    """``kneecosim run``, in a supervised child process (see ``crash_guard``): a crashing
    native FMU ends the child, not the command, which then reports the crash (exit 1)."""
    from kneecosim.orchestration.crash_guard import supervise

    return supervise(lambda: reported(lambda: _run(args), DEBUG))


def _run(args: argparse.Namespace) -> int:
    from kneecosim.orchestration.output_formats import OutputFormatError, check_formats
    from kneecosim.orchestration.runner import run_scenario

    figure_formats = tuple(dict.fromkeys(args.figure_format or []))
    try:
        check_formats(args.format, figure_formats)
    except OutputFormatError as exc:
        raise UsageError(str(exc)) from None
    scenario = apply_stop_time(load_any(Path(args.scenario)), args.stop_time)
    scenario = apply_native(scenario, args.native)
    for params_file in args.params or []:  # like the scenario file's own values: later
        # files, then a case's set, then --set win
        scenario = apply_overrides(
            scenario, load_params_file(Path(params_file), scenario), where=f"--params {params_file}"
        )
    overrides = parse_overrides(args.set or [])
    out = Path(args.out) if args.out else Path("runs") / scenario.name
    make_output_folder(out)
    claim_output_folder(out)
    try:
        summary = run_scenario(
            scenario,
            out,
            fmu_resolver(args.build_dir),
            overrides,
            progress=not args.quiet and sys.stderr.isatty(),
            abandon_hung_steps=True,
            output_format=args.format,
            figure_formats=figure_formats,
        )
    finally:
        from kneecosim.orchestration.run_folder import release_output_folder

        release_output_folder(out)
    status = summary["status"]
    line = f"{scenario.name}: {status} ({summary.get('message', '')}); results in {out}"
    ended_normally = status in ("ok", "terminated")
    print(line, file=sys.stdout if ended_normally else sys.stderr, flush=True)
    for case in summary.get("cases", [summary]):
        if DEBUG and case.get("traceback"):  # a bug in the master stopped the run
            print(case["traceback"], file=sys.stderr, end="")
    for case in summary.get("cases", [summary]):
        for crit in case.get("criteria", []):
            mark = "PASS" if crit["passed"] else "FAIL"
            value = crit["value"]
            shown = f"{value:.4g}" if isinstance(value, float) else str(value)
            prefix = f"[{case['case']}] " if "case" in case else ""
            print(f"  {mark} {prefix}{crit['label']}: {shown}")
    return 0 if ended_normally else 1


def make_output_folder(out: Path) -> None:
    """Create the output folder now, so that a bad --out fails before the run, not after."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".kneecosim-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(out) else ""
        raise UsageError(f"--out {out}: cannot write the output folder: {reason}{where}") from None


def claim_output_folder(out: Path) -> None:
    """Lock ``out`` for this run (a second run into it: exit 2) and remove what an earlier run
    left there, so that none of it passes for this run's outputs."""
    from kneecosim.orchestration.run_folder import (
        FolderInUse,
        clear_previous_outputs,
        lock_output_folder,
    )

    try:
        lock_output_folder(out)
        clear_previous_outputs(out)
    except FolderInUse as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot use the output folder: {exc.strerror}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="kneecosim", description="FMI co-simulation of knee movement restoration."
    )
    parser.add_argument("--version", action="version", version=f"kneecosim {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an internal error"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the kneecosim FMUs (only those out of date)")
    p.add_argument("names", nargs="*", help="FMU names (default: all)")
    p.add_argument("--build-dir", type=Path, default=None, help="where to put the .fmu files")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    add_native_argument(p, "build")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser("run", help="run a co-simulation scenario")
    p.add_argument("scenario", help="scenario file (.toml, or an SSP package .ssp)")
    p.add_argument("--out", help="output folder (default: runs/<scenario>)")
    add_override_arguments(p)
    p.add_argument(
        "--params",
        action="append",
        metavar="FILE",
        help='TOML file of "instance.variable" = value start values, e.g. from '
        "'kneecosim identify' (repeatable; --set wins)",
    )
    p.add_argument("--build-dir", type=Path, default=None, help="where the FMUs are built")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_output_arguments(p)
    add_native_argument(p, "run")
    p.set_defaults(func=_cmd_run)

    for name in COMMAND_MODULES:
        module = name if "." in name else f"kneecosim.orchestration.{name}"
        importlib.import_module(module).register(sub)
    return parser


#: Longest error line printed (characters): a message quoting a huge file is cut in the middle.
MAX_MESSAGE = 2000


def _one_line(text: str) -> str:
    line = " ".join(str(text).split())
    if len(line) > MAX_MESSAGE:
        cut = len(line) - MAX_MESSAGE
        line = (
            f"{line[: MAX_MESSAGE * 3 // 4]} [... {cut} characters cut; --debug shows all ...] "
            f"{line[-MAX_MESSAGE // 4 :]}"
        )
    return line


def _stop_as_interrupt(signum: int, frame: Any) -> None:
    """SIGTERM / SIGHUP outside a run's own handling: as Ctrl-C (KeyboardInterrupt)."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the command line; never lets a Python traceback out unless ``--debug`` is given."""
    import signal
    import threading

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]  # accepted anywhere on the line
    global DEBUG
    DEBUG = debug
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):  # handled as Ctrl-C is (issue 13 item 5)
            if hasattr(signal, name):
                sig = getattr(signal, name)
                previous[sig] = signal.signal(sig, _stop_as_interrupt)
    try:
        return reported(lambda: _parse_and_dispatch(argv), debug)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _parse_and_dispatch(argv: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


def reported(command: Any, debug: bool) -> int:
    """``command()``'s exit status; its exceptions as one-line messages and exit statuses."""
    try:
        return command()
    except (ScenarioError, UsageError, KeyError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"kneecosim: error: {_one_line(message)}", file=sys.stderr)
        if debug:
            traceback.print_exc()
        return 2
    except KeyboardInterrupt:
        print("kneecosim: interrupted", file=sys.stderr)
        return 1
    except SystemExit as exc:  # argparse: --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    except BrokenPipeError:  # e.g. `kneecosim ... | head`
        return 1
    except BaseException as exc:  # noqa: B036 - the last line of defence against tracebacks
        if debug:
            traceback.print_exc()
        print(
            f"kneecosim: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    sys.exit(main())
