"""Every claim of the report can be turned by physics: its ``falsified_by`` perturbation (a
weaker gain, a heavier shank, a frictionless drive, ...) re-run, and the claim graded again
with the perturbed case's metrics, gives another verdict. Runs through the native twins (the
same numbers as the Python FMUs) and the compiled stepping kernel."""

from __future__ import annotations

from pathlib import Path

import pytest

from kneecosim.resources import scenarios_dir
from kneecosim.tools.report.claims import (
    VERDICTS,
    claim_specs,
    evaluate_claims,
    interval,
    runs_claims_read,
)
from kneecosim.tools.report.registry import load_registry
from kneecosim.tools.report.run import ReportContext, Results, execute_run


@pytest.fixture(scope="module")
def graded(resolve, tmp_path_factory) -> list[dict]:
    out = tmp_path_factory.mktemp("claims")
    folder = Path(scenarios_dir())
    registry = load_registry(folder)
    ctx = ReportContext(Results(), registry, resolve, folder, 1)
    every = {e.key for e in registry.experiments}
    for name in runs_claims_read(claim_specs(ctx, every)):
        ctx.results.runs[name] = execute_run(registry.runs[name], ctx, out, False, native=True)
    return evaluate_claims(ctx, every, out / "claims", lambda s: None, scans=False)


@pytest.mark.slow
def test_every_claims_perturbation_turns_its_verdict(graded):
    assert len(graded) >= 20
    keys = {"experiment", "figure", "statement", "paper", "ours", "tolerance"}
    keys |= {"tolerance_source", "law", "verdict", "falsified_by", "fragility"}
    for claim in graded:
        assert keys <= set(claim), claim["name"]
        assert claim["verdict"] in VERDICTS
        turned = claim["falsified_by"]
        assert turned["verdict"] != claim["verdict"], (claim["name"], turned["perturbation"])
        assert turned["turns_verdict"]


@pytest.mark.slow
def test_paper_law_verdicts_are_what_the_physics_gives(graded):
    """The gravity mismatches of Fig. 16 leave the paper's law (no integral action) off
    45 deg: not reproduced; the Fig. 14 contrast needs the reference-trajectory extension."""
    by = {c["name"]: c for c in graded}
    assert by["fig16_mass"]["verdict"] == by["fig16_cog"]["verdict"] == "not_reproduced"
    assert by["fig16_inertia_viscosity"]["verdict"] == "reproduced"
    assert by["fig14_mpc_no_saturation"]["law"] in ("paper", "extension")


def test_fragility_interval_and_knife_edge():
    points = {0.6: False, 0.7: True, 0.75: True, 0.8: True, 0.9: False}
    found = interval("motor.gear_efficiency", 0.75, points)
    assert (found["holds_from"], found["holds_to"]) == (0.7, 0.8)
    assert found["knife_edge"] is True  # 0.8 < 0.75 * 1.1
    wide = interval("p", 1.0, {0.5: True, 0.9: True, 1.0: True, 1.2: True})
    assert (wide["holds_from"], wide["holds_to"], wide["knife_edge"]) == (0.5, 1.2, False)
    none = interval("p", 1.0, {0.5: True, 1.0: False, 1.5: True})
    assert none["holds_from"] is None and none["knife_edge"] is True
