"""Provenance: the parameter set with its sources, software versions, git commit, FMU defaults."""

from __future__ import annotations

import importlib.metadata
import inspect
import os
import platform
import re
import subprocess
import sys
from dataclasses import fields
from importlib.resources import files
from pathlib import Path
from typing import Any

from kneecosim.orchestration.master.fmu_file import is_unreadable_fmu

VERSIONED = ("numpy", "scipy", "fmpy", "pythonfmu", "daqp", "control", "matplotlib", "kneecosim")


def _package_dir() -> Path:
    """The installed kneecosim package (git finds its checkout from there, if any)."""
    return Path(str(files("kneecosim")))


def value_text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(value_text(v) for v in value) + ")"
    return str(value)


def _field_sources(cls: type) -> dict[str, str]:
    """The trailing ``# comment`` of each dataclass field in models/parameters.py (its source)."""
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return {}
    found = {}
    comment: list[str] = []
    for line in lines:
        stripped = line.strip()
        if stripped.startswith("#"):
            comment.append(stripped.lstrip("# "))
            continue
        match = re.match(r"\s+(\w+):[^=#]*=([^#]*)(#\s*(.+))?$", line)
        if match:
            found[match.group(1)] = (match.group(4) or " ".join(comment)).strip()
        comment = []
    return found


def _constant_source(module: Any, name: str) -> str:
    """The comment beside or just above a module-level constant of models/parameters.py."""
    try:
        lines = inspect.getsource(module).splitlines()
    except (OSError, TypeError):
        return ""
    for i, line in enumerate(lines):
        if re.match(rf"{name}\s*(:[^=]*)?=", line):
            if "#" in line:
                return line.split("#", 1)[1].strip()
            above = []
            j = i - 1
            while j >= 0 and lines[j].startswith("#"):
                above.insert(0, lines[j].lstrip("# ").strip())
                j -= 1
            return " ".join(above)
    return ""


def parameter_tables() -> list[tuple[str, list[str], list[list[str]]]]:
    """(title, header, rows) of the parameter set in models/parameters.py."""
    from kneecosim.models import parameters as P

    tables = []
    knee_fields = [f.name for f in fields(P.KneeParams)]
    knee_src = _field_sources(P.KneeParams)
    tables.append(
        (
            "Knee presets (KneeParams; [FES] Tables 3-4, [AAN] Table I)",
            ["preset", *knee_fields],
            [
                [name, *(value_text(getattr(k, f)) for f in knee_fields)]
                for name, k in P.KNEE_PRESETS.items()
            ]
            + [["source", *(knee_src.get(f, "") for f in knee_fields)]],
        )
    )
    for title, obj in (
        ("Quadriceps geometry ([FES] eq. 1, Table 1)", P.DEFAULT_GEOMETRY),
        ("DEMAR muscle ([FES] eqs. 4, 8, Table 5)", P.DEFAULT_DEMAR),
        ("Stimulation and recruitment", P.DEFAULT_STIMULATION),
        ("MPC ([FES] eqs. 19-20)", P.DEFAULT_MPC),
        ("Pole placement ([FES] eqs. 16-18)", P.DEFAULT_POLE_PLACEMENT),
        ("Observer (EKF, docs/physics.md §3)", P.DEFAULT_OBSERVER),
        ("EMG processing ([AAN] section III)", P.DEFAULT_EMG_FILTER),
        ("AAN gains ([AAN] eqs. 10-11, section IV)", P.DEFAULT_AAN_GAINS),
        ("Orthosis hardware (realism layer, docs/physics.md §5a)", P.DEFAULT_ORTHOSIS_HARDWARE),
    ):
        src = _field_sources(type(obj))
        tables.append(
            (
                title,
                ["parameter", "value", "source / note"],
                [
                    [f.name, value_text(getattr(obj, f.name)), src.get(f.name, "")]
                    for f in fields(obj)
                ],
            )
        )
    hill = [f.name for f in fields(P.HillMuscleParams)]
    per_muscle = [n for n in hill if isinstance(getattr(P.AAN_IDENTIFIED, n), tuple)]
    muscles = ["RF", "VL", "VM", "VI", "SM", "ST", "BL", "BS"]
    rows = []
    for preset in (P.AAN_IDENTIFIED, P.AAN_LITERATURE, P.GAIT2392_MUSCLES):
        for n in per_muscle:
            rows.append([preset.label, n, *(value_text(v) for v in getattr(preset, n))])
    scalars = ", ".join(
        f"{n} = {value_text(getattr(P.AAN_IDENTIFIED, n))}"
        for n in hill
        if n not in per_muscle and n != "label"
    )
    tables.append(
        (
            f"Hill muscles ([AAN] Table II; SI units; {scalars})",
            ["set", "parameter", *muscles],
            rows,
        )
    )
    consts = []
    for name in (
        "AAN_TAU_MAX",
        "FES_BIAS_TIME_CONSTANT",
        "EMG_MVC_RMS_MV",
        "EMG_BAND_HZ",
        "EMG_SENSOR_NOISE_MV",
        "FES_PARAMETER_SPREAD",
        "G",
    ):
        if hasattr(P, name):
            consts.append([name, value_text(getattr(P, name)), _constant_source(P, name)])
    tables.append(("Other constants", ["name", "value", "source / note"], consts))
    return tables


