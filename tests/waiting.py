"""Waiting for what a test needs to have happened (rows written, a run under way), never for a
fixed time: a fixed sleep is too short on a loaded machine and too long on a quiet one."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path


def rows_written(results: Path) -> int:
    """The number of whole data rows in a results.csv being written (0 before it exists)."""
    try:
        data = results.read_bytes()
    except FileNotFoundError:
        return 0
    return max(data.count(b"\n") - 1, 0)


def wait_for(
    happened: Callable[[], bool], what: str, proc: subprocess.Popen, timeout: float = 120.0
) -> None:
    """Return once ``happened()`` is true; fail if ``proc`` ends first or ``timeout`` s pass.

    On a failure ``proc`` is killed, so no process outlives the test.
    """
    deadline = time.monotonic() + timeout
    while not happened():
        if proc.poll() is not None:
            _, stderr = proc.communicate()
            raise AssertionError(f"the process ended ({proc.returncode}) before {what}: {stderr}")
        if time.monotonic() > deadline:
            proc.kill()
            proc.communicate()
            raise AssertionError(f"no {what} within {timeout} s")
        time.sleep(0.02)
