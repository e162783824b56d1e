"""``kneecosim report``: one self-contained page, every figure embedded and drawn, every
experiment section present, every criterion with its measured value and a mark.

A reduced report (``--only fes_step,aan_passive``) keeps this under a minute.
"""

from __future__ import annotations

import base64
import html
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from kneecosim.cli import main
from kneecosim.orchestration.outputs.metrics import criteria_for_case
from kneecosim.orchestration.scenario.schema import load_scenario

REPO = Path(__file__).resolve().parent.parent
ONLY = ("fes_step", "aan_passive")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> tuple[Path, int, str]:
    out = tmp_path_factory.mktemp("report")
    code = main(
        ["report", "--out", str(out), "--only", ",".join(ONLY), "--quiet", "--bench-repeat", "1"]
    )
    page = (out / "index.html").read_text(encoding="utf-8")
    return out, code, page


def _sections(page: str) -> dict[str, str]:
    found = re.findall(r"<section class='experiment' id='([^']+)'>(.*?)</section>", page, re.S)
    return dict(found)


@pytest.mark.slow
def test_every_run_completes(report):
    _, code, _ = report
    assert code == 0


@pytest.mark.slow
def test_page_is_self_contained(report):
    _, _, page = report
    sources = re.findall(r"""\b(?:src|href)\s*=\s*["']([^"']*)["']""", page)
    external = [s for s in sources if not s.startswith(("data:image/png;base64,", "#"))]
    assert external == []
    assert "<link" not in page and "<script" not in page


@pytest.mark.slow
def test_every_figure_embedded_and_drawn(report):
    _, _, page = report
    images = re.findall(r"<img [^>]*src=\"data:image/png;base64,([^\"]+)\"", page)
    declared = int(re.search(r"<meta name='kneecosim-figures' content='(\d+)'>", page).group(1))
    assert len(images) == declared == len(ONLY)  # one figure per experiment
    assert page.count("<img") == len(images)
    for encoded in images:
        png = base64.b64decode(encoded, validate=True)
        assert png[:8] == PNG_SIGNATURE
        assert len(png) > 20_000
        pixels = matplotlib.image.imread(io.BytesIO(png), format="png")
        assert pixels.shape[0] > 300 and pixels.shape[1] > 500
        # drawn, not blank: curves in more than one colour over the white background
        rgb = pixels[::3, ::3, :3]
        assert np.std(rgb) > 0.05
        assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50


@pytest.mark.slow
def test_every_experiment_has_its_section(report):
    _, _, page = report
    sections = _sections(page)
    assert set(sections) == set(ONLY)
    for key, body in sections.items():
        assert "The paper beside ours" in body, key
        assert "Criteria" in body, key
        assert body.count("<img") == 1, key


def _criteria(page: str) -> dict[str, tuple[str, str]]:
    rows = re.findall(
        r'<tr class="criterion" data-key="([^"]+)">.*?<td class="value">(.*?)</td>'
        r'<td class="mark [A-Z]+">(.*?)</td></tr>',
        page,
        re.S,
    )
    return {html.unescape(k): (html.unescape(v), m) for k, v, m in rows}


@pytest.mark.slow
def test_every_criterion_has_a_value_and_a_mark(report):
    out, code, page = report
    criteria = _criteria(page)
    assert page.count('<tr class="criterion"') == len(criteria)
    for key, (value, mark) in criteria.items():
        assert value.strip(), key
        assert mark in ("PASS", "FAIL"), key
        if value.startswith("not measured"):  # only a failed run leaves a criterion unmeasured
            assert code != 0 and mark == "FAIL", key
    # every [[criteria]] of the scenarios run, under the run's name
    runs = (("fes_step_mpc", "fes_step", "mpc"), ("aan_passive", "aan_passive", "realistic"))
    for run, scenario, case in runs:
        sc = load_scenario(REPO / "scenarios" / f"{scenario}.toml")
        for crit in criteria_for_case(sc.criteria, case):
            assert f"{run}/{case}.{crit.metric}" in criteria
    # the cross-run comparisons declared in fes_step.toml
    for key in (
        "fes_step.pp_converges",
        "fes_step.mpc_faster",
        "fes_step.pp_saturates",
        "fes_step.mpc_does_not_saturate",
    ):
        assert key in criteria
    # speed depends on the machine's load: shown as information, never a PASS/FAIL mark
    timing = ("solve", "wall", "real_time", "overhead", "speed")
    assert not [k for k in criteria if any(w in k for w in timing)]
    assert "MPC optimisation time" in html.unescape(page) and "informational" in page
    # the report is a view: its values are the runs' own summary.json values
    summary = json.loads((out / "runs" / "fes_step_mpc" / "summary.json").read_text())
    summary = summary["cases"][0]  # the paper-law MPC case
    shown = float(criteria["fes_step_mpc/mpc.settling_time"][0])
    assert shown == pytest.approx(summary["metrics"]["settling_time"], rel=1e-3)
    pp = json.loads((out / "runs" / "fes_step_pp" / "summary.json").read_text())["cases"][0]
    faster = summary["metrics"]["settling_time"] < pp["metrics"]["settling_time"]
    assert criteria["fes_step.mpc_faster"][1] == ("PASS" if faster else "FAIL")


@pytest.mark.slow
def test_parameters_and_versions(report):
    _, _, page = report
    text = html.unescape(page)
    import numpy

    for name in (
        "Knee presets",
        "MPC ([FES] eqs. 19-20)",
        "AAN gains",
        "Hill muscles",
        numpy.__version__,
        "daqp",
        "pythonfmu",
    ):
        assert name in text, name


@pytest.mark.slow
def test_report_json_holds_every_row_as_the_runs_measured_it(report):
    out, _, page = report
    table = json.loads((out / "report.json").read_text(encoding="utf-8"))
    rows = {r["key"]: r for r in table["rows"]}
    criteria = _criteria(page)
    assert set(rows) == set(criteria) and len(table["rows"]) == len(criteria)
    for key, row in rows.items():
        assert {"experiment", "case", "law", "metric", "value", "bound", "passed"} <= set(row)
        assert row["kind"] in ("claim", "invariant"), key
        assert ("PASS" if row["passed"] else "FAIL") == criteria[key][1], key
        run, _, metric = key.partition(".")
        folder = out / "runs" / run  # run or run/case
        if not (folder / "summary.json").exists() or row["experiment"] == run:
            continue  # a comparison or a measurement, not one run's criterion
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        measured = {c["metric"]: c for c in summary["criteria"]}[metric]
        assert row["value"] == measured["value"] and row["passed"] == measured["passed"], key


@pytest.mark.slow
def test_no_output_cites_an_issue(report):
    out, _, page = report
    texts = [page, (out / "report.json").read_text(encoding="utf-8")]
    texts += [p.read_text(encoding="utf-8") for p in out.glob("runs/**/summary.json")]
    for text in texts:
        assert not re.search(r"\bissues? *#?\d", text, re.IGNORECASE)
        assert "MODELS.md" not in text


@pytest.mark.slow
def test_fibre_length_table_flags_each_set(report):
    """docs/physics.md §4c: every muscle of the three sets, implausible ranges flagged, and the
    reasons for the wearer's set on the page."""
    _, _, page = report
    text = html.unescape(page)
    table = text.split('id="fibre-lengths"', 1)[1].split("</table>")[0]
    rows = re.findall(r"<tr><td>([^<]+)</td><td>([^<]+)</td>(.*?)</tr>", table, re.S)
    for name in ("gait2392", "Table II identified", "Table II literature"):
        muscles = {m for s, m, _ in rows if name in s}
        assert {"RF", "VL", "VM", "VI", "SM", "ST", "BL", "BS"} <= muscles, name
    flagged = {(s.split(":")[-1].strip(), m) for s, m, rest in rows if "FLAGGED" in rest}
    assert ("Table II identified", "SM") in flagged  # hamstrings near twice optimal length
    assert ("gait2392", "VL") not in flagged
    assert "The wearer's set is gait2392's own" in table


def test_unknown_experiment_is_bad_input(tmp_path, capsys):
    assert main(["report", "--out", str(tmp_path), "--only", "fes_nonsense"]) == 2
    assert "fes_nonsense" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("chromium") is None, reason="Debian's chromium not installed")
def test_chromium_renders_every_image(report, tmp_path):
    _, _, page = report
    probe = tmp_path / "probe.html"
    script = (
        "<script>window.onload=()=>{document.body.setAttribute('data-rendered',"
        "[...document.images].filter(i=>i.complete&&i.naturalWidth>300).length)}</script>"
    )
    probe.write_text(page.replace("</body>", script + "</body>"), encoding="utf-8")
    dom = subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom", probe.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    rendered = re.search(r'data-rendered="(\d+)"', dom)
    assert rendered is not None and int(rendered.group(1)) == len(ONLY)


@pytest.mark.slow
def test_report_json_grades_claims_and_counts_only_them(report):
    """report.json's claims: every key a reader needs, a verdict of three, the falsifying
    perturbation's verdict, the fragility of the chosen values; the headline counts claims."""
    out, _, page = report
    table = json.loads((out / "report.json").read_text(encoding="utf-8"))
    claims = table["claims"]
    assert {c["experiment"] for c in claims} == set(ONLY)
    keys = {"experiment", "figure", "statement", "paper", "ours", "tolerance"}
    keys |= {"tolerance_source", "law", "verdict", "falsified_by", "fragility"}
    for c in claims:
        assert keys <= set(c), c["name"]
        assert c["verdict"] in ("reproduced", "reproduced_with_extension", "not_reproduced")
        assert {"perturbation", "verdict"} <= set(c["falsified_by"])
        for scan in c["fragility"]:
            assert {"parameter", "chosen", "holds_from", "holds_to", "knife_edge"} <= set(scan)
    counts = table["verdicts"]
    assert sum(counts.values()) == len(claims)
    assert table["headline"].startswith(f"{counts['reproduced']} of {len(claims)} claims")
    assert "criteria pass" not in html.unescape(page)
    # aan_passive's RMS claim lists the fragility of the gear efficiency
    passive = next(c for c in claims if c["name"] == "fig5_passive_rms")
    eta = next(s for s in passive["fragility"] if s["parameter"] == "motor.gear_efficiency")
    assert eta["chosen"] == 0.75
    # invariants are rows of their own kind, shown in their own section
    invariants = [r for r in table["rows"] if r["kind"] == "invariant"]
    assert invariants and all(r["metric"] == "alpha_command_out_of_range" for r in invariants)
    section = html.unescape(page).split('id="invariants"', 1)[1].split("</table>", 1)[0]
    assert all(r["key"] in section for r in invariants)
