"""FMU resolution: a scenario's ``fmu = "KneeJoint"`` (a kneecosim FMU by name) to a built file.

The app layer's job, not the master's: orchestration gets a resolver function and never names a
block.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from kneecosim.errors import UsageError


def fmu_resolver(
    build_dir: Path | None = None, force: bool = False, fmi_version: str = "2.0"
) -> Callable[[str], Path]:
    """A resolver: kneecosim FMU name -> built ``.fmu``, built when missing or stale.

    Parameters
    ----------
    build_dir
        Where the FMUs are built (default: ``kneecosim.fmus.build.default_build_dir()``).
    force
        Rebuild even if up to date.
    fmi_version
        FMI version of the FMUs built by name ("2.0" or "3.0"; FMI 3.0 in ``<build_dir>/fmi3/``).

    Returns
    -------
    Callable[[str], Path]
        ``resolve(name)``; an unknown name raises :class:`ScenarioError` listing the known ones.
    """
    from kneecosim.fmus.build import ADAPTERS, build_fmu

    check_build_dir(build_dir)

    def resolve(name: str) -> Path:
        if name not in ADAPTERS:
            from kneecosim.orchestration.scenario.errors import ScenarioError

            raise ScenarioError(
                f"unknown FMU '{name}': not a kneecosim FMU ({', '.join(sorted(ADAPTERS))}) "
                "and not a path to a .fmu file"
            )
        return build_fmu(name, build_dir, force, fmi_version)

    resolve.build_dir = build_dir  # the compiled stepping kernel is built there too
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


def known_fmus() -> list[str]:
    """Names of the kneecosim FMUs, sorted."""
    from kneecosim.fmus.build import ADAPTERS

    return sorted(ADAPTERS)
