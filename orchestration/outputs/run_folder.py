"""The ``--out`` folder of a run: a tree kneecosim owns, one run at a time, no link followed.

- :func:`lock_output_folder`: an exclusive, non-blocking ``flock`` on ``<out>/.kneecosim.lock``,
  held until the process ends (a crash releases it too). The lock covers the tree: a run into
  a folder inside or around a folder another run writes into is refused as well. A second run
  is refused at once with a one-line error (exit 2) naming the process that holds the lock.
- :func:`prepare_output_folder`: before a run writes anything (and after every check of its
  input), the folder is checked and the files of the previous run are removed. A run writes
  ``.kneecosim-manifest.json``: the files and case folders it writes. Only what that manifest
  lists, and what is still as that run left it (same size and modification time; a run that
  did not finish: a plain file of that name), is ever removed; anything else of the user's
  stays. A symbolic link where a run writes (an output file, a case folder, the lock) or a
  file of that name the manifest does not list is refused (exit 2) before anything is
  written: kneecosim never writes through a link inside ``--out`` nor over a file not its own.
- :func:`seal_output_folder`: after the run, the manifest records what the run left.
"""

from __future__ import annotations

import json
import os
import stat
import unicodedata
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from kneecosim.orchestration.scenario.errors import ScenarioError

LOCK_NAME = ".kneecosim.lock"
MANIFEST_NAME = ".kneecosim-manifest.json"
#: The files a run writes into its folder (and into each case's folder).
OUTPUT_FILES = (
    "results.csv",
    "results.json",
    "results.mat",
    "results.parquet",
    "summary.json",
    "figure.png",
    "figure.svg",
    "figure.pdf",
)
#: Names a case may not take (its folder would be one of the run's own files).
RESERVED_NAMES = (*OUTPUT_FILES, LOCK_NAME, MANIFEST_NAME, ".kneecosim-write-test")
#: Longest file name (bytes, UTF-8) on the usual file systems.
MAX_NAME_BYTES = 255

NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
#: How deep inside ``--out`` the lock looks for folders another run writes into.
LOCK_DEPTH = 4
_held: dict[str, int] = {}  # folder -> the open lock file descriptor


class FolderInUse(ScenarioError):
    """Another kneecosim run writes into the folder, or into a folder inside or around it."""


class UnsafeFolder(ScenarioError):
    """A link, or a file kneecosim did not write, where the run would write (exit 2)."""


def portable_name_problem(name: str, others: Iterable[str] = ()) -> str | None:
    """Why ``name`` cannot be a case folder on every file system, or None (``others``: the
    names before it, which it may not equal after NFC normalisation and case folding)."""
    if len(name.encode("utf-8")) > MAX_NAME_BYTES:
        return f"is {len(name.encode('utf-8'))} bytes in UTF-8 (at most {MAX_NAME_BYTES})"
    key = unicodedata.normalize("NFC", name).casefold()
    if key in {n.casefold() for n in RESERVED_NAMES}:
        return "is the name of one of the run's own files"
    for other in others:
        if unicodedata.normalize("NFC", other).casefold() == key:
            return f"is the same folder as case '{other}' on some file systems"
    return None


