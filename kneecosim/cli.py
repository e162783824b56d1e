"""``kneecosim`` command line: build the FMUs, run scenarios, and the commands other modules add.

Exit status (:mod:`kneecosim.errors`): 0 success, 1 a run failed or was interrupted (results
kept), 2 bad input (one line on stderr), 3 an internal error (one line; ``--debug`` shows the
traceback).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from typing import NoReturn

from kneecosim import __version__
from kneecosim.app.commands import (
    register_build,
    register_export_ssp,
    register_run,
    register_sweep,
)
from kneecosim.errors import EXIT_FAILED, EXIT_INTERNAL, EXIT_USAGE, UsageError
from kneecosim.orchestration.scenario import ScenarioError

#: Modules that add sub-commands with ``register(subparsers)``.
COMMAND_MODULES: list[str] = [
    "kneecosim.orchestration.doctor",
    "kneecosim.tools.geometry",
    "kneecosim.tools.report",
    "kneecosim.tools.identify",
    "kneecosim.tools.catalogue",
]

#: Bad input: one line, exit status 2. Nothing else is (a KeyError, TypeError ... is a bug).
BAD_INPUT = (ScenarioError, UsageError)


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


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> int:
    """Run the command line; never lets a Python traceback out unless ``--debug`` is given."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]  # accepted anywhere on the line
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        args.debug = debug
        return int(args.func(args) or 0)
    except BAD_INPUT as exc:
        print(f"kneecosim: error: {_one_line(exc)}", file=sys.stderr)
        if debug:
            traceback.print_exc()
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("kneecosim: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except SystemExit as exc:  # argparse: --help, --version, usage errors
        return exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    except BrokenPipeError:  # e.g. `kneecosim ... | head`
        return EXIT_FAILED
    except BaseException as exc:  # noqa: B036 - fault boundary: the last line against tracebacks
        if debug:
            traceback.print_exc()
        print(
            f"kneecosim: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
