"""SSP 1.0 packages in and out: ``kneecosim export-ssp`` and ``kneecosim run X.ssp``.

An exported package (a zip) holds ``SystemStructure.ssd`` and the FMUs in ``resources/``. The SSD
is what any SSP tool reads: one component per instance (its FMU, connectors for its inputs and
outputs, its parameter values inline as an SSV ``ParameterSet``), the connections, the units, and
``DefaultExperiment`` (start and stop time). Two annotations carry the rest:

- ``com.opensimulationplatform`` (read by libcosim): the fixed-step algorithm with the base step,
  and each component's own step as ``osp:StepSizeHint`` (a multiple of the base step);
- ``org.kneecosim.scenario``: what SSP has no element for (coupling algorithm, output interval,
  scheduled events, recorded variables, metrics, criteria, figure, cases), as JSON.

Loading reads the SSD as the authority (a hand-edited SSD or one from another tool runs too) and
takes the rest from the kneecosim annotation when present; without it the coupling is Jacobi (the
OSP fixed-step semantics) and every output is recorded. The FMUs are extracted to a temporary
folder removed when the process ends.
"""

from __future__ import annotations

import atexit
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from kneecosim.orchestration.guard.safe_archive import ArchiveError, extract_archive
from kneecosim.orchestration.scenario.schema import Scenario, ScenarioError, scenario_from_dict
from kneecosim.orchestration.ssp.write import (  # noqa: F401 - export_ssp: the public pair
    KNEECOSIM_ANNOTATION,
    NS,
    OSP_ANNOTATION,
    SSD_NAME,
    _q,
    export_ssp,
)

_EXTRACTED: list[str] = []


@atexit.register
def _remove_extracted() -> None:
    for folder in _EXTRACTED:
        shutil.rmtree(folder, ignore_errors=True)


def inside_package(base: Path, source: str) -> Path | None:
    """The file a package-relative ``source`` names, or None when it is not a file inside the
    package folder ``base``: an absolute path, a URI (``file:``, a drive letter), a path that
    climbs out (``..``, or a link pointing out) and a missing file are all refused alike."""
    if not source or source.startswith(("/", "\\")) or ":" in source.split("/")[0]:
        return None
    root = base.resolve()
    path = (root / source).resolve()
    if root not in path.parents or not path.is_file():
        return None
    return path


def _ssv_parameters(pset: ET.Element, where: str) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for param in pset.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = param.get("name", "")
        typed = param[0] if len(param) else None
        if typed is None:
            raise ScenarioError(f"{where}: parameter '{name}' has no value")
        tag = typed.tag.split("}")[-1]
        text = typed.get("value")
        if text is None:
            raise ScenarioError(f"{where}: parameter '{name}' has no value attribute")
        if tag == "Real":
            values[name] = _xml_number(text, f"{where}: parameter '{name}'")
        elif tag in ("Integer", "Enumeration"):
            try:
                values[name] = int(text)
            except ValueError:
                raise ScenarioError(
                    f"{where}: parameter '{name}': {text!r} is not an integer"
                ) from None
        elif tag == "Boolean":
            if text.strip().lower() not in ("true", "false", "1", "0"):
                raise ScenarioError(f"{where}: parameter '{name}': bad Boolean '{text}'")
            values[name] = text.strip().lower() in ("true", "1")
        elif tag == "String":
            values[name] = text
        else:
            raise ScenarioError(f"{where}: parameter '{name}': unsupported SSV type {tag}")
    return values


def _component_parameters(element: ET.Element, base: Path, where: str) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for binding in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if binding.find("ssd:ParameterMapping", NS) is not None or binding.get("prefix"):
            raise ScenarioError(f"{where}: ParameterMapping and prefixes are not supported")
        source = binding.get("source")
        if source:
            path = inside_package(base, source)
            if path is None:
                raise ScenarioError(f"{where}: parameter source '{source}' not in the package")
            try:
                pset = ET.parse(path).getroot()
            except ET.ParseError as exc:
                raise ScenarioError(f"{where}: {source} is not valid XML: {exc}") from None
        else:
            pset = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if pset is None:
                continue
        params.update(_ssv_parameters(pset, where))
    return params


def _xml_number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ScenarioError(f"{where}: {text!r} is not a number") from None


def _osp_step(element: ET.Element, path: str) -> float | None:
    for annotation in element.iterfind("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") == OSP_ANNOTATION:
            found = annotation.find(path, NS)
            if found is not None:
                key = "baseStepSize" if found.tag.endswith("FixedStepAlgorithm") else "value"
                return _xml_number(found.get(key, ""), f"OSP {key}")
    return None


