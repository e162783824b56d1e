"""Every FMI scalar type in connections and recording, against fmpy.

Foreign FMUs compiled from C (``fmi_types_fmus``): alone, every output we record equals
``fmpy.simulate_fmu`` at the same output interval (to 1e-9; integers exactly); wired to each
other (an FMI 2 Integer counter into an FMI 3 Int32 input, Boolean to Boolean, String to String,
Enumeration to Enumeration), the echoed values equal fmpy's source values; an FMI 3 array output
is recorded element-wise as ``arr[1]`` ... ``arr[3]``. A conversion that would lose values is
refused with exit 2 naming both ends. An FMU that asks to terminate ends the run with exit 0 at
the time fmpy ends it, with the same last sample.
"""

from __future__ import annotations

import json
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmi_types_fmus import TYPES2, TYPES3, build_types_fmus

from kneecosim.cli import main
from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.orchestration.outputs.recorder import read_results
from kneecosim.orchestration.runner import run_single
from kneecosim.orchestration.scenario.schema import scenario_from_dict

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

STEP, STOP = 1e-3, 0.02


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    return build_types_fmus(tmp_path_factory.mktemp("types_fmus"))


def _outputs(table) -> list[str]:
    return [name for name, _, _, causality, *_ in table if causality == "output"]


def _ours(fmus, components: dict, record: list[str], connections=(), stop=STOP):
    doc = {
        "simulation": {"stop_time": stop, "step": STEP, "output_interval": STEP},
        "components": {
            n: {"fmu": str(fmus[f]), "parameters": p} for n, (f, p) in components.items()
        },
        "connections": list(connections),
        "record": record,
    }
    summary, data = run_single(scenario_from_dict(doc), None, lambda name: Path(name))
    return summary, data


def _fmpy(path: Path, names: list[str], stop=STOP, start_values=None) -> np.ndarray:
    return fmpy.simulate_fmu(
        str(path),
        stop_time=stop,
        step_size=STEP,
        output_interval=STEP,
        output=names,
        start_values=start_values or {},
    )


