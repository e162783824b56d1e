"""The OpenSim model the geometry tests refit (shipped in tests/data/opensim, CC BY 3.0), and
the rule for when OpenSim may be missing: only where the test extra cannot install it."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import pytest

OSIM = Path(__file__).resolve().parent / "data" / "opensim" / "gait2392_thelen2003muscle.osim"


def opensim_wheel_exists() -> bool:
    """True where the test extra installs OpenSim (its wheels: CPython 3.11 on x86_64)."""
    return sys.version_info[:2] == (3, 11) and platform.machine().lower() in ("x86_64", "amd64")


def require_opensim():
    """The opensim module; a skip only where no wheel exists, else a missing one fails."""
    try:
        import opensim
    except ImportError as exc:
        if opensim_wheel_exists():
            pytest.fail(f"opensim is in the test extra for this Python but not importable: {exc}")
        here = f"Python {platform.python_version()} on {platform.machine()}"
        pytest.skip(f"no OpenSim wheel for {here}")
    return opensim