def scenario_data_from_ssd(ssd_path: Path, where: str) -> dict[str, Any]:
    """The scenario (as the TOML-shaped dict of :func:`scenario_from_dict`) of an SSD."""
    try:
        root = ET.parse(ssd_path).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{where}: {SSD_NAME} is not valid XML: {exc}") from None
    if root.tag != _q("ssd:SystemStructureDescription"):
        raise ScenarioError(f"{where}: {SSD_NAME} is not an SSP 1.0 SystemStructureDescription")
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError(f"{where}: {SSD_NAME} has no System")
    base = ssd_path.parent
    extras: dict[str, Any] = {}
    for annotation in root.iterfind("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") == KNEECOSIM_ANNOTATION:
            payload = annotation.find("kc:Scenario", NS)
            if payload is not None and payload.text:
                try:
                    extras = json.loads(payload.text)
                except (json.JSONDecodeError, RecursionError) as exc:
                    raise ScenarioError(
                        f"{where}: the {KNEECOSIM_ANNOTATION} annotation is not valid JSON: {exc}"
                    ) from None
                if not isinstance(extras, dict):
                    raise ScenarioError(
                        f"{where}: the {KNEECOSIM_ANNOTATION} annotation must be a JSON object"
                    )
    sim_extras = extras.get("simulation", {})
    if not isinstance(sim_extras, dict):
        raise ScenarioError(f"{where}: annotation simulation must be an object")
    sim: dict[str, Any] = dict(sim_extras)
    sim.setdefault("name", root.get("name") or system.get("name") or ssd_path.parent.name)
    sim.setdefault("algorithm", "jacobi")
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        for attribute, key in (("startTime", "start_time"), ("stopTime", "stop_time")):
            text = experiment.get(attribute)
            if text is not None:
                sim[key] = _xml_number(text, f"{where}: DefaultExperiment {attribute}")
        step = _osp_step(experiment, "osp:Algorithm/osp:FixedStepAlgorithm")
        if step is not None:
            sim["step"] = step
    components: dict[str, Any] = {}
    elements = system.find("ssd:Elements", NS)
    for element in list(elements) if elements is not None else []:
        tag = element.tag.split("}")[-1]
        name = element.get("name", "")
        if tag != "Component":
            raise ScenarioError(f"{where}: element '{name}': only FMU components are supported")
        kind = element.get("type", "application/x-fmu-sharedlibrary")
        if kind != "application/x-fmu-sharedlibrary":
            raise ScenarioError(f"{where}: component '{name}' has type {kind}, not an FMU")
        if name in components:
            raise ScenarioError(f"{where}: two components are named '{name}'")
        source = element.get("source", "")
        fmu = inside_package(base, source)
        if fmu is None:
            raise ScenarioError(
                f"{where}: component '{name}': source '{source}' is not an FMU in the package"
            )
        spec: dict[str, Any] = {"fmu": str(fmu)}
        params = _component_parameters(element, base, f"{where}: component '{name}'")
        if params:
            spec["parameters"] = params
        step = _osp_step(element, "osp:StepSizeHint")
        if step is not None:
            spec["step"] = step
        components[name] = spec
    connections = []
    for con in system.iterfind("ssd:Connections/ssd:Connection", NS):
        if (
            len(con.findall("ssc:LinearTransformation", NS))
            or con.find("ssc:MapTransformation", NS) is not None
        ):
            raise ScenarioError(f"{where}: connection transformations are not supported")
        connections.append(
            f"{con.get('startElement')}.{con.get('startConnector')} -> "
            f"{con.get('endElement')}.{con.get('endConnector')}"
        )
    data: dict[str, Any] = {"simulation": sim, "components": components}
    if connections:
        data["connections"] = connections
    for key in ("events", "record", "metrics", "criteria", "plot", "cases"):
        if extras.get(key):
            data[key] = extras[key]
    return data


def extract_ssp(path: Path) -> Path:
    """Unzip an .ssp into a private temporary folder (removed at exit); return the folder."""
    if not path.exists():
        raise ScenarioError(f"{path}: no such SSP file")
    if not path.is_file():
        raise ScenarioError(f"{path}: not an SSP package (not a file)")
    folder = tempfile.mkdtemp(prefix="kneecosim_ssp_")
    _EXTRACTED.append(folder)
    try:
        extract_archive(path, folder)
        if not (Path(folder) / SSD_NAME).is_file():
            raise ScenarioError(f"{path}: the package has no {SSD_NAME}")
    except (ArchiveError, ScenarioError) as exc:
        shutil.rmtree(folder, ignore_errors=True)  # now, not at exit: nothing of it is used
        if "not a zip archive" in str(exc):
            raise ScenarioError(f"{path}: not an SSP package (not a zip file)") from None
        raise ScenarioError(str(exc)) from None
    return Path(folder)


def load_ssp(path: str | Path) -> Scenario:
    """A Scenario from an SSP package; its components point at the extracted FMUs."""
    path = Path(path)
    folder = extract_ssp(path)
    data = scenario_data_from_ssd(folder / SSD_NAME, str(path))
    scenario = scenario_from_dict(data, path)
    return scenario