def _assert_equal(ours: np.ndarray, theirs: np.ndarray, what: str) -> None:
    assert len(ours) == len(theirs), what
    if theirs.dtype.kind in "iub":
        assert np.array_equal(np.asarray(ours).astype(theirs.dtype), theirs), what
        assert np.array_equal(np.asarray(ours, dtype=object), theirs.astype(object)), what
    else:
        np.testing.assert_allclose(np.asarray(ours, dtype=float), theirs, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name,table", [("Types2", TYPES2), ("Types3", TYPES3)])
def test_every_type_alone_equals_fmpy(fmus, name, table):
    outputs = _outputs(table)
    summary, ours = _ours(fmus, {"x": (name, {})}, [f"x.{n}" for n in outputs])
    assert summary["status"] == "ok", summary["message"]
    numeric = [n for n, kind, *_ in table if n in outputs and kind != "String"]
    theirs = _fmpy(fmus[name], numeric)
    _assert_equal(ours["time"], theirs["time"], "time")
    for column in numeric:
        if column == "arr":  # an FMI 3 array: element-wise, counted from 1
            for k in range(3):
                _assert_equal(ours[f"x.arr[{k + 1}]"], theirs["arr"][:, k], f"arr[{k + 1}]")
            continue
        _assert_equal(ours[f"x.{column}"], theirs[column], column)
    # fmpy does not record strings: the label is "odd"/"even" of fmpy's counter
    counter = theirs["i32"] if name == "Types3" else theirs["counter"]
    assert list(ours["x.label"]) == ["odd" if n % 2 else "even" for n in counter]
    if name == "Types3":  # 64-bit integers beyond 2**53 kept exactly
        assert ours["x.u64"][3] == 2**63 + 3 and ours["x.i64"][3] == 2**60 + 3


def test_types_wired_to_each_other_equal_fmpy(fmus):
    """FMI 2 -> FMI 3: Integer counter -> Int32, Boolean -> Boolean, String -> String,
    Enumeration -> Enumeration, Real -> Float64; and FMI 3 -> FMI 2 Int16 -> Integer."""
    connections = [
        "a.counter -> b.in_i32",
        "a.flag -> b.in_bool",
        "a.label -> b.in_str",
        "a.mode -> b.in_mode",
        "a.real_out -> b.in_f64",
        "b.i16 -> c.in_int",  # Int16 into FMI 2 Integer (32-bit): lossless
        "b.bool_echo -> c.in_bool",
        "b.str_echo -> c.in_str",
    ]
    record = ["b.i32_echo", "b.bool_echo", "b.str_echo", "b.mode_echo", "b.f64_echo"]
    record += ["c.int_echo", "c.bool_echo", "c.str_echo", "b.arr"]
    components = {"a": ("Types2", {}), "b": ("Types3", {}), "c": ("Types2", {})}
    summary, ours = _ours(fmus, components, record, connections)
    assert summary["status"] == "ok", summary["message"]
    a = _fmpy(fmus["Types2"], ["counter", "flag", "mode", "real_out"])
    b = _fmpy(fmus["Types3"], ["i16", "arr"])
    _assert_equal(ours["b.i32_echo"], 2 * a["counter"], "Integer -> Int32")
    _assert_equal(ours["b.bool_echo"], ~a["flag"], "Boolean -> Boolean")
    assert list(ours["b.str_echo"]) == ["odd" if n % 2 else "even" for n in a["counter"]]
    _assert_equal(ours["b.mode_echo"], a["mode"], "Enumeration -> Enumeration")
    _assert_equal(ours["b.f64_echo"], 0.5 * a["real_out"], "Real -> Float64")
    _assert_equal(ours["c.int_echo"], 2 * b["i16"].astype(np.int32), "Int16 -> Integer")
    _assert_equal(ours["c.bool_echo"], a["flag"], "Boolean -> Boolean -> Boolean")
    assert list(ours["c.str_echo"]) == list(ours["b.str_echo"])
    for k in range(3):
        _assert_equal(ours[f"b.arr[{k + 1}]"], b["arr"][:, k], f"arr[{k + 1}]")


@pytest.mark.parametrize(
    "connection,source,target,problem",
    [
        ("b.f64_out -> c.in_i32", "Float64", "Int32", "would lose values"),
        ("b.i64 -> c.in_i32", "Int64", "Int32", "would lose values"),
        ("b.u32 -> c.in_i32", "UInt32", "Int32", "would lose values"),
        ("b.i64 -> c.in_f64", "Int64", "Float64", "would lose values"),
        ("b.flag -> c.in_i32", "Boolean", "Int32", "no conversion"),
        ("b.label -> c.in_f64", "String", "Float64", "no conversion"),
        ("b.i32 -> c.in_mode", "Int32", "Enumeration", "no enumeration item"),
        ("b.arr -> c.in_f64", "Float64", "Float64", "arrays cannot be connected"),
    ],
)
def test_a_lossy_conversion_is_refused_naming_both_ends(
    fmus, tmp_path, capsys, connection, source, target, problem
):
    src, dst = (p.strip() for p in connection.split("->"))
    (tmp_path / "s.toml").write_text(
        f'connections = ["{connection}"]\n[simulation]\nstop_time = 0.01\nstep = 0.001\n'
        f'[components.b]\nfmu = "{fmus["Types3"]}"\n[components.c]\nfmu = "{fmus["Types3"]}"\n'
    )
    code = main(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1
    assert src in err and dst in err and problem in err
    if "arrays" not in problem:
        assert f"{src} is {source}, {dst} is {target}" in err
    assert not (tmp_path / "out" / "results.csv").exists()  # refused before the first step


@pytest.mark.parametrize("name,column", [("Types2", "counter"), ("Types3", "i32")])
def test_fmu_requested_termination_ends_the_run_normally(fmus, tmp_path, capsys, name, column):
    """terminate_at = 0.0105: the FMU asks to stop in the step ending at 0.011 s; fmpy ends
    there with that sample; so do we, exit 0, with the status naming the instance and time."""
    (tmp_path / "s.toml").write_text(
        f'record = ["x.{column}", "x.label"]\n[simulation]\nstop_time = 0.05\nstep = 0.001\n'
        f'[components.x]\nfmu = "{fmus[name]}"\nparameters = {{ terminate_at = 0.0105 }}\n'
    )
    out = tmp_path / "out"
    code = main(["run", str(tmp_path / "s.toml"), "--out", str(out), "--quiet"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "terminated"
    assert summary["message"] == "terminated by instance x at t=0.011 s"
    assert summary["terminated_by"] == "x" and summary["end_time"] == pytest.approx(0.011)
    assert "terminated by instance x at t=0.011 s" in captured.out
    ours = read_results(out / "results.csv")
    theirs = _fmpy(fmus[name], [column], stop=0.05, start_values={"terminate_at": 0.0105})
    _assert_equal(ours["time"], theirs["time"], "time")
    _assert_equal(ours[f"x.{column}"], theirs[column], column)
    assert ours["time"][-1] == pytest.approx(0.011) and ours[f"x.{column}"][-1] == 11
    assert list(ours["x.label"][-2:]) == ["even", "odd"]
