"""``kneecosim`` command line: build the FMUs, run scenarios, and the commands other modules add.

Exit status (:mod:`kneecosim.errors`): 0 success, 1 a run failed or was interrupted (results
kept), 2 bad input (one line on stderr), 3 an internal error (one line; ``--debug`` shows the
traceback).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from typing import Any, NoReturn

from kneecosim import __version__
from kneecosim.errors import EXIT_USAGE, GuardedStdout, reported

#: Every sub-command: ``module:function`` that registers it, and its one-line help. ``kneecosim
#: --help`` (and a mistyped command) shows these lines without importing any command's module;
#: the command given is registered by its own function alone, so that ``kneecosim list`` does
#: not import what ``kneecosim run`` needs (the schema, numpy, the FMU runtime). The lines are
#: the registered parsers' own (tests/test_startup.py checks them).
COMMANDS: dict[str, tuple[str, str]] = {
    "build": (
        "kneecosim.app.commands:register_build",
        "build the kneecosim FMUs (only those out of date)",
    ),
    "run": ("kneecosim.app.commands:register_run", "run a co-simulation scenario"),
    "export-ssp": (
        "kneecosim.app.commands:register_export_ssp",
        "write a scenario as an SSP 1.0 package (SystemStructure.ssd + FMUs)",
    ),
    "sweep": (
        "kneecosim.app.commands:register_sweep",
        "run many co-simulations of a scenario with varied parameters (Dask)",
    ),
    "doctor": (
        "kneecosim.app.doctor:register",
        "check that an FMU runs in a host that is not Python (empty environment)",
    ),
    "geometry": (
        "kneecosim.tools.geometry:register",
        "refit the knee muscle geometry from an OpenSim model",
    ),
    "report": (
        "kneecosim.tools.report:register",
        "run every paper experiment and write DIR/index.html",
    ),
    "identify": (
        "kneecosim.tools.identify:register",
        "identify knee, orthosis or muscle parameters from measurements (docs/physics.md §6)",
    ),
    "list": (
        "kneecosim.tools.catalogue:register",
        "list the shipped scenarios and sweeps and the kneecosim FMUs",
    ),
    "info": (
        "kneecosim.tools.catalogue:register",
        "variables of an FMU, or components and connections of a scenario",
    ),
    "stream": (
        "kneecosim.tools.stream:register",
        "replay a recording (UCI, or a CSV with a time column) as a live LSL stream",
    ),
}

#: Further modules that add sub-commands with ``register(subparsers)``, imported every time
#: (a command listed in :data:`COMMANDS` instead is imported only when it is run).
COMMAND_MODULES: list[str] = []


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``kneecosim: error: ...``), like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"kneecosim: error: {message} (see '{self.prog} --help')\n")


def _register(sub: Any, target: str) -> None:
    module, _, function = target.partition(":")
    getattr(importlib.import_module(module), function)(sub)


def build_parser(command: str | None = "*") -> argparse.ArgumentParser:
    """The parser: every command registered (``"*"``), or only ``command`` (``None``: none),
    the others as their help line."""
    parser = _Parser(
        prog="kneecosim", description="FMI co-simulation of knee movement restoration."
    )
    parser.add_argument("--version", action="version", version=f"kneecosim {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an internal error"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    wanted = list(dict.fromkeys(t for n, (t, _) in COMMANDS.items() if command in ("*", n)))
    for target in wanted:
        _register(sub, target)
    if command != "*":
        for name, (_, text) in COMMANDS.items():
            if name not in sub.choices:
                sub.add_parser(name, help=text, add_help=False)
        # argparse lists the commands in the order they were added: the table's order
        sub._choices_actions.sort(key=lambda a: list(COMMANDS).index(a.dest))
    return parser


def _command(argv: list[str]) -> str | None:
    """The sub-command named on the line (the first word that is not an option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _stop_as_interrupt(signum: int, frame: Any) -> None:
    """SIGTERM / SIGHUP outside a run's own handling: as Ctrl-C (KeyboardInterrupt)."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the command line; never lets a Python traceback out unless ``--debug`` is given."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]  # accepted anywhere on the line
    if sys.stdout is None:  # started with stdout closed (>&-): nowhere to say what happened
        print("kneecosim: error: standard output is closed; give it a file or /dev/null",
              file=sys.stderr)  # fmt: skip
        return EXIT_USAGE
    if not isinstance(sys.stdout, GuardedStdout):
        sys.stdout = GuardedStdout(sys.stdout)
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):  # handled as Ctrl-C is
            if hasattr(signal, name):
                sig = getattr(signal, name)
                previous[sig] = signal.signal(sig, _stop_as_interrupt)
    try:
        return reported(lambda: _parse_and_dispatch(argv, debug), debug)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _parse_and_dispatch(argv: list[str], debug: bool) -> int:
    parser = build_parser(_command(argv))
    args = parser.parse_args(argv)
    args.debug = debug
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
