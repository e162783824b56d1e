"""Honest dependencies: an output declares a direct dependency on an input in
ModelStructure only if fmi2GetReal recomputes it from that input.

For every FMU: step once, set one input, read the outputs WITHOUT a step. An output that declares
a dependency on that input must change; one that declares none must not (sample-and-hold). The
probe itself is shown to catch both lies: a kneecosim FMU whose XML declares the feedthrough its
getter does not compute (the old declarations), and a C FMU that computes y = k u in its getter
but declares no dependency.
"""

from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave

from kneecosim.fmus.build import ADAPTERS, LIVE_FMUS, build_fmu
from kneecosim.fmus.native_fmu import build_c_fmu, find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


def _probe_value(var) -> float:
    start = float(var.start) if var.start not in (None, "") else 0.0
    start = 0.0 if not math.isfinite(start) else start
    lo = float(var.min) if var.min is not None else -math.inf
    hi = float(var.max) if var.max is not None else math.inf
    if math.isfinite(lo) and math.isfinite(hi):
        value = start + 0.25 * (hi - lo)
        return value if value <= hi else start - 0.25 * (hi - lo)
    return start + 0.1 * max(1.0, abs(start))


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def dependency_violations(path: Path) -> tuple[list[str], dict[str, list]]:
    """(violations, {input: [(output, before, after), ...]}) of the FMU at ``path`` (FMI 2),
    after one step of its default step size (1 ms when it declares none)."""
    md = fmpy.read_model_description(str(path))
    default = md.defaultExperiment
    step = float(default.stepSize) if default is not None and default.stepSize else 1e-3
    unzipdir = fmpy.extract(str(path))
    by_name = {v.name: v for v in md.modelVariables}
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    declared = {
        u.variable.name: {d.name for d in u.dependencies} if u.dependencies is not None else None
        for u in md.outputs
    }
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="probe",
    )
    violations: list[str] = []
    changes: dict[str, list] = {}
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=step)
        out_refs = [v.valueReference for v in outputs]
        for inp in inputs:
            before = slave.getReal(out_refs)
            original = slave.getReal([inp.valueReference])[0]
            slave.setReal([inp.valueReference], [_probe_value(by_name[inp.name])])
            after = slave.getReal(out_refs)  # no doStep in between
            slave.setReal([inp.valueReference], [original])
            changes[inp.name] = []
            for out, b, a in zip(outputs, before, after):
                deps = declared.get(out.name)
                if deps is None:  # undeclared: may depend on anything, nothing to check
                    continue
                changed = not _same(a, b)
                changes[inp.name].append((out.name, b, a))
                if inp.name in deps and not changed:
                    violations.append(
                        f"{out.name} declares a dependency on {inp.name}, but fmi2GetReal "
                        "did not change it"
                    )
                if inp.name not in deps and changed:
                    violations.append(
                        f"{out.name} declares no dependency on {inp.name}, but changed "
                        f"from {b!r} to {a!r} without a step"
                    )
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    return violations, changes


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("deps")


@pytest.mark.parametrize("name", sorted(set(ADAPTERS) - set(LIVE_FMUS)))
def test_declared_dependencies_are_what_get_computes(name, fmu_dir):
    violations, changes = dependency_violations(build_fmu(name, fmu_dir))
    assert violations == []


def _declare(fmu: Path, target: Path, output: str, inputs: list[str]) -> Path:
    """Copy of ``fmu`` whose modelDescription.xml declares ``output`` depends on ``inputs``."""
    md = fmpy.read_model_description(str(fmu))
    index = {v.name: i + 1 for i, v in enumerate(md.modelVariables)}
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                old = f'<Unknown index="{index[output]}" dependencies=""'.encode()
                deps = " ".join(str(index[i]) for i in inputs)
                kinds = " ".join("dependent" for _ in inputs)
                new = f'<Unknown index="{index[output]}" dependencies="{deps}" '
                new += f'dependenciesKind="{kinds}"'
                assert old in data
                data = data.replace(old, new.encode(), 1)
            dst.writestr(item, data)
    return target


def test_the_probe_catches_a_declared_feedthrough_get_does_not_compute(fmu_dir, tmp_path):
    """The declaration OrthosisController.tau_e used to make: tau_e(phi, dphi, ...)."""
    honest = build_fmu("OrthosisController", fmu_dir)
    lying = _declare(honest, tmp_path / "OrthosisController.fmu", "tau_e", ["phi", "dphi"])
    violations, _ = dependency_violations(lying)
    assert violations == [
        "tau_e declares a dependency on phi, but fmi2GetReal did not change it",
        "tau_e declares a dependency on dphi, but fmi2GetReal did not change it",
    ]


@needs_cc
def test_the_probe_accepts_real_feedthrough_and_catches_an_undeclared_one(tmp_path):
    from fmpy.fmi2 import FMU2Slave as Stubs
    from test_algebraic_loop import GAIN_C, IMPLEMENTED, gain_xml  # y = k u, computed in get

    stubs = {n for n in dir(Stubs) if n.startswith("fmi2")} - IMPLEMENTED
    declared = build_c_fmu(
        tmp_path / "GainD.fmu", "GainD", gain_xml("GainD", True), {"g.c": GAIN_C}, stubs=stubs
    )
    violations, changes = dependency_violations(declared)
    assert violations == []
    ((out, before, after),) = changes["u"]
    assert out == "y" and before == 0.0 and after == 0.5 * _probe_value_of(declared, "u")
    none = gain_xml("GainN", True).replace(
        ' dependencies="2" dependenciesKind="dependent"', ' dependencies=""'
    )
    undeclared = build_c_fmu(tmp_path / "GainN.fmu", "GainN", none, {"g.c": GAIN_C}, stubs=stubs)
    violations, _ = dependency_violations(undeclared)
    assert violations == [
        "y declares no dependency on u, but changed from 0.0 to 0.05 without a step"
    ]


def _probe_value_of(fmu: Path, name: str) -> float:
    md = fmpy.read_model_description(str(fmu))
    return _probe_value(next(v for v in md.modelVariables if v.name == name))
