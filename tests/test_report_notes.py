"""No hand-typed result in a note: a case's note names the run's metrics by key (``{metric}``,
filled in when the report renders it), and every other number in it is a citation (eq., Table,
Fig., section) or a value the files declare (the scenario's own inputs, models/parameters.py).
A number that no metric produced and no file declares fails."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from kneecosim.orchestration.scenario.schema import load_scenario
from kneecosim.tools.report.checks import NOTE_METRIC, fill_note
from kneecosim.tools.report.rows_aan import AAN_PAPER_GAINS, lambda_note

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((REPO / "scenarios").glob("*.toml"))
NUMBER = re.compile(r"(?<![\w.])\d+(?:\.\d+)?(?:e[-+]?\d+)?")
CITATION = re.compile(
    r"(?:eqs?\.\s*|Appendix\s+)?\(\d+\)(?:\s*-\s*\(\d+\))?"
    r"|(?:Tables?|Figs?\.|sections?|§)\s*\d+(?:\s*[-,]\s*\d+)*"
)


def _declared(path: Path) -> set[float]:
    """Every number the scenario file states outside its notes, and models/parameters.py's."""
    text = re.sub(r'note = ".*"', "", path.read_text(encoding="utf-8"))
    text += (REPO / "models" / "parameters.py").read_text(encoding="utf-8")
    return {float(n) for n in NUMBER.findall(text)}


def hand_typed(note: str, metrics: set[str], declared: set[float]) -> list[str]:
    """The numbers of ``note`` that are neither a metric, a citation nor a declared value."""
    unknown = [m for m in NOTE_METRIC.findall(note) if m not in metrics]
    text = CITATION.sub(" ", NOTE_METRIC.sub(" ", note))
    found = []
    for n in NUMBER.findall(text):
        digits = len(n.split(".")[1]) if "." in n else 0
        if not any(round(v, digits) == float(n) for v in declared):
            found.append(n)
    return unknown + found


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_case_notes_hold_no_hand_typed_results(path):
    scenario = load_scenario(path)
    metrics = {m.name for m in scenario.metrics}
    declared = _declared(path)
    for case in scenario.cases:
        if case.note:
            assert hand_typed(case.note, metrics, declared) == [], (path.stem, case.name)


def test_a_typed_result_is_caught_and_a_metric_is_filled_in():
    declared = {40.0, 0.16}
    assert hand_typed("lambda falls to 10.6 with K2 = 0.16", {"min_lambda_1"}, declared) == ["10.6"]
    assert hand_typed("lambda falls to {min_lambda_1}, eq. (11)", {"min_lambda_1"}, declared) == []
    assert hand_typed("{no_such_metric}", {"min_lambda_1"}, declared) == ["no_such_metric"]
    assert fill_note("min {min_lambda_1}", {"min_lambda_1": 10.6456}) == "min 10.6"


def test_lambda_note_is_computed_from_eq11():
    """The note's lambda values follow the gains (eq. (11) evaluated, not typed)."""
    text = lambda_note(AAN_PAPER_GAINS)
    other = lambda_note({**AAN_PAPER_GAINS, "K2": 0.5})
    assert text != other and "lambda0 = 40" in text
