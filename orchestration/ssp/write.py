"""Writing SSP 1.0 packages (``kneecosim export-ssp``): SystemStructure.ssd and the FMUs.

The names and namespaces here are shared with the reader, :mod:`kneecosim.orchestration.ssp.read`.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import fmpy

from kneecosim import __version__
from kneecosim.orchestration.guard.safe_archive import ArchiveError, check_archive
from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "kc": "urn:kneecosim:ssp:1",
}
for _prefix, _uri in NS.items():  # libcosim matches the prefixes literally ("ssd:System")
    ET.register_namespace(_prefix, _uri)

SSD_NAME = "SystemStructure.ssd"
OSP_ANNOTATION = "com.opensimulationplatform"
KNEECOSIM_ANNOTATION = "org.kneecosim.scenario"
_SSV_TYPES = {"real": "Real", "integer": "Integer", "boolean": "Boolean", "string": "String"}
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(tag: str) -> str:
    prefix, name = tag.split(":")
    return f"{{{NS[prefix]}}}{name}"


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, _q(tag), {k: v for k, v in attrs.items() if v is not None})


def _num(value: float) -> str:
    return repr(float(value))


def _kind(var: Any) -> str:
    t = var.type
    if t in ("Real", "Float64", "Float32"):
        return "real"
    if t == "Boolean":
        return "boolean"
    if t == "String":
        return "string"
    return "integer"


# -- export ------------------------------------------------------------------------------------
def _ssv_value(value: Any, kind: str) -> tuple[str, str]:
    if kind == "real":
        return "Real", _num(value)
    if kind == "integer":
        return "Integer", str(int(value))
    if kind == "boolean":
        return "Boolean", "true" if value else "false"
    return "String", str(value)


def _annotation(parent: ET.Element, kind: str) -> ET.Element:
    annotations = parent.find(_q("ssd:Annotations"))
    if annotations is None:
        annotations = _sub(parent, "ssd:Annotations")
    return _sub(annotations, "ssc:Annotation", type=kind)


def _resource_names(scenario: Scenario, paths: dict[str, Path]) -> dict[str, str]:
    """Component -> resources/<file>.fmu, one file per distinct FMU, no name clashes."""
    by_digest: dict[str, str] = {}
    taken: set[str] = set()
    names: dict[str, str] = {}
    for comp in scenario.components.values():
        path = paths[comp.name]
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest not in by_digest:
            name = path.name
            if name in taken:
                name = f"{comp.name}_{path.name}"
            taken.add(name)
            by_digest[digest] = name
        names[comp.name] = by_digest[digest]
    return names


def _extras(scenario: Scenario) -> dict[str, Any]:
    """Everything of the scenario that SSP has no element for (JSON, exact floats)."""
    data = scenario.model_dump(
        mode="json", by_alias=True, exclude_none=True, exclude={"components", "connections"}
    )
    sim = data.setdefault("simulation", {})
    sim["name"] = scenario.name
    sim["algorithm"] = scenario.algorithm
    for key in ("start_time", "stop_time", "step"):  # the SSD holds these
        sim.pop(key, None)
    return {key: value for key, value in data.items() if value not in ({}, [])} | {
        "simulation": sim
    }


def build_ssd(scenario: Scenario, fmu_paths: dict[str, Path], resources: dict[str, str]) -> bytes:
    """SystemStructure.ssd for a scenario whose components use the given FMU files."""
    root = ET.Element(
        _q("ssd:SystemStructureDescription"),
        {
            "version": "1.0",
            "name": scenario.name,
            "generationTool": f"kneecosim {__version__}",
        },
    )
    system = _sub(root, "ssd:System", name=scenario.name, description=scenario.description or None)
    elements = _sub(system, "ssd:Elements")
    units: dict[str, dict[str, str]] = {}
    for comp in scenario.components.values():
        try:
            check_archive(fmu_paths[comp.name])
        except ArchiveError as exc:
            raise ScenarioError(f"{scenario.where}: component '{comp.name}': {exc}") from None
        md = fmpy.read_model_description(str(fmu_paths[comp.name]))
        for unit in md.unitDefinitions:
            base = unit.baseUnit
            attrs = {}
            if base is not None:
                attrs = {k: str(getattr(base, k)) for k in _BASE_UNITS if getattr(base, k, 0)}
                if getattr(base, "factor", 1.0) not in (None, 1.0):
                    attrs["factor"] = _num(base.factor)
                if getattr(base, "offset", 0.0) not in (None, 0.0):
                    attrs["offset"] = _num(base.offset)
            units.setdefault(unit.name, attrs)
        variables = {v.name: v for v in md.modelVariables}
        element = _sub(
            elements,
            "ssd:Component",
            name=comp.name,
            type="application/x-fmu-sharedlibrary",
            source=f"resources/{resources[comp.name]}",
        )
        connectors = _sub(element, "ssd:Connectors")
        for var in md.modelVariables:
            if var.causality not in ("input", "output"):
                continue
            connector = _sub(connectors, "ssd:Connector", name=var.name, kind=var.causality)
            type_name = _SSV_TYPES[_kind(var)]
            unit = var.unit or (var.declaredType.unit if var.declaredType is not None else None)
            _sub(connector, f"ssc:{type_name}", unit=unit if type_name == "Real" else None)
        if not len(connectors):
            element.remove(connectors)
        if comp.parameters:
            bindings = _sub(element, "ssd:ParameterBindings")
            binding = _sub(bindings, "ssd:ParameterBinding")
            values = _sub(binding, "ssd:ParameterValues")
            pset = _sub(values, "ssv:ParameterSet", version="1.0", name=comp.name)
            params = _sub(pset, "ssv:Parameters")
            for name, value in comp.parameters.items():
                var = variables.get(name)
                if var is None:
                    raise ScenarioError(
                        f"{scenario.where}: parameter {comp.name}.{name}: FMU "
                        f"{fmu_paths[comp.name].name} has no variable '{name}'"
                    )
                type_name, text = _ssv_value(value, _kind(var))
                param = _sub(params, "ssv:Parameter", name=name)
                _sub(param, f"ssv:{type_name}", value=text)
        if comp.step is not None:
            osp = _annotation(element, OSP_ANNOTATION)
            _sub(osp, "osp:StepSizeHint", value=_num(comp.step))
    if scenario.connections:
        connections = _sub(system, "ssd:Connections")
        for con in scenario.connections:
            src_inst, src_var = con.source.split(".", 1)
            dst_inst, dst_var = con.target.split(".", 1)
            _sub(
                connections,
                "ssd:Connection",
                startElement=src_inst,
                startConnector=src_var,
                endElement=dst_inst,
                endConnector=dst_var,
            )
    if units:
        unit_list = _sub(root, "ssd:Units")
        for name, attrs in units.items():
            unit = _sub(unit_list, "ssc:Unit", name=name)
            _sub(unit, "ssc:BaseUnit", **attrs)
    experiment = _sub(
        root,
        "ssd:DefaultExperiment",
        startTime=_num(scenario.start_time),
        stopTime=_num(scenario.stop_time),
    )
    osp = _annotation(experiment, OSP_ANNOTATION)
    algorithm = _sub(osp, "osp:Algorithm")
    _sub(algorithm, "osp:FixedStepAlgorithm", baseStepSize=_num(scenario.step))
    payload = _sub(_annotation(root, KNEECOSIM_ANNOTATION), "kc:Scenario", format="json")
    payload.text = json.dumps(_extras(scenario), indent=1, allow_nan=False)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def export_ssp(scenario: Scenario, out: Path, resolve_fmu: Any) -> Path:
    """Write ``out`` (an .ssp zip): SystemStructure.ssd and resources/<FMU>.fmu."""
    paths: dict[str, Path] = {}
    for comp in scenario.components.values():
        path = scenario.resolve_fmu(comp.fmu) or resolve_fmu(comp.fmu)
        path = Path(path).resolve()
        if not path.exists():
            raise ScenarioError(f"{scenario.where}: component '{comp.name}': no FMU file {path}")
        paths[comp.name] = path
    resources = _resource_names(scenario, paths)
    ssd = build_ssd(scenario, paths, resources)
    out = Path(out)
    if out.is_dir():
        raise ScenarioError(f"--out {out}: is a folder; give the .ssp file to write")
    for folder in out.parents:
        if folder.exists():
            if not folder.is_dir():
                raise ScenarioError(f"--out {out}: {folder} is a file, not a folder")
            break
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(SSD_NAME, ssd)
            written: set[str] = set()
            for comp_name, res in resources.items():
                if res not in written:
                    zf.write(paths[comp_name], f"resources/{res}")
                    written.add(res)
        tmp.replace(out)
    except OSError as exc:  # unwritable, a full disk: no temporary package left behind
        if tmp.parent.is_dir():
            tmp.unlink(missing_ok=True)
        raise ScenarioError(
            f"--out {out}: cannot write the package: {exc.strerror or exc}"
        ) from None
    return out


# -- import ------------------------------------------------------------------------------------
