"""``kneecosim list`` and ``kneecosim info``: checked against the files themselves
(the FMU's modelDescription.xml read with ElementTree, the scenario's TOML), not the code."""

from __future__ import annotations

import contextlib
import io
import json
import tomllib
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from kneecosim import cli

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def declared_variables(fmu: Path) -> dict[str, dict[str, str | None]]:
    """name -> causality and unit, straight from modelDescription.xml (FMI 2)."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    out = {}
    for sv in root.iter("ScalarVariable"):
        typ = next(iter(sv))
        out[sv.get("name")] = {"causality": sv.get("causality", "local"), "unit": typ.get("unit")}
    return out


def test_info_kneejoint_lists_phi_in_rad(resolve):
    resolve("KneeJoint")
    code, out, err = run_cli("info", "KneeJoint")
    assert code == 0, err
    rows = {line.split()[0]: line.split() for line in out.splitlines()[3:] if line.strip()}
    assert rows["phi"][1:4] == ["output", "Real", "rad"]
    assert rows["tau_muscle"][1:4] == ["input", "Real", "N.m"]


def test_info_json_matches_the_model_description(resolve):
    fmu = resolve("KneeJoint")
    code, out, err = run_cli("info", str(fmu), "--json")
    assert code == 0, err
    info = json.loads(out)
    declared = declared_variables(fmu)
    assert {v["name"] for v in info["variables"]} == set(declared)
    for v in info["variables"]:
        assert v["causality"] == declared[v["name"]]["causality"], v["name"]
        assert v["unit"] == declared[v["name"]]["unit"], v["name"]
    phi = next(v for v in info["variables"] if v["name"] == "phi")
    assert phi["description"] and info["fmi_version"] == "2.0"
    bounded = next(v for v in info["variables"] if v["name"] == "J")
    assert float(bounded["min"]) > 0 and float(bounded["start"]) == 0.1682  # [FES] Table 3


def test_info_scenario_lists_its_components_and_connections():
    path = ROOT / "scenarios" / "fes_step.toml"
    doc = tomllib.loads(path.read_text())
    code, out, err = run_cli("info", "fes_step", "--json")
    assert code == 0, err
    info = json.loads(out)
    assert {c["name"]: c["fmu"] for c in info["components"]} == {
        name: comp["fmu"] for name, comp in doc["components"].items()
    }
    assert [c.replace(" ", "") for c in info["connections"]] == [
        c.replace(" ", "") for c in doc["connections"]
    ]
    code, text, _ = run_cli("info", "fes_step")
    assert code == 0 and "knee.phi -> controller.phi" in text and "DemarQuadriceps" in text


def test_list_names_every_shipped_scenario_sweep_and_fmu_with_a_description():
    from kneecosim.fmus.build import ADAPTERS

    code, out, err = run_cli("list", "--json")
    assert code == 0, err
    entries = json.loads(out)
    assert set(entries["scenarios"]) == {p.stem for p in (ROOT / "scenarios").glob("*.toml")}
    assert set(entries["sweeps"]) == {p.stem for p in (ROOT / "sweeps").glob("*.toml")}
    assert set(entries["fmus"]) == set(ADAPTERS)
    empty = [n for group in entries.values() for n, text in group.items() if not text.strip()]
    assert empty == []
    code, text, _ = run_cli("list")
    assert "fes_step" in text and "fes_patients" in text and "KneeJointC" in text


def test_info_of_an_unknown_name_is_one_line_exit_2():
    code, out, err = run_cli("info", "KneeJiont")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "KneeJoint" in err and "fes_step" in err  # says what is known
    code, _, err = run_cli("info", "missing.fmu")
    assert code == 2 and "missing.fmu" in err
