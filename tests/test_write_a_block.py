"""docs/write_a_block.md as a user follows it: its files written into an empty folder, its
commands run there in order, as written (``python``, ``kneecosim`` and ``fmpy`` from this
environment); then what the guide promises checked against the physics, not against a copy of
the output."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from scipy.optimize import brentq

from kneecosim.fmus.native_fmu import find_compiler
from kneecosim.models.parameters import FES_HEALTHY

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "write_a_block.md"
FILE = re.compile(r"<!-- file: (\S+) -->\n```\w+\n(.*?)```", re.S)
SHELL = re.compile(r"```sh\n(.*?)```", re.S)


def guide_files(text: str) -> dict[str, str]:
    """The files the guide asks the reader to write: name -> content."""
    return {name: body for name, body in FILE.findall(text)}


def guide_commands(text: str) -> list[str]:
    """The guide's shell commands, in order."""
    return [line for block in SHELL.findall(text) for line in block.splitlines() if line.strip()]


def test_the_guide_is_what_the_test_reads():
    text = GUIDE.read_text()
    assert set(guide_files(text)) == {"brace.py", "brace_c.c", "build_brace.py", "brace.toml"}
    commands = guide_commands(text)
    assert commands[0] == "python build_brace.py" and any("--fmu brace=" in c for c in commands)


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler: the twin cannot be built")
def test_the_guide_runs_as_written(tmp_path, fmu_dir):
    text = GUIDE.read_text()
    for name, body in guide_files(text).items():
        (tmp_path / name).write_text(body)
    bin_dir = str(Path(sys.executable).parent)
    env = {
        **os.environ,
        "PATH": bin_dir + os.pathsep + os.environ.get("PATH", ""),
        "KNEECOSIM_FMU_DIR": str(fmu_dir),  # the session's KneeJoint and loader cache
    }
    for command in guide_commands(text):
        proc = subprocess.run(
            command, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True,
            timeout=600, check=False,
        )  # fmt: skip
        assert proc.returncode == 0, (command, proc.stdout[-2000:], proc.stderr[-2000:])
        if command.startswith("fmpy validate"):
            assert "No problems found" in proc.stdout, proc.stdout
    python, c = tmp_path / "runs" / "python", tmp_path / "runs" / "c"
    assert (python / "results.csv").read_bytes() == (c / "results.csv").read_bytes()
    # the knee at rest where gravity, its passive stiffness and the brace balance
    p, brace = FES_HEALTHY, {"k": 20.0, "phi_rest": 0.52}
    toml = (tmp_path / "brace.toml").read_text()
    assert "k = 20.0" in toml and "phi_rest = 0.52" in toml

    def net_torque(phi: float) -> float:
        spring = brace["k"] * (phi - brace["phi_rest"])
        return p.tau_g * math.cos(phi) - p.K * (phi - p.phi_r) - spring

    rest = brentq(net_torque, 0.0, 2.0)
    final = json.loads((python / "summary.json").read_text())["metrics"]["final_angle"]
    assert final == pytest.approx(rest, abs=1e-6)
    assert abs(final - 1.22) > 0.3  # the brace moved the knee
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "__pycache__") == [
        "Brace.fmu", "BraceC.fmu", "brace.py", "brace.toml", "brace_c.c", "build_brace.py", "runs",
    ]  # fmt: skip
