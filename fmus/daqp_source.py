"""DAQP's C library for the native FesController (its MPC's QP solver), fetched at build time.

The Python block solves its QP with the ``daqp`` package; the twin compiles the same solver,
DAQP's own C sources, into its FMU. They come from the sdist of the installed ``daqp`` version,
fetched once with pip (``pip download daqp==<version> --no-binary daqp``) into the build
folder's ``.third_party/`` and reused; nothing of DAQP is committed. ``$KNEECOSIM_DAQP_SOURCE``
may name an unpacked DAQP source tree or sdist instead (offline builds).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from importlib.metadata import version
from pathlib import Path

from kneecosim.fmus.native_fmu import NativeBuildError

#: DAQP's C files, as its setup.py compiles them into the Python extension.
DAQP_FILES = (
    "api.c",
    "avi.c",
    "auxiliary.c",
    "bnb.c",
    "daqp.c",
    "daqp_prox.c",
    "eq_elim.c",
    "factorization.c",
    "hierarchical.c",
    "presolve.c",
    "utils.c",
)


def _csrc(root: Path) -> Path | None:
    """The folder holding src/ and include/ under an unpacked DAQP tree, if any."""
    for candidate in (root / "csrc", root, *root.glob("daqp-*/csrc")):
        if (candidate / "src" / "api.c").is_file() and (candidate / "include").is_dir():
            return candidate
    return None


def _unpack(sdist: Path, dest: Path) -> Path:
    with tarfile.open(sdist) as tar:
        members = [m for m in tar.getmembers() if "/csrc/" in m.name or m.name.endswith("LICENSE")]
        tar.extractall(dest, members=members, filter="data")
    found = _csrc(dest)
    if found is None:
        raise NativeBuildError(f"{sdist} holds no DAQP C sources (csrc/src, csrc/include)")
    return found


def daqp_sources(cache: Path | None = None) -> tuple[list[Path], Path]:
    """(DAQP's .c files, its include folder), fetching the sdist on first use."""
    from kneecosim.fmus.build import default_build_dir

    override = os.environ.get("KNEECOSIM_DAQP_SOURCE")
    if override:
        path = Path(override)
        root = _csrc(path) if path.is_dir() else _unpack(path, Path(tempfile.mkdtemp()))
        if root is None:
            raise NativeBuildError(f"$KNEECOSIM_DAQP_SOURCE={override}: no DAQP C sources there")
    else:
        ver = version("daqp")
        target = Path(cache or default_build_dir()) / ".third_party" / f"daqp-{ver}"
        root = _csrc(target)
        if root is None:
            target.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(prefix="kneecosim_daqp_") as tmp:
                cmd = [sys.executable, "-m", "pip", "download", f"daqp=={ver}", "--no-deps"]
                cmd += ["--no-binary", "daqp", "-d", tmp, "-q"]
                result = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
                sdists = list(Path(tmp).glob("daqp-*.tar.gz"))
                if result.returncode != 0 or not sdists:
                    raise NativeBuildError(
                        f"cannot fetch DAQP {ver}'s C sources ({' '.join(cmd)}): "
                        f"{(result.stderr or result.stdout).strip()[-400:]}; set "
                        "$KNEECOSIM_DAQP_SOURCE to an unpacked DAQP source tree or sdist"
                    )
                staged = Path(tmp) / "unpacked"
                _unpack(sdists[0], staged)
                shutil.rmtree(target, ignore_errors=True)
                shutil.move(str(staged), str(target))
            root = _csrc(target)
            assert root is not None
    return [root / "src" / name for name in DAQP_FILES], root / "include"
