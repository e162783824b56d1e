"""Result files: units in results.json, --format csv|mat|parquet with the
same columns, figures as PNG plus SVG/PDF, and legends kept off the data."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from fmpy import read_model_description

from kneecosim import cli
from kneecosim.orchestration.outputs.formats import matlab_names
from kneecosim.orchestration.outputs.plotting import draw_runs
from kneecosim.orchestration.outputs.recorder import read_results

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "fes_step.toml"
MATLAB_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")


def run_cli(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, err.getvalue()


@pytest.fixture(scope="module")
def runs(tmp_path_factory, resolve) -> dict[str, Path]:
    """fes_step (2.5 s) written as csv, mat and parquet; the csv run also saves SVG and PDF."""
    resolve("KneeJoint")  # build what the run needs up front, through the session's resolver
    base = tmp_path_factory.mktemp("outputs")
    out = {}
    for fmt in ("csv", "mat", "parquet"):
        extra = ["--figure-format", "svg", "--figure-format", "pdf"] if fmt == "csv" else []
        out[fmt] = base / fmt
        code, err = run_cli(
            "run", str(SCENARIO), "--stop-time", "2.5", "--format", fmt, "--quiet",
            "--out", str(out[fmt]), *extra,
        )  # fmt: skip
        assert code == 0, err
        out[fmt] = out[fmt] / "mpc"  # fes_step's paper-law MPC case (its figure: one level up)
    return out


def test_units_sidecar_gives_each_column_the_unit_its_fmu_declares(runs, fmu_dir):
    header = (runs["csv"] / "results.csv").read_text().splitlines()[0].split(",")
    sidecar = json.loads((runs["csv"] / "results.json").read_text())
    assert sidecar["file"] == "results.csv" and sidecar["format"] == "csv"
    assert [c["name"] for c in sidecar["columns"]] == header
    assert sidecar["rows"] == len(read_results(runs["csv"] / "results.csv")["time"])
    by_name = {c["name"]: c for c in sidecar["columns"]}
    assert by_name["time"]["unit"] == "s"
    assert by_name["knee.phi"]["unit"] == "rad" and by_name["knee.phi"]["causality"] == "output"
    # independently of the master: the unit each FMU's modelDescription.xml declares
    knee = {
        v.name: v for v in read_model_description(str(fmu_dir / "KneeJoint.fmu")).modelVariables
    }
    for name, col in by_name.items():
        if col.get("instance") == "knee":
            declared = knee[col["variable"]].declaredType
            unit = knee[col["variable"]].unit or (declared.unit if declared else None)
            assert col.get("unit") == unit, name


def test_mat_file_has_the_csv_columns_and_values(runs):
    csv = read_results(runs["csv"] / "results.csv")
    mat = scipy.io.loadmat(runs["mat"] / "results.mat", simplify_cells=True)
    assert list(mat["kneecosim_columns"]) == list(csv)  # same columns, same order
    np.testing.assert_array_equal(mat["kneecosim_data"], np.column_stack(list(csv.values())))
    for name, path in zip(mat["kneecosim_columns"], mat["kneecosim_matlab"]):
        struct, _, field = path.partition(".")
        values = mat[struct][field] if field else mat[struct]
        np.testing.assert_array_equal(values, csv[name])
        assert all(MATLAB_IDENTIFIER.match(p) for p in path.split("."))
    assert mat["knee"]["phi"].shape == csv["knee.phi"].shape  # MATLAB: S.knee.phi
    assert json.loads((runs["mat"] / "results.json").read_text())["file"] == "results.mat"
    assert not (runs["mat"] / "results.csv").exists()


def test_parquet_file_has_the_csv_columns_values_and_units(runs):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is in the [test] extra")
    csv = read_results(runs["csv"] / "results.csv")
    table = pq.read_table(runs["parquet"] / "results.parquet")
    assert table.column_names == list(csv)
    for name in csv:
        np.testing.assert_array_equal(table.column(name).to_numpy(), csv[name])
    assert table.schema.field("knee.phi").metadata[b"unit"] == b"rad"


def test_figures_png_plus_svg_and_pdf(runs):
    figures = runs["csv"].parent
    assert (figures / "figure.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (figures / "figure.svg").read_bytes()[:1000]
    assert (figures / "figure.pdf").read_bytes()[:5] == b"%PDF-"
    assert not (runs["mat"].parent / "figure.svg").exists()  # only when asked


def test_bad_format_is_refused_with_exit_2(tmp_path):
    code, err = run_cli("run", str(SCENARIO), "--format", "xlsx", "--out", str(tmp_path / "x"))
    assert code == 2 and "--format" in err and err.count("\n") == 1
    code, err = run_cli("run", str(SCENARIO), "--figure-format", "gif", "--out", str(tmp_path))
    assert code == 2 and "--figure-format" in err


def test_matlab_names_are_valid_unique_identifiers():
    names = ["time", "knee.phi", "a.v[1]", "a.v[2]", "a.v_1_", "2nd.x", "kneecosim_data.y"]
    mapped = matlab_names(names)
    assert mapped["time"] == "time" and mapped["knee.phi"] == "knee.phi"
    assert len(set(mapped.values())) == len(names)
    for path in mapped.values():
        assert all(MATLAB_IDENTIFIER.match(p) for p in path.split(".")), path
    assert mapped["2nd.x"].startswith("x2nd.")
    assert mapped["kneecosim_data.y"].split(".")[0] != "kneecosim_data"  # no clash with the table
    long = matlab_names(["i." + "v" * 80])["i." + "v" * 80]
    assert len(long.split(".")[1]) == 63


def legends_on_data(fig) -> list[str]:
    """Labels of legends whose box overlaps a panel's plotting area."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    areas = [ax.get_window_extent(renderer) for ax in fig.axes]
    bad = []
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        box = legend.get_window_extent(renderer)
        if any(box.overlaps(area) for area in areas):
            bad.append(legend.get_texts()[0].get_text())
    return bad


