"""The ``--out`` folder of a run: one run at a time, and no outputs left from an earlier run.

- :func:`lock_output_folder`: an exclusive, non-blocking ``flock`` on ``<out>/.kneecosim.lock``,
  held until the process ends (a crash releases it too); a second run into the same folder
  is refused at once with a one-line error (exit 2) naming the process that holds it.
- :func:`clear_previous_outputs`: before a run writes anything, the files an earlier run left
  (results, summary, figure, per-case folders) are removed, so that no output of an earlier run
  can pass for this run's, even when this one fails before it writes them.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

LOCK_NAME = ".kneecosim.lock"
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

_held: dict[str, int] = {}  # folder -> the open lock file descriptor


class FolderInUse(Exception):
    """Another kneecosim process writes into the folder."""


def lock_output_folder(out: Path) -> None:
    """Hold ``out``'s lock for the rest of this process; :class:`FolderInUse` when another
    process holds it. Does nothing where ``fcntl`` is missing."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        return
    key = str(out.resolve())
    if key in _held:
        return
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "?"
        os.close(fd)
        raise FolderInUse(
            f"--out {out}: another kneecosim run (process {holder}) is writing into this folder; "
            "wait for it or choose another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _held[key] = fd


def release_output_folder(out: Path) -> None:
    """Give ``out``'s lock back (the end of the process does it too)."""
    fd = _held.pop(str(out.resolve()), None)
    if fd is not None:
        os.close(fd)


def clear_previous_outputs(out: Path) -> list[str]:
    """Remove what an earlier run wrote into ``out``: its output files and each case folder
    (a subfolder holding a summary.json). Returns the names removed."""
    removed = []
    for name in OUTPUT_FILES:
        path = out / name
        if path.is_file() or path.is_symlink():
            path.unlink()
            removed.append(name)
    for sub in sorted(out.iterdir()) if out.is_dir() else []:
        if sub.is_dir() and not sub.is_symlink() and (sub / "summary.json").is_file():
            leftovers = [p for p in sub.iterdir() if p.name not in OUTPUT_FILES]
            if leftovers:  # not only ours: take ours out, keep the rest
                for name in OUTPUT_FILES:
                    if (sub / name).is_file():
                        (sub / name).unlink()
            else:
                shutil.rmtree(sub)
            removed.append(f"{sub.name}/")
    return removed