# -- the lock -----------------------------------------------------------------------------------
def _holder(path: Path) -> str | None:
    """The PID in a lock file another process holds, or None when it is free (or missing)."""
    import fcntl

    try:
        fd = os.open(path, os.O_RDONLY | NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        if str(path.parent.resolve()) in _held:  # this process writes there
            return str(os.getpid())
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "?"
        return None
    finally:
        os.close(fd)


def _busy_around(out: Path) -> tuple[Path, str] | None:
    """A folder around ``out`` (an ancestor) or inside it that another run writes into."""
    real = out.resolve()
    for folder in real.parents:
        holder = _holder(folder / LOCK_NAME)
        if holder is not None:
            return folder, holder
    for root, dirs, files in os.walk(real):  # links are not followed
        if len(Path(root).relative_to(real).parts) >= LOCK_DEPTH:
            dirs.clear()
        if Path(root) != real and LOCK_NAME in files:
            holder = _holder(Path(root) / LOCK_NAME)
            if holder is not None:
                return Path(root), holder
    return None


def lock_output_folder(out: Path) -> None:
    """Hold ``out``'s lock for the rest of this process; :class:`FolderInUse` when another run
    writes into ``out`` or a folder inside or around it; :class:`UnsafeFolder` when the lock
    is a link. Does nothing where ``fcntl`` is missing."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        return
    key = str(out.resolve())
    if key in _held:
        return
    path = out / LOCK_NAME
    unsafe = UnsafeFolder(
        f"--out {out}: {path} is a symbolic link or not a file; kneecosim does not follow "
        "links inside --out (remove it, or choose another --out)"
    )
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | NOFOLLOW | os.O_NONBLOCK, 0o666)
    except OSError:
        if path.is_symlink() or path.exists() and not path.is_file():
            raise unsafe from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise unsafe
    held = os.pread(fd, 64, 0)
    if held.strip() and not held.strip().isdigit():  # a lock holds a PID: this is a user's file
        os.close(fd)
        raise UnsafeFolder(
            f"--out {out}: {path} is not a kneecosim lock file; move it away or choose another "
            "--out"
        )
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "?"
        os.close(fd)
        raise FolderInUse(
            f"--out {out}: another kneecosim run (process {holder}) is writing into this folder; "
            "wait for it or choose another --out"
        ) from None
    busy = _busy_around(out)
    if busy is not None:
        os.close(fd)
        folder, holder = busy
        raise FolderInUse(
            f"--out {out}: another kneecosim run (process {holder}) is writing into {folder}, "
            "which holds or is inside this folder; wait for it or choose another --out"
        )
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _held[key] = fd


def release_output_folder(out: Path) -> None:
    """Give ``out``'s lock back (the end of the process does it too)."""
    fd = _held.pop(str(out.resolve()), None)
    if fd is not None:
        os.close(fd)


# -- the manifest -------------------------------------------------------------------------------
def _read_manifest(out: Path) -> dict[str, Any]:
    path = out / MANIFEST_NAME
    if path.is_symlink() or not path.exists():
        return {"files": {}, "folders": []}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        files = {str(k): v for k, v in dict(data["files"]).items()}
        folders = [str(f) for f in data["folders"]]
    except (OSError, ValueError, TypeError, AttributeError, KeyError):
        raise UnsafeFolder(
            f"--out {out}: {path} is not a kneecosim manifest; move it away or choose another --out"
        ) from None
    return {"files": files, "folders": folders}


def _write_manifest(out: Path, manifest: dict[str, Any]) -> None:
    write_new_file(out / MANIFEST_NAME, json.dumps(manifest, indent=1, sort_keys=True) + "\n")


def write_new_file(path: Path, text: str) -> None:
    """Write ``path`` whole, through a new temporary file renamed over it (never through a link
    at ``path``: the rename replaces the link itself)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | NOFOLLOW, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise


def _stamp(path: Path) -> list[int] | None:
    try:
        st = os.lstat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns] if stat.S_ISREG(st.st_mode) else None


def _ours(path: Path, stamp: Any) -> bool:
    """Whether ``path`` is still the file the manifest recorded (a plain file, unchanged)."""
    now = _stamp(path)
    return now is not None and (stamp is None or list(stamp) == now)


def _planned(case_names: Sequence[str]) -> tuple[list[str], list[str]]:
    files = list(OUTPUT_FILES)
    for case in case_names:
        files += [f"{case}/{name}" for name in OUTPUT_FILES]
    return files, list(case_names)


def prepare_output_folder(out: Path, case_names: Sequence[str] = ()) -> list[str]:
    """Check ``out`` for the run (cases ``case_names``), then remove the previous run's files;
    return what was removed. :class:`UnsafeFolder` (nothing changed) for a link or a file of
    someone else's where the run writes."""
    try:
        return _prepare(out, case_names)
    except OSError as exc:
        raise UnsafeFolder(
            f"--out {out}: cannot use the output folder: {exc.strerror or exc}"
        ) from None


def _prepare(out: Path, case_names: Sequence[str]) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    old = _read_manifest(out)
    files, folders = _planned(case_names)
    for name in [LOCK_NAME, MANIFEST_NAME, *folders]:
        if (out / name).is_symlink():
            raise UnsafeFolder(
                f"--out {out}: {out / name} is a symbolic link; kneecosim does not follow "
                "links inside --out (remove it, or choose another --out)"
            )
    for folder in folders:
        if (out / folder).exists() and not (out / folder).is_dir():
            raise UnsafeFolder(f"--out {out}: {out / folder} (case '{folder}') is not a folder")
    for name in files:
        path = out / name
        if path.is_symlink():
            raise UnsafeFolder(
                f"--out {out}: {path} is a symbolic link; kneecosim does not follow links "
                "inside --out (remove it, or choose another --out)"
            )
        if path.exists() and not (name in old["files"] and _ours(path, old["files"][name])):
            raise UnsafeFolder(
                f"--out {out}: {path} was not written by a kneecosim run into this folder; "
                "move it away or choose another --out"
            )
    removed = []
    for name, stamp in sorted(old["files"].items()):
        path = out / name
        parent_ok = "/" not in name or not (out / name.split("/", 1)[0]).is_symlink()
        if parent_ok and _ours(path, stamp):
            path.unlink()
            removed.append(name)
    kept = []
    for folder in old["folders"]:
        path = out / folder
        if path.is_dir() and not path.is_symlink():
            try:
                path.rmdir()  # only when empty: a file of the user's keeps it
                removed.append(f"{folder}/")
                continue
            except OSError:
                pass
        if path.is_dir() and folder in folders:
            kept.append(folder)  # still ours to remove once empty
    new_folders = sorted({*kept, *(f for f in folders if not (out / f).exists())})
    _write_manifest(out, {"files": dict.fromkeys(files), "folders": new_folders})
    return removed


def seal_output_folder(out: Path) -> None:
    """Record in the manifest what the run left (size and time of each of its files)."""
    try:
        manifest = _read_manifest(out)
    except UnsafeFolder:  # not ours (prepare refused it): nothing to record
        return
    files = {name: _stamp(out / name) for name in manifest["files"]}
    files = {name: stamp for name, stamp in files.items() if stamp is not None}
    try:
        _write_manifest(out, {"files": files, "folders": manifest["folders"]})
    except OSError:  # an unwritable folder: the plan written before the run still stands
        pass
