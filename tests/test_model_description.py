"""Every FMU `kneecosim build` makes has a complete, valid FMI 2.0 modelDescription.xml.

Built with the real builders (pythonfmu; the system C compiler for KneeJointC), checked with
fmpy's validator (XML schema, ModelStructure, units, start values) and against the adapters'
own Var declarations. Unit exponents are checked against an independent parse of the unit
strings, not against the table the build uses.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import pytest
from fmpy.validation import validate_fmu

from kneecosim.fmus.base import BlockAdapter, Var
from kneecosim.fmus.build import ADAPTERS, NATIVE_SOURCES, adapter_class, build_fmu
from kneecosim.fmus.model_description import complete_description
from kneecosim.fmus.native_fmu import NativeBuildError, find_compiler

NAMES = sorted(ADAPTERS)


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fmus")


def built(name: str, build_dir: Path) -> Path:
    if name in NATIVE_SOURCES and find_compiler() is None:
        pytest.skip("no C compiler on this machine: the native FMU cannot be built")
    try:
        return build_fmu(name, build_dir)
    except NativeBuildError as exc:  # a compiler that cannot build is a failure, not a skip
        pytest.fail(str(exc))


# -- an independent reading of the unit strings --------------------------------------------------
_SI = {  # symbol -> (base exponents, factor)
    "kg": ({"kg": 1}, 1.0),
    "m": ({"m": 1}, 1.0),
    "s": ({"s": 1}, 1.0),
    "A": ({"A": 1}, 1.0),
    "K": ({"K": 1}, 1.0),
    "mol": ({"mol": 1}, 1.0),
    "cd": ({"cd": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "mV": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1e-3),
}


def si_of(unit: str) -> tuple[dict[str, int], float]:
    """'N.m.s/rad' -> ({'kg': 1, 'm': 2, 's': -1, 'rad': -1}, 1.0)."""
    exps: dict[str, int] = {}
    factor = 1.0
    num, _, den = unit.partition("/")
    den = den.removeprefix("(").removesuffix(")")  # 1/(N.m): the whole product divides
    for sign, part in ((1, num), (-1, den)):
        for token in filter(None, part.split(".")):
            if token == "1":
                continue
            match = re.fullmatch(r"([A-Za-z]+)(-?\d*)", token)
            assert match, f"cannot read unit token {token!r} of {unit!r}"
            symbol, power = match.group(1), int(match.group(2) or 1)
            base, f = _SI[symbol]
            factor *= f ** (sign * power)
            for k, v in base.items():
                exps[k] = exps.get(k, 0) + sign * power * v
    return {k: v for k, v in exps.items() if v}, factor


def test_unit_reader_knows_the_textbook_cases():
    assert si_of("N.m") == ({"kg": 1, "m": 2, "s": -2}, 1.0)
    assert si_of("N.m.s/rad") == ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0)
    assert si_of("rad/s2") == ({"rad": 1, "s": -2}, 1.0)
    assert si_of("1") == ({}, 1.0)
    assert si_of("1/(N.m)") == ({"kg": -1, "m": -2, "s": 2}, 1.0)


# -- the built FMUs ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_reports_no_problem(name, build_dir):
    path = built(name, build_dir)
    assert validate_fmu(str(path)) == []


@pytest.mark.parametrize("name", NAMES)
def test_every_variable_has_a_unit_and_a_description(name, build_dir):
    md = fmpy.read_model_description(str(built(name, build_dir)))
    assert md.description and len(md.description) > 20
    # a Python FMU needs an installed Python (an execution environment outside the FMU)
    assert md.coSimulation.needsExecutionTool is (name not in NATIVE_SOURCES)
    # every block saves its state but a live one (a stream cannot go back in time)
    state = getattr(adapter_class(name), "FMU_STATE", True)
    assert md.coSimulation.canGetAndSetFMUstate is md.coSimulation.canSerializeFMUstate is state
    units = {u.name: u for u in md.unitDefinitions}
    declared = {v.name: v for v in adapter_class(name).VARIABLES}
    for v in md.modelVariables:
        assert v.description, f"{name}.{v.name} has no description"
        if v.type == "Real" and declared[v.name].unit != "":  # "": a live stream's channel
            assert v.unit, f"{name}.{v.name}: a Real without unit (dimensionless is '1')"
            assert v.unit in units, f"{name}.{v.name}: unit {v.unit} not in UnitDefinitions"
    for unit in units.values():
        exps, factor = si_of(unit.name)
        base = unit.baseUnit
        declared = {k: getattr(base, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")}
        assert {k: v for k, v in declared.items() if v} == exps, unit.name
        assert base.factor == pytest.approx(factor, rel=1e-15), unit.name


@pytest.mark.parametrize("name", NAMES)
def test_variables_match_the_adapter_declarations(name, build_dir):
    md = fmpy.read_model_description(str(built(name, build_dir)))
    declared = adapter_class(name).VARIABLES
    assert [v.name for v in md.modelVariables] == [v.name for v in declared]
    for sv, var in zip(md.modelVariables, declared):
        assert sv.causality == var.causality
        assert sv.variability == var.variability
        if var.kind == "real":
            assert sv.unit == (var.unit or None)  # "": no unit declared
            assert (None if sv.min is None else float(sv.min)) == var.min
            assert (None if sv.max is None else float(sv.max)) == var.max
        if var.causality == "output":
            assert sv.initial == "calculated" and sv.start is None
        elif var.kind == "real":
            assert float(sv.start) == float(var.start)  # exact: the start is written by repr


@pytest.mark.parametrize("name", NAMES)
def test_dependencies_and_initial_unknowns_match_depends_on(name, build_dir):
    path = built(name, build_dir)
    md = fmpy.read_model_description(str(path))
    declared = {v.name: v for v in adapter_class(name).VARIABLES}
    outputs = [v.name for v in adapter_class(name).VARIABLES if v.causality == "output"]
    assert [u.variable.name for u in md.outputs] == outputs
    for unknown in md.outputs:
        deps = unknown.dependencies
        assert deps is not None, f"{name}.{unknown.variable.name}: dependencies not declared"
        wanted = declared[unknown.variable.name].depends_on
        assert sorted(d.name for d in deps) == sorted(set(wanted))
        assert all(d.causality == "input" for d in deps)
        assert unknown.dependenciesKind in (None, [], ["dependent"] * len(deps))
    # InitialUnknowns (CS): exactly the outputs with initial="calculated"/"approx", in order
    calculated = [
        v.name for v in md.modelVariables if v.causality == "output" and v.initial != "exact"
    ]
    assert [u.variable.name for u in md.initialUnknowns] == calculated
    # and the XML lists the dependency indices in ascending order
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for unknown in root.iterfind("ModelStructure/Outputs/Unknown"):
        indices = [int(i) for i in unknown.get("dependencies").split()]
        assert indices == sorted(indices)


def test_a_state_output_declares_no_feedthrough(build_dir):
    """The knee's phi is a state: it depends on no input (masters rely on this for loops)."""
    md = fmpy.read_model_description(str(built("KneeJoint", build_dir)))
    deps = {u.variable.name: u.dependencies for u in md.outputs}
    assert deps == {"phi": [], "dphi": []}


# -- the build refuses what it cannot declare ----------------------------------------------------
class _Bad(BlockAdapter):
    MODEL_DESCRIPTION = "test adapter"
    VARIABLES = (
        Var("u", "input", 0.0, "N.m", "an input"),
        Var("y", "output", 0.0, "furlong/fortnight", "an output in a unit nobody defined"),
    )


class _BadDependency(BlockAdapter):
    MODEL_DESCRIPTION = "test adapter"
    VARIABLES = (
        Var("u", "input", 0.0, "N.m", "an input"),
        Var("y", "output", 0.0, "N.m", "depends on a misspelt input", depends_on=("uu",)),
    )


@pytest.mark.parametrize("cls, message", [(_Bad, "not in UNITS"), (_BadDependency, "not inputs")])
def test_complete_description_rejects_undeclarable_adapters(cls, message):
    xml = ET.tostring(cls(instance_name="x").to_xml({}), encoding="UTF-8")
    with pytest.raises(ValueError, match=message):
        complete_description(xml, cls)
