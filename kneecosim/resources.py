"""Files shipped inside the kneecosim package, found through importlib.resources.

The scenario and sweep files are package data (``kneecosim.data.scenarios`` and
``kneecosim.data.sweeps``, mapped from the repository's ``scenarios/`` and ``sweeps/`` in
pyproject.toml), so an installed wheel finds them from any working directory, exactly as an
editable install or a clone does. Nothing here works out paths from the repository layout.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

SCENARIOS_PACKAGE = "kneecosim.data.scenarios"
SWEEPS_PACKAGE = "kneecosim.data.sweeps"


def _package_dir(package: str) -> Path:
    """The folder of a data package on the file system.

    Parameters
    ----------
    package
        Dotted name of a kneecosim data package.

    Returns
    -------
    Path
        Its folder. kneecosim is never installed zipped (the FMU builder needs real files), so
        the resource is a real directory.
    """
    root = files(package)
    path = Path(str(root))
    if not path.is_dir():
        raise RuntimeError(f"{package} is not on the file system ({root!r}); reinstall kneecosim")
    return path


def scenarios_dir() -> Path:
    """Folder of the shipped scenario files (``*.toml``)."""
    return _package_dir(SCENARIOS_PACKAGE)


def sweeps_dir() -> Path:
    """Folder of the shipped sweep files (``*.toml``)."""
    return _package_dir(SWEEPS_PACKAGE)


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenarios by name (file stem), sorted: ``{"fes_step": .../fes_step.toml, ...}``."""
    return {p.stem: p for p in sorted(scenarios_dir().glob("*.toml"))}


def shipped_sweeps() -> dict[str, Path]:
    """Shipped sweeps by name (file stem), sorted."""
    return {p.stem: p for p in sorted(sweeps_dir().glob("*.toml"))}
