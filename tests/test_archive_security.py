"""Archives are opened confined and bounded.

- a decompression bomb (an FMU, or an SSP package) is refused with exit 2 before it is
  extracted, whatever extracts it, and leaves no temporary folder;
- the caps are documented defaults that environment variables override;
- an SSD component ``source`` is confined to the package like parameter sources: an absolute
  host path or a climbing relative path to a real FMU on the host is refused.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

import pytest

from kneecosim.cli import main
from kneecosim.orchestration.guard import safe_archive
from kneecosim.orchestration.guard.safe_archive import ArchiveError, check_archive, extract_archive

ZEROS_MIB = 300  # deflates about 1000:1, far over the default ratio cap of 200


def _bomb(source_fmu: Path, dest: Path, mib: int = ZEROS_MIB) -> Path:
    """A copy of a working FMU with ``mib`` MiB of zeros added as resources/zeros2.bin
    (streamed, so the test never holds the member in memory)."""
    with zipfile.ZipFile(source_fmu) as src, zipfile.ZipFile(dest, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info.filename), zipfile.ZIP_DEFLATED)
        info = zipfile.ZipInfo("resources/zeros2.bin")
        info.compress_type = zipfile.ZIP_DEFLATED
        chunk = bytes(1 << 20)
        with dst.open(info, "w", force_zip64=True) as member:
            for _ in range(mib):
                member.write(chunk)
    return dest


def _scenario(folder: Path, fmu: Path) -> Path:
    path = folder / "s.toml"
    path.write_text(
        f'[simulation]\nstop_time = 0.01\nstep = 0.001\n[components.knee]\nfmu = "{fmu}"\n'
    )
    return path


def _leftovers(tmp: Path) -> list[str]:
    return sorted(p.name for p in tmp.iterdir() if p.name.startswith("kneecosim_"))


@pytest.fixture()
def private_tmp(tmp_path, monkeypatch) -> Path:
    """tempfile's folder for this test only: what the code under test leaves there shows."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


def test_an_fmu_bomb_is_refused_before_extraction(resolve, tmp_path, private_tmp, capsys):
    bomb = _bomb(resolve("KneeJoint"), tmp_path / "Bomb.fmu")
    assert bomb.stat().st_size < 2 * (1 << 20)  # about 0.3 MiB on disk ...
    assert sum(i.file_size for i in zipfile.ZipFile(bomb).infolist()) > ZEROS_MIB << 20  # ...
    code = main(["run", str(_scenario(tmp_path, bomb)), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Bomb.fmu" in err and "zeros2.bin" in err
    assert "decompression bomb" in err and "KNEECOSIM_MAX_ZIP_RATIO" in err
    assert _leftovers(private_tmp) == []
    assert not (tmp_path / "o" / "results.csv").exists()


def test_the_caps_can_be_raised_and_lowered(resolve, tmp_path, private_tmp, monkeypatch):
    fmu = resolve("KneeJoint")
    check_archive(fmu)  # a real FMU passes the defaults
    monkeypatch.setenv("KNEECOSIM_MAX_UNZIPPED_MB", "0.01")
    with pytest.raises(ArchiveError, match="unpacks to more than"):
        extract_archive(fmu)
    assert _leftovers(private_tmp) == []
    monkeypatch.setenv("KNEECOSIM_MAX_UNZIPPED_MB", "abc")
    with pytest.raises(ArchiveError, match="not a number"):
        check_archive(fmu)
    monkeypatch.delenv("KNEECOSIM_MAX_UNZIPPED_MB")
    bomb = _bomb(fmu, tmp_path / "Bomb.fmu", mib=4)
    with pytest.raises(ArchiveError, match="over the limit of 200"):
        check_archive(bomb)
    monkeypatch.setenv("KNEECOSIM_MAX_ZIP_RATIO", "5000")
    folder = extract_archive(bomb)  # allowed when the user raises the cap
    assert (folder / "resources" / "zeros2.bin").stat().st_size == 4 << 20
    assert safe_archive.max_compression_ratio() == 5000


def test_unsafe_member_names_are_refused(tmp_path, private_tmp):
    for name in ("../evil.txt", "/etc/evil", "a/../../evil", "c:/evil", "a\\..\\evil"):
        path = tmp_path / "x.zip"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr(name, "x")
        with pytest.raises(ArchiveError, match="unsafe path"):
            extract_archive(path)
    assert _leftovers(private_tmp) == []
    assert not (tmp_path / "evil.txt").exists()


def test_an_ssp_bomb_is_refused(tmp_path, private_tmp, capsys):
    package = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(package, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", "<x/>")
        with zf.open("resources/zeros.bin", "w", force_zip64=True) as member:
            for _ in range(8):
                member.write(bytes(1 << 20))
    code = main(["run", str(package), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "decompression bomb" in err and "bomb.ssp" in err, err
    assert _leftovers(private_tmp) == []


SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="p"
  xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription">
  <ssd:System name="p"><ssd:Elements>
    <ssd:Component name="leg" source="{source}"/>
  </ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.01"/>
</ssd:SystemStructureDescription>
"""


def _climbing(target: Path) -> str:
    return "../" * 12 + str(target.resolve()).lstrip("/")


@pytest.mark.parametrize("kind", ["absolute", "climbing", "file-uri", "inside"])
def test_a_component_source_is_confined_to_the_package(resolve, tmp_path, capsys, kind):
    host_fmu = resolve("KneeJoint")  # a real FMU on the host, outside any package
    source = {
        "absolute": str(host_fmu.resolve()),
        "climbing": _climbing(host_fmu),
        "file-uri": f"file://{host_fmu.resolve()}",
        "inside": "resources/leg.fmu",
    }[kind]
    package = tmp_path / "p.ssp"
    with zipfile.ZipFile(package, "w") as zf:
        zf.writestr("SystemStructure.ssd", SSD.format(source=source))
        zf.write(host_fmu, "resources/leg.fmu")
    code = main(["run", str(package), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    if kind == "inside":  # the control: the same package with a package path runs
        assert code == 0, err
        return
    assert os.path.isfile(source.replace("file://", "")) or kind == "climbing"
    assert code == 2, err
    assert "is not an FMU in the package" in err and err.count("\n") == 1
    assert not (tmp_path / "o" / "results.csv").exists()
