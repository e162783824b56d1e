"""One schema for every file a user writes: scenario, sweep, --params, SSP annotation.

Each class of silent wrong answer and each misspelling must be refused
with exit status 2 and one line naming the file and the path in it, before the first FMU step;
no generated document may ever give exit 3 (an internal error).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kneecosim.cli import main
from kneecosim.orchestration.scenario.format_doc import reference
from kneecosim.orchestration.scenario.metric_tables import Criterion, Metric
from kneecosim.orchestration.scenario.schema import (
    Scenario,
    ScenarioError,
    apply_overrides,
    load_scenario,
    scenario_from_dict,
    with_stop_time,
)
from kneecosim.orchestration.scenario.tables import Case, Component, Panel, Simulation
from kneecosim.orchestration.sweep.schema import load_sweep

REPO = Path(__file__).resolve().parent.parent

KNEE = """\
record = ["knee.phi"]

[simulation]
stop_time = 0.1
step = 0.01

[components.knee]
fmu = "KneeJoint"

[[metrics]]
name = "peak"
kind = "max"
signal = "knee.phi"

[[criteria]]
metric = "peak"
max = 3.0
"""

#: (what, edit of KNEE as (old, new) or an appended text, substrings of the error line)
BAD: list[tuple[str, tuple[str, str] | str, tuple[str, ...]]] = [
    ("criterion bound misspelt", ("max = 3.0", "maximum = 3.0"), ("criteria[0].maximum",)),
    ("criterion without a bound", ("max = 3.0", ""), ("needs min or max",)),
    (
        "metric key misspelt",
        ('signal = "knee.phi"\n\n', 'signal = "knee.phi"\nstrat = 1.0\n\n'),
        ("metrics[0].strat: unknown key",),
    ),
    (
        "criterion on a misspelt metric",
        ('metric = "peak"', 'metric = "peek"'),
        ("criteria[0].metric: no metric 'peek'",),
    ),
    (
        "plot signal misspelt",
        '[[plot.panels]]\nsignals = ["knee.phii"]\n',
        ("plot.panels[0].signals: 'knee.phii' is not recorded",),
    ),
    (
        "metric signal not recorded",
        ('signal = "knee.phi"', 'signal = "knee.dphi"'),
        ("metrics[0].signal: 'knee.dphi'",),
    ),
    (
        "order lists a component twice",
        ("step = 0.01\n", 'step = 0.01\norder = ["knee", "knee"]\n'),
        ("simulation.order lists knee twice",),
    ),
    (
        "component step overshoots the stop time",
        ('fmu = "KneeJoint"', 'fmu = "KneeJoint"\nstep = 0.03'),
        ("components.knee.step 0.03 s does not divide the run",),
    ),
    (
        "output interval misses the stop time",
        ("step = 0.01\n", "step = 0.01\noutput_interval = 0.03\n"),
        ("simulation.output_interval 0.03 s",),
    ),
    (
        "event after the stop time",
        '[[events]]\ntime = 0.5\nset = { "knee.tau_muscle" = 1.0 }\n',
        ("event at t=0.5 s is outside the run",),
    ),
    (
        "duplicate case names",
        '[[cases]]\nname = "a"\n[[cases]]\nname = "a"\n',
        ("cases[1].name: case 'a' is declared twice",),
    ),
    ("empty case name", '[[cases]]\nname = ""\n', ("cases[0].name",)),
    ("case name climbing out of --out", '[[cases]]\nname = "../escaped"\n', ("cases[0].name",)),
    ("absolute case name", '[[cases]]\nname = "/tmp/escaped"\n', ("cases[0].name",)),
    (
        "simulation name climbing out",
        ("step = 0.01\n", 'step = 0.01\nname = "../../x"\n'),
        ("simulation.name",),
    ),
    (
        "instance name with a comma",
        ("[components.knee]", '[components."kn,ee"]'),
        ("instance name 'kn,ee' contains ','",),
    ),
    (
        "instance name with a quote",
        ("[components.knee]", "[components.'kn\"ee']"),
        ("instance name",),
    ),
    (
        "instance name with a newline",
        ("[components.knee]", '[components."kn\\nee"]'),
        ("instance name",),
    ),
    ("a list where a string is expected", ('kind = "max"', 'kind = ["max"]'), ("metrics[0].kind",)),
    (
        "order entry a list",
        ("step = 0.01\n", 'step = 0.01\norder = [["knee"]]\n'),
        ("simulation.order[0]",),
    ),
    (
        "stop 1e300 with step 1e-10",
        ("stop_time = 0.1\nstep = 0.01", "stop_time = 1e300\nstep = 1e-10"),
        ("must be a whole number",),
    ),
    ("step 5e-324", ("step = 0.01", "step = 5e-324"), ("must be a whole number",)),
    (
        "deep nesting",
        ("[components.knee]", "x = " + "[" * 3000 + "]" * 3000 + "\n[components.knee]"),
        ("nested too deeply",),
    ),
    (
        "extension case without a note",
        '[[cases]]\nname = "a"\nlaw = "extension"\n',
        ("needs a note",),
    ),
    (
        "criterion source citing an issue",
        ("max = 3.0", 'max = 3.0\nsource = "see issue #2"'),
        ("criteria[0].source",),
    ),
]


def _text(edit: tuple[str, str] | str) -> str:
    if isinstance(edit, str):
        return KNEE + edit
    old, new = edit
    assert old in KNEE, old
    return KNEE.replace(old, new, 1)


@pytest.mark.parametrize("what, edit, expect", BAD, ids=[b[0] for b in BAD])
def test_each_class_exits_2_before_the_first_step(what, edit, expect, tmp_path, capsys, resolve):
    resolve("KneeJoint")  # built once: the run could step if the check were missing
    path = tmp_path / "s.toml"
    path.write_text(_text(edit), encoding="utf-8")
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    line = capsys.readouterr().err.strip()
    assert code == 2, line
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert str(path) in line
    for text in expect:
        assert text in line, line
    assert not list(out.rglob("results.csv")), "an FMU stepped before the check"
    assert not (tmp_path / "escaped").exists()


def test_the_base_document_runs(tmp_path, capsys, resolve):
    """The BAD edits fail because of the edit: the unedited file runs and passes."""
    resolve("KneeJoint")
    path = tmp_path / "s.toml"
    path.write_text(KNEE, encoding="utf-8")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "results.csv").exists()


def test_signals_of_a_scenario_without_record_are_checked_after_loading(tmp_path, capsys, resolve):
    resolve("KneeJoint")
    text = (
        KNEE.replace('record = ["knee.phi"]\n', "") + '[[plot.panels]]\nsignals = ["knee.phii"]\n'
    )
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "plot.panels[0].signals: 'knee.phii' is not recorded" in capsys.readouterr().err
    assert not (tmp_path / "out" / "results.csv").exists()


def test_stop_time_option_overflow_is_bad_input(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(KNEE.replace("KneeJoint", "NoSuchFmu"), encoding="utf-8")
    assert main(["run", str(path), "--stop-time", "1e308", "--out", str(tmp_path / "o")]) == 2
    assert "--stop-time 1e+308" in capsys.readouterr().err


def test_validation_returns_new_frozen_objects():
    sc = scenario_from_dict(
        {"components": {"knee": {"fmu": "KneeJoint", "parameters": {"J": 1.0}}}}
    )
    changed = apply_overrides(sc, {"knee.J": 2.0})
    assert sc.components["knee"].parameters == {"J": 1.0}
    assert changed.components["knee"].parameters == {"J": 2.0}
    with pytest.raises(ValueError):
        sc.components = {}  # frozen
    shorter = with_stop_time(sc, 5.0)
    assert (sc.stop_time, shorter.stop_time) == (10.0, 5.0)
    with pytest.raises(ScenarioError, match="--stop-time 0.0"):
        with_stop_time(sc, 0.0)


def test_every_repository_scenario_and_sweep_validates():
    for path in sorted((REPO / "scenarios").glob("*.toml")):
        load_scenario(path)
    for path in sorted((REPO / "sweeps").glob("*.toml")):
        load_sweep(path)


def test_the_format_reference_is_generated_from_the_schema():
    current = (REPO / "docs" / "scenario_format.md").read_text(encoding="utf-8")
    assert current == reference(), (
        "docs/scenario_format.md is stale: python -m kneecosim.orchestration.scenario.format_doc "
        "docs/scenario_format.md"
    )
    assert "`strat`" not in current and "| `band` |" in current


# -- sweep, params and SSP files ----------------------------------------------------------------
SWEEP_BAD = [
    ('name = "../out"', "sweep.name"),
    ("samples = true", "sweep.samples"),
    ('samples = "5"', "sweep.samples"),
    ("samples = 1000000000", "sweep.samples"),
    ('isolation = "thread"', "sweep.isolation"),
]


@pytest.mark.parametrize("line, expect", SWEEP_BAD)
def test_bad_sweep_tables_exit_2(line, expect, tmp_path, capsys):
    path = tmp_path / "sw.toml"
    path.write_text(f'[sweep]\nbase = "b.toml"\nseed = 1\n{line}\n', encoding="utf-8")
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert expect in err and str(path) in err


@pytest.mark.parametrize(
    "body, expect",
    [
        ("parameters = 5\n[sweep]\nbase = 'b.toml'\n", "parameters: must be a list"),
        ("[sweep]\nbase = 'b.toml'\n[figure]\npercentiles = ['5', '95']\n", "figure.percentiles"),
        (
            "[sweep]\nbase = 'b.toml'\n[[metrics]]\nname = 'm'\nkind = 'max'\n"
            "signal = 'a.b'\nscale = 'abc'\n",
            "metrics[0].scale",
        ),
    ],
)
def test_malformed_sweep_files_exit_2(body, expect, tmp_path, capsys):
    path = tmp_path / "sw.toml"
    path.write_text(body, encoding="utf-8")
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert expect in capsys.readouterr().err


@pytest.mark.parametrize(
    "body, expect",
    [
        ('"knee.J" = [1, 2]', "knee.J"),
        ('"nope.J" = 1.0', "no"),
        ("[knee]\nJ = { a = 1 }", "knee.J"),
        ("x = " + "[" * 3000 + "]" * 3000, "nested too deeply"),
    ],
)
def test_bad_params_files_exit_2(body, expect, tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text(KNEE, encoding="utf-8")
    params = tmp_path / "p.toml"
    params.write_text(body + "\n", encoding="utf-8")
    assert main(["run", str(scenario), "--params", str(params), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(params) in err and expect in err, err


def _ssp(path: Path, annotation: str, names=("a",), root_name="sys") -> Path:
    components = "".join(f'<ssd:Component name="{n}" source="resources/a.fmu"/>' for n in names)
    ssd = (
        '<?xml version="1.0"?>'
        '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
        'SystemStructureDescription" xmlns:ssc="http://ssp-standard.org/SSP1/'
        f'SystemStructureCommon" xmlns:kc="urn:kneecosim:ssp:1" version="1.0" name="{root_name}">'
        f'<ssd:System name="sys"><ssd:Elements>{components}</ssd:Elements></ssd:System>'
        '<ssd:Annotations><ssc:Annotation type="org.kneecosim.scenario">'
        f'<kc:Scenario format="json">{annotation}</kc:Scenario></ssc:Annotation></ssd:Annotations>'
        "</ssd:SystemStructureDescription>"
    )
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.writestr("resources/a.fmu", b"not an fmu")
    return path


@pytest.mark.parametrize(
    "annotation, names, root, expect",
    [
        (json.dumps({"simulation": {"name": "../../escaped"}}), ("a",), "sys", "simulation.name"),
        (json.dumps({"cases": [{"name": "/tmp/escaped"}]}), ("a",), "sys", "cases[0].name"),
        ("{not json", ("a",), "sys", "not valid JSON"),
        (json.dumps({"simulation": {"stop_time": "abc"}}), ("a",), "sys", "simulation.stop_time"),
        (
            json.dumps({"metrics": [{"name": "m", "kind": "max", "signal": "a.x", "strat": 1}]}),
            ("a",),
            "sys",
            "metrics[0].strat",
        ),
        ("{}", ("a", "a"), "sys", "two components are named 'a'"),
        ("{}", ("a",), "../up", "simulation.name"),
    ],
)
def test_bad_ssp_annotations_exit_2(annotation, names, root, expect, tmp_path, capsys):
    path = _ssp(tmp_path / "x.ssp", annotation, names, root)
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert expect in err, err
    assert not (tmp_path / "escaped").exists()


# -- generated documents --------------------------------------------------------------------------
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["knee.phi", "a.b", "../x", "/etc", "max", "ratio", "a,b", ""]),
)
#: every key of the scenario schema's tables, and a misspelling
_keys = st.sampled_from(
    sorted(
        {key for model in (Scenario, Simulation, Component, Metric, Criterion, Panel, Case)
         for key in model.model_fields}
        | {"set", "knee", "strat", "runs", "comparisons", "experiments"}
    )
)  # fmt: skip
_values = st.recursive(
    _scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(_keys, inner, max_size=5),
    max_leaves=30,
)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_keys, _values, max_size=8))
def test_generated_scenario_documents_never_give_an_internal_error(document):
    try:
        scenario_from_dict(document)
    except ScenarioError as exc:
        assert "\n" not in str(exc)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_mutated_scenario_files_never_exit_3(data, tmp_path_factory):
    text = KNEE.replace("KneeJoint", "NoSuchFmu")  # never steps: resolution fails last
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 8)))
        text = text[:i] + data.draw(st.text(max_size=6)) + text[j:]
    folder = tmp_path_factory.mktemp("mut")
    path = folder / "s.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["run", str(path), "--out", str(folder / "o")]) == 2


def test_sweep_out_being_a_file_exits_2(tmp_path, capsys):
    (tmp_path / "b.toml").write_text(KNEE, encoding="utf-8")
    path = tmp_path / "sw.toml"
    path.write_text('[sweep]\nbase = "b.toml"\n', encoding="utf-8")
    taken = tmp_path / "taken"
    taken.write_text("a file")
    assert main(["sweep", str(path), "--out", str(taken), "--workers", "0"]) == 2
    assert "--out" in capsys.readouterr().err and taken.read_text() == "a file"
