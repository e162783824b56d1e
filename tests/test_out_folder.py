"""The --out folder is kneecosim's own: no link inside it is followed, only the files a manifest of
the previous run proves ours are removed, bad input changes nothing, and the lock covers the tree
(nested folders, API runs too). From the user's side: the command line and the API on real
folders, with the C test FMU (fast, native)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import unicodedata
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_crash_guard import _scenario, build_crash_fmu
from test_faults import run_cli

import kneecosim
from kneecosim.orchestration.scenario.schema import ScenarioError

CASES = '[[cases]]\nname = "a"\n[[cases]]\nname = "b"\n'


@pytest.fixture(scope="module")
def fmu(tmp_path_factory) -> Path:
    return build_crash_fmu(tmp_path_factory.mktemp("out_folder_fmu"))


def scenario(folder: Path, fmu: Path, extra: str = CASES) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = _scenario(folder, fmu, 0)
    path.write_text(path.read_text() + extra)
    return path


def snapshot(root: Path) -> dict[str, object]:
    """Every entry under ``root``: a file's bytes, a link's target, a folder."""
    seen: dict[str, object] = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                seen[rel] = ("link", os.readlink(p))
            elif p.is_dir():
                seen[rel] = "dir"
            else:
                seen[rel] = p.read_bytes()
    return seen


# -- links inside --out are never followed -------------------------------------------------------
@pytest.mark.parametrize("entry", [".kneecosim.lock", "a", "b/summary.json", "results.csv"])
def test_a_link_inside_out_is_refused_and_its_target_is_untouched(tmp_path, fmu, entry):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "keep.txt").write_text("precious\n")
    target = victim if entry == "a" else victim / "keep.txt"
    out = tmp_path / "out"
    (out / "b").mkdir(parents=True)
    (out / entry).symlink_to(target)
    before = snapshot(victim)
    outcome = run_cli(["run", str(scenario(tmp_path, fmu))], out)
    assert outcome.code == 2, outcome.stderr
    assert "symbolic link" in outcome.stderr and outcome.stderr.count("\n") == 1
    assert snapshot(victim) == before


def test_a_write_test_link_is_not_truncated(tmp_path, fmu):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".kneecosim-write-test").symlink_to(victim)
    assert run_cli(["run", str(scenario(tmp_path, fmu))], out).code == 0
    assert victim.read_text() == "precious\n"


# -- only what the previous run wrote is removed -------------------------------------------------
def test_a_rerun_keeps_the_users_files_and_folders(tmp_path, fmu):
    out = tmp_path / "out"
    path = scenario(tmp_path, fmu)
    assert run_cli(["run", str(path)], out).code == 0
    (out / "notes").mkdir()
    (out / "notes" / "summary.json").write_text('{"mine": 1}\n')
    (out / "a" / "mine.txt").write_text("mine\n")
    assert run_cli(["run", str(path)], out).code == 0
    assert (out / "notes" / "summary.json").read_text() == '{"mine": 1}\n'
    assert (out / "a" / "mine.txt").read_text() == "mine\n"
    assert json.loads((out / "a" / "summary.json").read_text())["status"] == "ok"


def test_a_file_the_manifest_does_not_list_is_not_overwritten(tmp_path, fmu):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("the user's\n")
    outcome = run_cli(["run", str(scenario(tmp_path, fmu))], out)
    assert outcome.code == 2 and "was not written by a kneecosim run" in outcome.stderr
    assert (out / "summary.json").read_text() == "the user's\n"


def test_a_rerun_with_bad_input_changes_nothing(tmp_path, fmu):
    out = tmp_path / "out"
    path = scenario(tmp_path, fmu)
    assert run_cli(["run", str(path)], out).code == 0
    before = snapshot(out)
    outcome = run_cli(["run", str(path), "--set", "good.fail_stauts=1"], out)
    assert outcome.code == 2 and "fail_stauts" in outcome.stderr
    after = snapshot(out)
    after.pop(".kneecosim.lock"), before.pop(".kneecosim.lock")  # the PID of the last holder
    assert after == before


# -- the lock covers the tree, and API runs --------------------------------------------------------
def hold_lock(folder: Path) -> subprocess.Popen:
    """Another process holding ``folder``'s run lock until it is killed."""
    code = (
        "import sys, time; from pathlib import Path\n"
        "from kneecosim.orchestration.outputs.run_folder import lock_output_folder\n"
        "lock_output_folder(Path(sys.argv[1])); print('held', flush=True); time.sleep(120)\n"
    )
    folder.mkdir(parents=True, exist_ok=True)
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.parametrize("held, target", [("D", "D/a"), ("D/a", "D"), ("D", "D")])
def test_a_run_into_a_folder_inside_or_around_a_busy_one_is_refused(tmp_path, fmu, held, target):
    holder = hold_lock(tmp_path / held)
    try:
        path = scenario(tmp_path, fmu)
        outcome = run_cli(["run", str(path)], tmp_path / target)
        assert outcome.code == 2, outcome.stderr
        assert "another kneecosim run (process" in outcome.stderr
        assert not (tmp_path / target / "results.csv").exists()
        with pytest.raises(ScenarioError, match="another kneecosim run"):
            kneecosim.run(path, out=tmp_path / target, progress=False)
    finally:
        holder.kill()
        holder.wait()
    assert run_cli(["run", str(scenario(tmp_path, fmu))], tmp_path / target).code == 0


