"""Shared fixtures: the kneecosim FMUs are built once per test session (into a temp folder)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    """Where ``kneecosim build`` puts FMUs; built on demand by the resolver below."""
    from kneecosim.fmus.build import default_build_dir

    return default_build_dir()


@pytest.fixture(scope="session")
def resolve(fmu_dir):
    """The CLI's FMU resolver: a kneecosim FMU name -> a built, up-to-date .fmu."""
    from kneecosim.app.resolve import fmu_resolver

    return fmu_resolver(fmu_dir)
