"""The FMI 3.0 co-simulation modelDescription.xml of an adapter, from its :class:`Var` list.

The same declarations as the FMI 2.0 description (:mod:`kneecosim.fmus.model_description`):
units with SI base-unit exponents, min/max, exact start values (``repr``), descriptions, output
dependencies and initial unknowns. Value references are the same as in FMI 2.0 (pythonfmu's
registration order), so one loader table serves both. FMI 3.0 types: Real -> Float64,
Integer -> Int32, Boolean, String.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from kneecosim.fmus.model_description import (
    DIMENSIONLESS,
    UNITS,
    _unit_definitions,
    default_step,
    xs_double,
)

_TYPE = {"real": "Float64", "integer": "Int32", "boolean": "Boolean", "string": "String"}


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return xs_double(value)
    return str(value)


def fmi3_description(adapter: type, name: str, token: str, options: Mapping[str, Any]) -> bytes:
    """Return the FMI 3.0 modelDescription.xml of ``adapter`` as the FMU ``name``."""
    from kneecosim.fmus.python_fmu import generation_tool

    variables = getattr(adapter, "VARIABLES", ())
    if not variables:
        raise ValueError(f"{adapter.__name__}: FMI 3.0 export needs a BlockAdapter (VARIABLES)")
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": name,
            "instantiationToken": token,
            "generationTool": generation_tool(),
            "variableNamingConvention": "flat",
        },
    )
    if getattr(adapter, "MODEL_DESCRIPTION", ""):
        root.set("description", adapter.MODEL_DESCRIPTION)
    for attr in ("author", "license"):
        value = getattr(adapter, attr, None)
        if value:
            root.set(attr, str(value))
    ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": name,
            "needsExecutionTool": _text(bool(options.get("needsExecutionTool", False))),
            "canBeInstantiatedOnlyOncePerProcess": "false",
            "canGetAndSetFMUState": _text(bool(options.get("canGetAndSetFMUstate", False))),
            "canSerializeFMUState": _text(bool(options.get("canSerializeFMUstate", False))),
            "canHandleVariableCommunicationStepSize": _text(
                bool(options.get("canHandleVariableCommunicationStepSize", True))
            ),
            "providesIntermediateUpdate": "false",
            "canReturnEarlyAfterIntermediateUpdate": "false",
            "hasEventMode": "false",
        },
    )
    used: list[str] = ["s"]
    for v in variables:
        if v.kind == "real" and v.unit and v.unit not in used:
            if v.unit not in UNITS and v.unit != DIMENSIONLESS:
                raise ValueError(f"{adapter.__name__}.{v.name}: unit '{v.unit}' is not in UNITS")
            used.append(v.unit)
    root.append(_unit_definitions(used))
    categories = ET.SubElement(root, "LogCategories")
    for category, text in getattr(adapter, "log_categories", {}).items():
        ET.SubElement(categories, "Category", {"name": category, "description": text})
    ET.SubElement(
        root, "DefaultExperiment", {"startTime": "0.0", "stepSize": repr(default_step(adapter))}
    )

    model_variables = ET.SubElement(root, "ModelVariables")
    vr = {v.name: i for i, v in enumerate(variables)}
    if "time" in vr:
        raise ValueError(f"{adapter.__name__}: 'time' is the FMI 3.0 independent variable")
    # FMI 3.0 requires the independent variable; the loader answers its value reference (one
    # past the adapter's variables) with the last communication point.
    ET.SubElement(
        model_variables,
        "Float64",
        {
            "name": "time",
            "valueReference": str(len(variables)),
            "causality": "independent",
            "variability": "continuous",
            "description": "Simulation time",
            "unit": "s",
        },
    )
    for v in variables:
        attrs = {
            "name": v.name,
            "valueReference": str(vr[v.name]),
            "causality": v.causality,
            "variability": v.variability,
        }
        if v.description:
            attrs["description"] = v.description
        if v.causality == "output":
            attrs["initial"] = "calculated"
        if v.kind == "real" and v.unit:  # "" declares no unit (a live stream's channel)
            attrs["unit"] = v.unit
        if v.kind in ("real", "integer"):
            cast = float if v.kind == "real" else int
            if v.min is not None:
                attrs["min"] = _text(cast(v.min))
            if v.max is not None:
                attrs["max"] = _text(cast(v.max))
        elem = ET.SubElement(model_variables, _TYPE[v.kind], attrs)
        if v.causality != "output":
            if v.kind == "string":
                ET.SubElement(elem, "Start", {"value": str(v.start)})
            else:
                start = float(v.start) if v.kind == "real" else v.start
                elem.set("start", _text(start))

    structure = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    for v in outputs:
        deps = sorted({vr[d] for d in v.depends_on})
        attrs = {"valueReference": str(vr[v.name])}
        attrs["dependencies"] = " ".join(map(str, deps))
        if deps:
            attrs["dependenciesKind"] = " ".join("dependent" for _ in deps)
        ET.SubElement(structure, "Output", attrs)
    for v in outputs:
        ET.SubElement(structure, "InitialUnknown", {"valueReference": str(vr[v.name])})
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(
        indent="  ", encoding="UTF-8"
    )
