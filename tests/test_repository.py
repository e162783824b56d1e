"""Repository files a newcomer relies on: the physics doc and its citations, LICENSE, CITATION.cff,
CHANGELOG, pyproject's promises: repository hygiene and self-contained docs."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PHYSICS = ROOT / "docs" / "physics.md"
CITATION = re.compile(r"docs/physics\.md §(\d+[a-z]?)")
SOURCE_SUFFIXES = {".py", ".md", ".toml", ".c", ".h", ".html", ".j2", ".cff"}
#: An issue number no reader can open (the word issue, or issues, then a number, with a space,
#: an underscore or nothing between); an upstream reference with its repository is fine.
ISSUE_NUMBER = re.compile(r"\b[Ii]ssues? [0-9]+|[Ii]ssue_?[0-9]")
#: A lab notebook's marks in a reference doc: a date, a clock time, a load average.
NOTEBOOK = re.compile(r"\b20[0-9]{2}-[0-9]{2}-[0-9]{2}\b|\b[0-9]{1,2}:[0-9]{2} UTC\b|load average")


def _tracked_text_files() -> list[Path]:
    skip = {".git", "build", "kneecosim.egg-info", "dist", ".ruff_cache", ".pytest_cache"}
    out = []
    for path in ROOT.rglob("*"):
        if path.is_file() and path.suffix in SOURCE_SUFFIXES:
            if not skip.intersection(path.relative_to(ROOT).parts):
                out.append(path)
    return out


def physics_sections(text: str) -> set[str]:
    """Section numbers of docs/physics.md: '## 4. ...' -> '4', '### 4a. ...' -> '4a'."""
    return set(re.findall(r"^#{2,3} (\d+[a-z]?)\.", text, flags=re.M))


def dangling_citations(files: list[Path], sections: set[str]) -> list[str]:
    bad = []
    for path in files:
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for sec in CITATION.findall(line):
                if sec not in sections:
                    bad.append(f"{path.name}:{n}: §{sec}")
    return bad


def test_every_physics_citation_resolves_to_a_section():
    sections = physics_sections(PHYSICS.read_text())
    files = [p for p in _tracked_text_files() if p.name != "test_repository.py"]
    cited = sum(len(CITATION.findall(p.read_text(errors="replace"))) for p in files)
    assert cited > 50  # the code really cites it
    assert dangling_citations(files, sections) == []


def test_dangling_citation_is_caught(tmp_path):
    f = tmp_path / "x.py"
    f.write_text('"""see docs/physics.md §4a and docs/physics.md §9z"""\n')
    assert dangling_citations([f], physics_sections(PHYSICS.read_text())) == ["x.py:1: §9z"]


def test_nothing_points_outside_the_repository():
    offenders = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if "../shared" in line or "MODELS.md" in line:
                offenders.append(f"{path.relative_to(ROOT)}:{n}")
    assert offenders == []
    old_citation = re.compile(r"MODELS\.md[ ']*(§|\d|section|s )|shared/MODELS\.md")
    for path in _tracked_text_files():
        if path.name != "test_repository.py":
            assert not old_citation.search(path.read_text(errors="replace")), path


def test_license_matches_pyproject():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["license"] == "MIT"
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text


def test_citation_cff_cites_the_software_and_both_papers():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == meta["version"] and cff["license"] == meta["license"]
    refs = {r["title"].split()[0]: r for r in cff["references"]}
    assert set(refs) == {"Toward", "Real-Time"}
    for ref in refs.values():
        assert len(ref["authors"]) >= 3 and all(a["family-names"] for a in ref["authors"])
        assert isinstance(ref["year"], int)
        assert ref.get("journal") or ref.get("conference")
    assert refs["Toward"]["journal"] == "Control Engineering Practice"
    assert refs["Toward"]["year"] == 2012 and refs["Real-Time"]["year"] == 2013


def test_changelog_has_the_released_version():
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    text = (ROOT / "CHANGELOG.md").read_text()
    assert "## [Unreleased]" in text and f"## [{version}]" in text


@pytest.mark.parametrize("name", ["LICENSE", "CITATION.cff", "CHANGELOG.md", "docs/physics.md"])
def test_repository_file_exists(name):
    assert (ROOT / name).is_file()


def issue_numbers(files: list[Path]) -> list[str]:
    return [
        f"{path.name}:{n}"
        for path in files
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1)
        if ISSUE_NUMBER.search(line)
    ]


def test_no_issue_numbers_anywhere_in_the_tree(tmp_path):
    files = _tracked_text_files()
    files += [p for p in (ROOT / "bench").rglob("*") if p.is_file() and p.suffix == ".txt"]
    assert len(files) > 100
    assert issue_numbers(files) == []
    assert not [p for p in ROOT.rglob("*") if ISSUE_NUMBER.search(p.name) and ".git" not in p.parts]
    sample = tmp_path / "x.py"
    n = 13  # the samples are built, so that this file holds no issue number itself
    sample.write_text(
        f"# fixed in issue {n}\n# see libcosim#741\n# bench/reliability_issue{n}.py\n"
    )
    assert issue_numbers([sample]) == ["x.py:1", "x.py:3"]


def test_reference_docs_are_not_lab_notebooks():
    """Measured figures live in files bench/ scripts write (with date, commit and command);
    docs/reliability.md is one of those, written by bench/reliability_table.py."""
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    marks = [
        f"{path.name}:{n}"
        for path in docs
        if path.name != "reliability.md"
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if NOTEBOOK.search(line)
    ]
    assert marks == []
    assert NOTEBOOK.search("measured 2026-12-15 19:21 UTC, load average 7.0")
