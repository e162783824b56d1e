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
from kneecosim.app.commands import (
    register_build,
    register_export_ssp,
    register_run,
    register_sweep,
)
from kneecosim.errors import EXIT_USAGE, reported

#: Modules that add sub-commands with ``register(subparsers)``.
COMMAND_MODULES: list[str] = [
    "kneecosim.app.doctor",
    "kneecosim.tools.geometry",
    "kneecosim.tools.report",
    "kneecosim.tools.identify",
    "kneecosim.tools.catalogue",
    "kneecosim.tools.stream",
]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``kneecosim: error: ...``), like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"kneecosim: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="kneecosim", description="FMI co-simulation of knee movement restoration."
    )
    parser.add_argument("--version", action="version", version=f"kneecosim {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an internal error"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    register_build(sub)
    register_run(sub)
    register_export_ssp(sub)
    register_sweep(sub)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _stop_as_interrupt(signum: int, frame: Any) -> None:
    """SIGTERM / SIGHUP outside a run's own handling: as Ctrl-C (KeyboardInterrupt)."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the command line; never lets a Python traceback out unless ``--debug`` is given."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]  # accepted anywhere on the line
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):  # handled as Ctrl-C is (issue 13 item 5)
            if hasattr(signal, name):
                sig = getattr(signal, name)
                previous[sig] = signal.signal(sig, _stop_as_interrupt)
    try:
        return reported(lambda: _parse_and_dispatch(argv, debug), debug)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _parse_and_dispatch(argv: list[str], debug: bool) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.debug = debug
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
