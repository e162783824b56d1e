"""The one errors module: what a user did wrong, and the exit status of each outcome.

A leaf (it imports nothing of kneecosim), so that every layer may raise :class:`UsageError`
without importing the app layer above it. The command line maps:

- 0 (:data:`EXIT_OK`): done (a run reached its stop time, or an FMU ended it normally);
- 1 (:data:`EXIT_FAILED`): a run failed or was interrupted (whole rows and a summary are kept);
- 2 (:data:`EXIT_USAGE`): bad input: :class:`UsageError` or a scenario's
  ``ScenarioError``, one line naming file, instance, variable and what is wrong;
- 3 (:data:`EXIT_INTERNAL`): anything else, a bug (``--debug`` shows the traceback).
"""

from __future__ import annotations

import errno
import os
import sys
import traceback
from collections.abc import Callable
from typing import Any

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERNAL = 0, 1, 2, 3


class UsageError(Exception):
    """Bad input from the user (an option, a file, a name): one line, exit status 2."""


#: Longest error line printed (characters): a message quoting a huge file is cut in the middle.
MAX_MESSAGE = 2000


def one_line(text: object) -> str:
    """``text`` on one line, cut in the middle beyond :data:`MAX_MESSAGE` characters."""
    line = " ".join(str(text).split())
    if len(line) > MAX_MESSAGE:
        cut = len(line) - MAX_MESSAGE
        line = (
            f"{line[: MAX_MESSAGE * 3 // 4]} [... {cut} characters cut; --debug shows all ...] "
            f"{line[-MAX_MESSAGE // 4 :]}"
        )
    return line


class GuardedStdout:
    """Standard output that cannot fail a finished command: a write error (``/dev/full``, a
    closed pipe) is kept, the rest of the output is dropped (fd 1 goes to /dev/null), and
    :func:`reported` turns it into one line on stderr and exit status 1."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self.failure: OSError | None = None

    def _failed(self, exc: OSError) -> None:
        if self.failure is None:  # without its traceback, which holds the writer's frames
            self.failure = OSError(exc.errno, exc.strerror)
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)  # what the stream still buffers goes nowhere, without error
            os.close(devnull)
        except OSError:
            pass

    def write(self, text: str) -> int:
        if self.failure is None:
            try:
                return self._stream.write(text)
            except OSError as exc:
                self._failed(exc)
        return len(text)

    def flush(self) -> None:
        if self.failure is None:
            try:
                self._stream.flush()
            except OSError as exc:
                self._failed(exc)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def stdout_failure() -> OSError | None:
    """The write error of a :class:`GuardedStdout` in ``sys.stdout``, if any."""
    try:
        sys.stdout.flush()
    except OSError:
        pass
    return getattr(sys.stdout, "failure", None)


def _bad_input() -> tuple[type[BaseException], ...]:
    """UsageError, and a scenario's ScenarioError once its module is loaded (none can be raised
    before): the schema (pydantic) is not imported for a command that reads no scenario."""
    base = sys.modules.get("kneecosim.orchestration.scenario.errors")
    return (UsageError,) if base is None else (UsageError, base.ScenarioError)


def reported(command: Callable[[], int], debug: bool) -> int:
    """``command()``'s exit status; its exceptions as one-line messages and exit statuses.

    Bad input (:class:`UsageError`, a scenario's ``ScenarioError``) exits 2; Ctrl-C 1; anything
    else is a bug: exit 3 (``debug`` prints the traceback).
    """
    try:
        code = command()
        failure = stdout_failure()
        if failure is not None:
            reason = failure.strerror or str(failure)
            print(f"kneecosim: error: cannot write to standard output: {reason}", file=sys.stderr)
            return code or EXIT_FAILED
        return code
    except _bad_input() as exc:
        print(f"kneecosim: error: {one_line(exc)}", file=sys.stderr)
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
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            return _internal(exc, debug)
        print(f"kneecosim: error: {exc.strerror} (a full disk: free space)", file=sys.stderr)
        return EXIT_FAILED
    except BaseException as exc:  # noqa: B036, BLE001 - fault boundary: the last line against tracebacks
        return _internal(exc, debug)


def _internal(exc: BaseException, debug: bool) -> int:
    if debug:
        traceback.print_exc()
    print(
        f"kneecosim: internal error: {type(exc).__name__}: {one_line(exc)} "
        "(rerun with --debug for the traceback)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL
