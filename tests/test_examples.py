"""Every script in examples/ runs as a user would run it (a fresh interpreter, its own output
folder) and produces what its docstring promises."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.py"))
#: What each example must print (its promise), beyond exit status 0 and a figure.
PRINTS = {"mpc_vs_pole_placement": ["mpc: ok", "pole_placement: ok", "PASS settles within"]}


def test_there_are_examples():
    assert EXAMPLES


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(script, tmp_path, fmu_dir):
    proc = subprocess.run(
        [sys.executable, str(script), "--out", str(tmp_path / "out"), "--stop-time", "3"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, "KNEECOSIM_FMU_DIR": str(fmu_dir)},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    pngs = list((tmp_path / "out").glob("*.png"))
    assert pngs and all(p.read_bytes()[:4] == b"\x89PNG" for p in pngs)
    assert {p.name for p in tmp_path.iterdir()} == {"out"}  # nothing written elsewhere
    for text in PRINTS.get(script.stem, []):
        assert text in proc.stdout, text


def test_the_readme_python_api_snippet_runs(tmp_path, fmu_dir):
    """The README's "Python API" block as written (stop_time=3), in a fresh interpreter."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = readme.split("### Python API\n\n", 1)[1].split("\n\n", 1)[0]
    # every line but the sweep (400 runs: minutes; tests/test_sweep.py covers sweeps)
    lines = [line[4:] for line in block.splitlines() if "kneecosim.sweep(" not in line]
    code = "\n".join(lines)
    assert "kneecosim.run(" in code and len(lines) >= 4
    code += "\nassert result.to_pandas().shape[0] > 0 and result.criteria\nprint('snippet ok')"
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
        timeout=600, check=False, env={**os.environ, "KNEECOSIM_FMU_DIR": str(fmu_dir)},
    )  # fmt: skip
    assert proc.returncode == 0 and "snippet ok" in proc.stdout, proc.stderr[-3000:]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in tmp_path.glob("*.png"))
    assert list(tmp_path.glob("*.png"))
