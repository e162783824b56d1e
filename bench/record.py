"""Keep what a bench script prints in ``bench/results/<script>.txt``, with its provenance.

The docs quote no measured figure themselves: they link to these files. Each file starts with
the date (UTC), the commit (``git describe --dirty``: a run from uncommitted files says so), the
exact command, the machine (cores, load average before and after) and the versions of the
packages a figure depends on, then everything the script printed, then its exit status. A run
stopped by Ctrl-C or an exception writes nothing, so a file always holds one whole run.

Use it around a script's ``main``::

    if __name__ == "__main__":
        with recorded(__file__):
            sys.exit(main())
"""

from __future__ import annotations

import contextlib
import datetime
import importlib.metadata
import io
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
VERSIONS = ("kneecosim", "numpy", "scipy", "fmpy", "pythonfmu", "daqp", "control", "libcosimpy")


class _Tee(io.TextIOBase):
    """A text stream that writes to the terminal and keeps a copy."""

    def __init__(self, terminal: io.TextIOBase) -> None:
        self.terminal = terminal
        self.copy = io.StringIO()

    def write(self, text: str) -> int:
        self.terminal.write(text)
        return self.copy.write(text)

    def flush(self) -> None:
        self.terminal.flush()


def _commit() -> str:
    result = subprocess.run(
        ["git", "-C", str(RESULTS.parent), "describe", "--always", "--dirty", "--abbrev=12"],
        capture_output=True,
        text=True,
        check=False,
    )
    return result.stdout.strip() or "unknown"


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _versions() -> str:
    found = []
    for name in VERSIONS:
        try:
            found.append(f"{name} {importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            found.append(f"{name} (not installed)")
    return ", ".join(found)


def provenance(script: str) -> list[str]:
    """The lines that head a results file: date, commit, command, machine and versions.

    Parameters
    ----------
    script : str
        The running script's ``__file__``.

    Returns
    -------
    list of str
        One line each, without newlines.
    """
    started = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = shlex.join(["python", f"bench/{Path(script).name}", *sys.argv[1:]])
    return [
        f"date: {started}",
        f"commit: {_commit()}",
        f"command: {command}",
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, load average at start {_load()}",
        f"versions: {_versions()}",
    ]


@contextlib.contextmanager
def recorded(script: str) -> Iterator[None]:
    """Tee stdout into ``bench/results/<script stem>.txt``, headed by :func:`provenance`.

    Parameters
    ----------
    script : str
        The running script's ``__file__``; its stem names the results file.
    """
    header = [*provenance(script), ""]
    tee = _Tee(sys.stdout)

    def write(status: object) -> None:
        RESULTS.mkdir(exist_ok=True)
        footer = [f"load average at end {_load()}", f"exit status: {status}", ""]
        text = "\n".join(header) + tee.copy.getvalue() + "\n" + "\n".join(footer)
        (RESULTS / f"{Path(script).stem}.txt").write_text(text)

    with contextlib.redirect_stdout(tee):
        try:
            yield
        except SystemExit as stop:
            write(stop.code if stop.code is not None else 0)
            raise
        write(0)
