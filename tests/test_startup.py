"""Start-up: ``kneecosim --help``, ``list`` and ``info`` import neither the pydantic schema,
matplotlib nor scipy (what they cost is measured by bench/bench_startup.py, not here); the
help lines ``--help`` shows without importing the commands are the commands' own."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from kneecosim import cli
from kneecosim.fmus.build import build_fmu

HEAVY = ("pydantic", "matplotlib", "scipy", "kneecosim.orchestration.scenario.schema")

PROBE = """
import contextlib, io, json, sys
from kneecosim.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main(sys.argv[1:])
print(json.dumps({"code": code, "heavy": [m for m in HEAVY if m in sys.modules]}))
"""


def imported(tmp_path, *words: str) -> dict:
    """Run ``kneecosim WORDS`` in a fresh interpreter; its exit code and heavy imports."""
    script = f"HEAVY = {HEAVY!r}\n{PROBE}"
    proc = subprocess.run(
        [sys.executable, "-c", script, *words],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def native_fmu(tmp_path_factory):
    return build_fmu("KneeJointC", tmp_path_factory.mktemp("build"))


@pytest.mark.parametrize(
    "words", [("--help",), ("list",), ("list", "--json"), ("info", "FMU"), ("sweep", "--help")]
)
def test_quick_commands_import_no_schema_matplotlib_or_scipy(tmp_path, native_fmu, words):
    words = tuple(str(native_fmu) if w == "FMU" else w for w in words)
    result = imported(tmp_path, *words)
    assert result == {"code": 0, "heavy": []}


def test_the_probe_sees_a_heavy_import(tmp_path):
    """The check can fail: a command that reads a scenario imports the schema."""
    result = imported(tmp_path, "info", "fes_step")
    assert result["code"] == 0
    assert "pydantic" in result["heavy"]


def _help_lines(parser) -> dict[str, str]:
    action = next(a for a in parser._actions if a.dest == "command")
    return {a.dest: a.help for a in action._choices_actions}


def test_help_lines_are_the_commands_own():
    """The table --help shows is what each command's module registers, in the same order."""
    full = _help_lines(cli.build_parser("*"))
    assert full == {name: text for name, (_, text) in cli.COMMANDS.items()}
    assert _help_lines(cli.build_parser(None)) == full
    for name in cli.COMMANDS:  # one command registered, the others as their help line
        assert list(_help_lines(cli.build_parser(name))) == list(full)


def test_a_mistyped_command_lists_every_command(capsys):
    assert cli.main(["lsit"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'lsit'" in err and "sweep" in err and "identify" in err