def _runs(n: int) -> list[tuple[str, dict[str, np.ndarray]]]:
    t = np.linspace(0.0, 10.0, 200)
    return [
        (f"case {k}", {"time": t, "a.x": np.sin(t + k), "a.ref": np.ones_like(t)}) for k in range(n)
    ]


@pytest.mark.parametrize("place", ["right", "below"])
def test_legends_are_kept_off_the_data(place):
    import matplotlib.pyplot as plt

    layout = {
        "panels": [
            {
                "signals": ["a.ref", "a.x"],
                "shared": ["a.ref"],
                "styles": ["k--", "-"],
                "legend": place,
            },  # fmt: skip
            {"signals": ["a.x"], "legend": place},
        ]
    }
    fig = draw_runs(layout, _runs(9))
    assert legends_on_data(fig) == []
    # nine runs are two columns of small multiples (5 + 4 lines); in each column the second
    # panel repeats the first's runs and colours: one legend per column
    assert sum(ax.get_legend() is not None for ax in fig.axes) == 2
    plt.close(fig)


def test_a_legend_on_the_data_is_detected():
    import matplotlib.pyplot as plt

    fig = draw_runs({"panels": [{"signals": ["a.x"], "legend": "none"}]}, _runs(3))
    fig.axes[0].legend(loc="upper right")
    assert legends_on_data(fig) == ["case 0"]
    plt.close(fig)
    with pytest.raises(ValueError, match="legend = 'upper right'"):
        draw_runs({"panels": [{"signals": ["a.x"], "legend": "upper right"}]}, _runs(1))


def test_mat_and_parquet_keep_integers_exact_and_strings_as_text(tmp_path):
    from types import SimpleNamespace

    from kneecosim.orchestration.outputs.formats import describe_columns, write_outputs

    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is in the [test] extra")
    data = {
        "time": np.array([0.0, 1.0]),
        "a.s": np.array(["on", "off"], dtype=object),
        "a.n": np.array([2**60 + 1, 3], dtype=np.int64),
    }
    var = SimpleNamespace(unit=None, description="", causality="output", fmi_type="Int64")
    columns = describe_columns(["a.s", "a.n"], lambda name: var)
    write_outputs(tmp_path, data, columns, "mat")
    write_outputs(tmp_path, data, columns, "parquet")
    mat = scipy.io.loadmat(tmp_path / "results.mat", simplify_cells=True)
    assert list(mat["a"]["s"]) == ["on", "off"] and int(mat["a"]["n"][0]) == 2**60 + 1
    table = pq.read_table(tmp_path / "results.parquet").to_pydict()
    assert table["a.s"] == ["on", "off"] and table["a.n"] == [2**60 + 1, 3]
    units = json.loads((tmp_path / "results.json").read_text())["columns"]
    assert "unit" not in units[1] and units[0]["unit"] == "s"  # none declared: no unit key


def test_mat_file_loads_in_gnu_octave_with_struct_per_instance(runs):
    """MATLAB's own loader is not available here; GNU Octave (Debian's octave, installed by
    .ci/run) reads MATLAB v5 files the same way: ``S = load(...); S.knee.phi``."""
    import os
    import shutil
    import subprocess

    octave = shutil.which("octave-cli")
    if octave is None:
        if os.environ.get("CI"):
            pytest.fail("CI: octave-cli is missing (.ci/run installs Debian's octave)")
        pytest.skip("GNU Octave is not installed (apt-get install octave)")
    csv = read_results(runs["csv"] / "results.csv")
    script = (
        "S = load('results.mat'); "
        "printf('%d %.17g %.17g %s\\n', numel(S.knee.phi), S.knee.phi(end), "
        "S.controller.alpha(end), strjoin(fieldnames(S)', ','));"
    )
    proc = subprocess.run(
        [octave, "--no-gui", "--no-window-system", "--eval", script],
        cwd=runs["mat"], capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    n, phi, alpha, fields = proc.stdout.split()
    assert int(n) == len(csv["time"])
    assert float(phi) == csv["knee.phi"][-1] and float(alpha) == csv["controller.alpha"][-1]
    assert fields.split(",")[:2] == ["time", "knee"]


def test_a_legend_placed_on_the_data_is_refused_before_the_run(tmp_path):
    text = SCENARIO.read_text()
    assert 'ylabel = "knee angle (deg)"' in text
    bad = tmp_path / "bad.toml"
    ylabel = 'ylabel = "knee angle (deg)"'
    bad.write_text(text.replace(ylabel, ylabel + '\nlegend = "upper right"', 1))
    code, err = run_cli("run", str(bad), "--out", str(tmp_path / "out"), "--quiet")
    assert code == 2 and "legend" in err and err.count("\n") == 1
    assert not list((tmp_path / "out").rglob("results.csv"))  # nothing ran