# -- case names that name a folder on every file system -------------------------------------------
@pytest.mark.parametrize(
    "names, message",
    [
        (["日" * 100], "300 bytes in UTF-8"),
        (["summary.json"], "one of the run's own files"),
        (["Results.CSV"], "one of the run's own files"),
        ([unicodedata.normalize("NFC", "café"), unicodedata.normalize("NFD", "café")], "same"),
        (["Fast", "fast"], "same folder as case 'Fast'"),
    ],
)
def test_case_names_that_are_not_portable_exit_2(tmp_path, fmu, names, message):
    cases = "".join(f'[[cases]]\nname = "{n}"\n' for n in names)
    outcome = run_cli(["run", str(scenario(tmp_path, fmu, cases))], tmp_path / "out")
    assert outcome.code == 2, outcome.stderr
    assert message in outcome.stderr and outcome.stderr.count("\n") == 1
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# -- random --out trees ---------------------------------------------------------------------------
NAMES = ["results.csv", "summary.json", "figure.png", "results.json", "a", "b", "notes",
         ".kneecosim.lock", ".kneecosim-manifest.json", "a/summary.json", "b/results.csv",
         "notes/summary.json", "a/mine.txt"]  # fmt: skip
KINDS = ["file", "folder", "link_to_file", "link_to_folder", "dangling_link"]


def plant(out: Path, outside: Path, entries: list[tuple[str, str]]) -> None:
    for name, kind in entries:
        path = out / name
        if path.exists() or path.is_symlink() or not path.parent.is_dir():
            continue
        if kind == "file":
            path.write_text(f"user's {name}\n")
        elif kind == "folder":
            path.mkdir()
            (path / "summary.json").write_text('{"status": "ok"}\n')
        elif kind == "link_to_file":
            path.symlink_to(outside / "target.txt")
        elif kind == "link_to_folder":
            path.symlink_to(outside / "folder")
        else:
            path.symlink_to(outside / "missing")


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    earlier_run=st.booleans(),
    entries=st.lists(st.tuples(st.sampled_from(NAMES), st.sampled_from(KINDS)), max_size=5),
)
@example(earlier_run=False, entries=[(".kneecosim.lock", "file")])
@example(earlier_run=True, entries=[(".kneecosim-manifest.json", "file")])
@example(earlier_run=False, entries=[(".kneecosim.lock", "folder")])
def test_random_out_trees_change_nothing_outside_and_lose_nothing_of_the_users(
    tmp_path_factory, fmu, earlier_run, entries
):
    root = tmp_path_factory.mktemp("tree")
    outside = root / "outside"
    (outside / "folder").mkdir(parents=True)
    (outside / "target.txt").write_text("outside\n")
    (outside / "folder" / "summary.json").write_text('{"outside": true}\n')
    out = root / "out"
    out.mkdir()
    path = scenario(root / "scenario", fmu)
    if earlier_run:
        assert run_cli(["run", str(path)], out).code == 0
    ours = set(snapshot(out))
    plant(out, outside, entries)
    users = {k: v for k, v in snapshot(out).items() if k not in ours}
    outside_before = snapshot(outside)
    started = time.monotonic()
    outcome = run_cli(["run", str(path)], out)
    assert outcome.code in (0, 2), outcome.stderr
    assert time.monotonic() - started < 60
    assert snapshot(outside) == outside_before  # nothing outside --out changed
    after = snapshot(out)
    for name, value in users.items():  # nothing of the user's removed or changed
        assert after.get(name) == value, name
    if outcome.code == 0:
        assert json.loads((out / "summary.json").read_text())["status"] == "ok"
