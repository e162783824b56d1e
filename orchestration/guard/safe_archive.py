"""Bounded, confined extraction of the zip archives kneecosim opens: FMUs and SSP packages.

Every extraction site (FMUs for the master and ``doctor``, SSP packages) goes through
:func:`extract_archive`; every read of an archive's member before extraction (fmpy reading
``modelDescription.xml``) is preceded by :func:`check_archive`. An archive is refused, with an
:class:`ArchiveError` naming the file and the member, when

- a member's path is absolute, climbs out (``..``), uses backslashes or a drive letter (zip-slip);
- its members would take more than :data:`MAX_UNCOMPRESSED_BYTES` once extracted
  (``KNEECOSIM_MAX_UNZIPPED_MB`` overrides, in MiB);
- a member inflates more than :data:`MAX_COMPRESSION_RATIO` times its compressed size
  (``KNEECOSIM_MAX_ZIP_RATIO`` overrides), the mark of a decompression bomb;
- it has more than :data:`DEFAULT_MAX_MEMBERS` members (``KNEECOSIM_MAX_ZIP_MEMBERS``
  overrides): an FMU holds tens, 100 000 empty members would cost seconds and inodes.

A temporary folder that fills up while an archive is extracted is not bad input: the
``OSError`` (no space left, quota) goes up as it is, a failed run (exit 1), not exit 2.

The declared sizes are checked before anything is written, and the bytes actually written are
counted during extraction (a member whose data inflate past its declared size is refused too);
a refused extraction leaves no folder behind.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath

from kneecosim.orchestration.scenario.errors import ScenarioError

#: errno values of a full file system (no space, quota, a file-size limit).
FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)

#: Default cap on the total uncompressed size of one archive: 1 GiB.
DEFAULT_MAX_UNCOMPRESSED_MB = 1024
#: Default cap on one member's uncompressed / compressed size (deflate of ordinary FMU content,
#: shared libraries, XML, Python sources, stays far below; a bomb of zeros is about 1000).
DEFAULT_MAX_COMPRESSION_RATIO = 200.0
#: Default cap on the number of members of one archive.
DEFAULT_MAX_MEMBERS = 10_000
#: Members smaller than this are never refused for their ratio (a tiny file compresses oddly).
RATIO_FLOOR_BYTES = 1 << 20
_CHUNK = 1 << 20


class ArchiveError(ScenarioError):
    """An archive kneecosim refuses to open: unsafe paths or a decompression bomb (bad input:
    the command line reports it in one line, exit status 2)."""


def max_uncompressed_bytes() -> int:
    """The total-size cap in bytes (``KNEECOSIM_MAX_UNZIPPED_MB``, default 1024 MiB)."""
    return int(_env_number("KNEECOSIM_MAX_UNZIPPED_MB", DEFAULT_MAX_UNCOMPRESSED_MB) * (1 << 20))


def max_compression_ratio() -> float:
    """The per-member ratio cap (``KNEECOSIM_MAX_ZIP_RATIO``, default 200)."""
    return _env_number("KNEECOSIM_MAX_ZIP_RATIO", DEFAULT_MAX_COMPRESSION_RATIO)


def _env_number(name: str, default: float) -> float:
    text = os.environ.get(name)
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise ArchiveError(f"environment variable {name}={text!r} is not a number") from None
    if not value > 0:
        raise ArchiveError(f"environment variable {name}={text!r} must be positive")
    return value


def _mib(n: float) -> str:
    return f"{n / (1 << 20):.4g} MiB"


def _check_name(path: Path, name: str) -> None:
    pure = PurePosixPath(name)
    if (
        "\\" in name
        or name.startswith("/")
        or ":" in (pure.parts[0] if pure.parts else "")
        or ".." in pure.parts
    ):
        raise ArchiveError(f"{path}: unsafe path '{name}' in the archive")


def check_archive(path: str | Path) -> list[zipfile.ZipInfo]:
    """The members of the zip ``path``, checked (names, total size, ratios) before any is read.

    Raises :class:`ArchiveError` for an unsafe or oversized archive and for a file that is not
    a zip at all.
    """
    path = Path(path)
    limit, ratio = max_uncompressed_bytes(), max_compression_ratio()
    try:
        with zipfile.ZipFile(path) as zf:
            members = zf.infolist()
    except zipfile.BadZipFile as exc:
        raise ArchiveError(f"{path}: not a zip archive ({exc})") from None
    except OSError as exc:
        raise ArchiveError(f"{path}: cannot read the archive: {exc.strerror or exc}") from None
    most = int(_env_number("KNEECOSIM_MAX_ZIP_MEMBERS", DEFAULT_MAX_MEMBERS))
    if len(members) > most:
        raise ArchiveError(
            f"{path}: {len(members)} members, more than the {most} an FMU may hold; "
            "KNEECOSIM_MAX_ZIP_MEMBERS raises the limit"
        )
    total = 0
    for info in members:
        _check_name(path, info.filename)
        total += info.file_size
        if total > limit:
            raise ArchiveError(
                f"{path}: the archive unpacks to more than {_mib(limit)} (member "
                f"'{info.filename}' reaches {_mib(total)}); KNEECOSIM_MAX_UNZIPPED_MB raises the "
                "limit"
            )
        inflation = info.file_size / max(info.compress_size, 1)
        if info.file_size > RATIO_FLOOR_BYTES and inflation > ratio:
            raise ArchiveError(
                f"{path}: member '{info.filename}' inflates {inflation:.0f} "
                f"times ({_mib(info.compress_size)} -> {_mib(info.file_size)}), over the limit "
                f"of {ratio:g} (a decompression bomb?); KNEECOSIM_MAX_ZIP_RATIO raises the limit"
            )
    return members


def extract_archive(
    path: str | Path, dest: str | Path | None = None, prefix: str = "kneecosim_"
) -> Path:
    """Extract the zip ``path`` into ``dest`` (default: a new temporary folder) within the caps.

    Returns the folder. On any error the folder (when this call made it) is removed and an
    :class:`ArchiveError` raised.
    """
    path = Path(path)
    members = check_archive(path)
    made = dest is None
    folder = Path(tempfile.mkdtemp(prefix=prefix) if dest is None else dest)
    root = folder.resolve()
    limit = max_uncompressed_bytes()
    written = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in members:
                target = (root / info.filename).resolve()
                if target != root and root not in target.parents:
                    raise ArchiveError(f"{path}: unsafe path '{info.filename}' in the archive")
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                member_bytes = 0
                with zf.open(info) as src, open(target, "wb") as dst:
                    while chunk := src.read(_CHUNK):
                        member_bytes += len(chunk)
                        written += len(chunk)
                        if member_bytes > info.file_size or written > limit:
                            raise ArchiveError(
                                f"{path}: member '{info.filename}' inflates past its declared "
                                f"size or the {_mib(limit)} limit"
                            )
                        dst.write(chunk)
    except ArchiveError:
        if made:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    except OSError as exc:
        if made:
            shutil.rmtree(folder, ignore_errors=True)
        if exc.errno in FULL:  # the temporary folder is full: not the archive's fault
            raise OSError(
                exc.errno, f"cannot extract {path.name} into {folder.parent}: {exc.strerror}"
            ) from None
        raise ArchiveError(f"{path}: cannot extract the archive: {exc.strerror or exc}") from None
    except (zipfile.BadZipFile, EOFError) as exc:
        if made:
            shutil.rmtree(folder, ignore_errors=True)
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ArchiveError(f"{path}: cannot extract the archive: {reason}") from None
    except BaseException:
        if made:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    return folder
