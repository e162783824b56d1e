"""Complete the modelDescription.xml that pythonfmu writes, from the adapters' own declarations.

pythonfmu writes a bare description. After each build this adds, from the same :class:`Var` list
the adapter registers: ``UnitDefinitions`` (SI base-unit exponents), each variable's unit and
min/max, exact Real start values (``repr``; pythonfmu writes 16 significant digits, which does not
always round-trip), the output dependencies and ``InitialUnknowns`` in ``ModelStructure`` (a state
output depends on no input), a ``DefaultExperiment`` step and the model description. The
capability flags are the builder's (``fmus/build.py``). One source of truth: the XML cannot
drift from the adapter.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from kneecosim.fmus.base import DIMENSIONLESS, BlockAdapter

#: SI base-unit exponents of every unit the adapters use (FMI 2.0 BaseUnit attributes).
UNITS: dict[str, dict[str, int]] = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "Hz": {"s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "mV": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "W": {"kg": 1, "m": 2, "s": -3},
    "1/rad": {"rad": -1},
    "1/(N.m)": {"kg": -1, "m": -2, "s": 2},
}
_FACTORS = {"mV": 1e-3}
DIMENSIONLESS_UNIT = DIMENSIONLESS


#: Elements that precede DefaultExperiment in an FMI 2.0 modelDescription (schema order).
_BEFORE_DEFAULT_EXPERIMENT = (
    "ModelExchange",
    "CoSimulation",
    "UnitDefinitions",
    "TypeDefinitions",
    "LogCategories",
)


def default_step(adapter: type[BlockAdapter]) -> float:
    """The communication step an FMU runs at by default (DefaultExperiment stepSize).

    ``adapter.DEFAULT_STEP`` if set; else the start value of a parameter ``Ts`` in seconds (a
    sampled controller that must be stepped at its period); else 1 ms, the plant rate.
    """
    step = getattr(adapter, "DEFAULT_STEP", None)
    if step is None:
        ts = next((v for v in adapter.VARIABLES if v.name == "Ts" and v.unit == "s"), None)
        step = ts.start if ts is not None and ts.causality == "parameter" else 1e-3
    return float(step)


def xs_double(value: float) -> str:
    """A float as xs:double spells it: exact (repr), NaN and INF/-INF for the specials."""
    value = float(value)
    if value != value:
        return "NaN"
    if value in (float("inf"), float("-inf")):
        return "INF" if value > 0 else "-INF"
    return repr(value)


def _reorder_attributes(elem: ET.Element, first: tuple[str, ...]) -> None:
    """Write the attributes in a conventional order (cosmetic; XML attributes are unordered)."""
    items = dict(elem.attrib)
    elem.attrib.clear()
    for key in first:
        if key in items:
            elem.set(key, items.pop(key))
    for key, value in items.items():
        elem.set(key, value)


def _unit_definitions(used: list[str]) -> ET.Element:
    defs = ET.Element("UnitDefinitions")
    for name in used:
        unit = ET.SubElement(defs, "Unit", name=name)
        attrs = {k: str(v) for k, v in UNITS.get(name, {}).items()}
        if name in _FACTORS:
            attrs["factor"] = repr(_FACTORS[name])
        ET.SubElement(unit, "BaseUnit", attrs)
    return defs


def complete_description(xml_text: bytes, adapter: type[BlockAdapter]) -> bytes:
    """Return the completed modelDescription.xml for an adapter class."""
    root = ET.fromstring(xml_text)
    for elem in root.iter():  # drop pythonfmu's indentation so the output pretty-prints cleanly
        if elem.text is not None and not elem.text.strip():
            elem.text = None
        if elem.tail is not None and not elem.tail.strip():
            elem.tail = None
    declared = {v.name: v for v in adapter.VARIABLES}
    if adapter.MODEL_DESCRIPTION:
        root.set("description", adapter.MODEL_DESCRIPTION)
    used_units: list[str] = []
    for v in adapter.VARIABLES:
        if v.kind == "real" and v.unit and v.unit not in used_units:
            if v.unit not in UNITS and v.unit != DIMENSIONLESS:
                raise ValueError(f"{adapter.__name__}.{v.name}: unit '{v.unit}' is not in UNITS")
            used_units.append(v.unit)
    # UnitDefinitions go right after the (optional) LogCategories, before DefaultExperiment.
    children = list(root)
    position = 0
    for i, child in enumerate(children):
        if child.tag in ("CoSimulation", "ModelExchange"):
            position = i + 1
    root.insert(position, _unit_definitions(used_units))
    if root.find("DefaultExperiment") is None:  # lets fmpy.simulate_fmu & co. run it as it is
        after = [i for i, c in enumerate(root) if c.tag in _BEFORE_DEFAULT_EXPERIMENT]
        step = repr(default_step(adapter))
        root.insert(max(after) + 1, ET.Element("DefaultExperiment", startTime="0.0", stepSize=step))

    index: dict[str, int] = {}
    variables = root.find("ModelVariables")
    assert variables is not None
    for i, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        name = sv.get("name", "")
        index[name] = i
        var = declared.get(name)
        if var is None:
            continue
        if var.description:
            sv.set("description", var.description)
        typed = sv[0]
        if var.kind == "real":
            if var.unit:  # "" declares no unit: the value carries its source's (a live stream)
                typed.set("unit", var.unit)
            if typed.get("start") is not None:  # pythonfmu writes 16 digits: not always exact
                typed.set("start", xs_double(var.start))
            if var.min is not None:
                typed.set("min", xs_double(var.min))
            if var.max is not None:
                typed.set("max", xs_double(var.max))
        elif var.kind == "integer":  # FMI 2.0 Integer has no unit: a count, dimensionless
            if var.min is not None:
                typed.set("min", str(int(var.min)))
            if var.max is not None:
                typed.set("max", str(int(var.max)))
        _reorder_attributes(typed, ("declaredType", "quantity", "unit", "min", "max", "start"))

    structure = root.find("ModelStructure")
    if structure is not None:
        root.remove(structure)
    structure = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in adapter.VARIABLES if v.causality == "output"]
    if outputs:
        outs = ET.SubElement(structure, "Outputs")
        inits = ET.SubElement(structure, "InitialUnknowns")
        for v in outputs:
            bad = [d for d in v.depends_on if d not in index or declared[d].causality != "input"]
            if bad:
                raise ValueError(
                    f"{adapter.__name__}.{v.name}: depends_on names {', '.join(bad)}, "
                    "which are not inputs of the adapter"
                )
            deps = " ".join(str(i) for i in sorted(index[d] for d in set(v.depends_on)))
            attrs = {"index": str(index[v.name]), "dependencies": deps}
            if deps:
                attrs["dependenciesKind"] = " ".join("dependent" for _ in deps.split())
            ET.SubElement(outs, "Unknown", attrs)
            ET.SubElement(inits, "Unknown", {"index": str(index[v.name])})  # depends on all
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(
        indent="  ", encoding="UTF-8"
    )


def postprocess_fmu(fmu_path: Path, adapter: type[BlockAdapter]) -> None:
    """Rewrite modelDescription.xml inside a built FMU archive."""
    with tempfile.TemporaryDirectory(prefix="kneecosim_md_") as tmp:
        rewritten = Path(tmp) / fmu_path.name
        with (
            zipfile.ZipFile(fmu_path) as src,
            zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as dst,
        ):
            for item in src.infolist():
                data = src.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = complete_description(data, adapter)
                dst.writestr(item, data)
        shutil.move(str(rewritten), fmu_path)