def software_versions() -> list[tuple[str, str]]:
    rows = [("python", sys.version.split()[0] + f" ({platform.python_implementation()})")]
    for name in VERSIONED:
        try:
            rows.append((name, importlib.metadata.version(name)))
        except importlib.metadata.PackageNotFoundError:
            rows.append((name, "not installed"))
    from kneecosim.fmus.build import source_hash

    try:
        rows.append(("FMU sources (sha256)", source_hash()[:16]))
    except OSError as exc:  # a source file unreadable: say so in the table
        rows.append(("FMU sources (sha256)", f"not computed: {exc}"))
    rows.append(("git commit", _git_commit()))
    rows.append(("platform", f"{platform.platform()}, {os.cpu_count()} CPUs"))
    return rows


def _git(*args: str) -> str:
    """The output of a read-only git command in the package's checkout."""
    done = subprocess.run(
        ["git", *args], cwd=_package_dir(), capture_output=True, text=True, timeout=10
    )
    return done.stdout


def _git_commit() -> str:
    """HEAD and whether the working tree differs (read-only git calls)."""
    try:
        head = _git("rev-parse", "--short", "HEAD").strip()
        dirty = _git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not head:
        return "unknown (not a git checkout)"
    return head + (" with uncommitted changes" if dirty.strip() else "")


_FMU_PARAMETERS: dict[Path, list[tuple[str, str, str]]] = {}


def fmu_parameters(path: Path) -> list[tuple[str, str, str]]:
    """(name, start value, unit) of every parameter in an FMU's modelDescription.xml."""
    if path not in _FMU_PARAMETERS:
        from fmpy import read_model_description

        md = read_model_description(str(path))
        _FMU_PARAMETERS[path] = [
            (v.name, str(v.start), getattr(v, "unit", None) or "")
            for v in md.modelVariables
            if v.causality == "parameter"
        ]
    return _FMU_PARAMETERS[path]


def run_parameters(run: Any, resolve: Any) -> list[dict[str, Any]]:
    """Every FMU parameter a run used: (component, FMU, [(name, value, unit, set by us)])."""
    rows = []
    for comp in run.scenario.components.values():
        try:
            path = run.scenario.resolve_fmu(comp.fmu) or resolve(comp.fmu)
            defaults = fmu_parameters(Path(path))
        except Exception as exc:
            if not is_unreadable_fmu(exc):
                raise  # a bug, not a missing or broken FMU
            # the run reports the FMU's own problem; here only the scenario's values are known
            defaults = [(k, "", "") for k in comp.parameters]
        cells = [
            {
                "name": var,
                "value": value_text(comp.parameters[var]) if var in comp.parameters else start,
                "unit": unit,
                "set": var in comp.parameters,
            }
            for var, start, unit in defaults
        ]
        rows.append({"component": comp.name, "fmu": comp.fmu, "cells": cells})
    for case in run.scenario.cases:
        if case.set:
            text = ", ".join(f"{k} = {value_text(v)}" for k, v in case.set.items())
            rows.append({"component": f"case {case.name}", "fmu": "", "text": text})
    return rows
