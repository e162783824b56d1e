"""Build the kneecosim FMUs with pythonfmu (``kneecosim build``).

Each FMU bundles its own copy of the ``kneecosim`` package (models + fmus) in ``resources/``, so
it runs wherever a Python with numpy, scipy, daqp and control is found; its entry module has a
distinctive top-level name (``kneecosim_fmu_<Name>``) so that FMUs sharing one interpreter do not
collide in ``sys.modules``. A build is skipped when the FMU on disk was made from identical sources.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import pythonfmu
from pythonfmu.builder import FmuBuilder

from kneecosim.fmus.model_description import postprocess_fmu
from kneecosim.fmus.native_twins import TWINS, build_twin_fmu

PACKAGE_ROOT = Path(__file__).resolve().parent.parent  # holds kneecosim/, models/, fmus/
SOURCE_DIRS = {
    "": PACKAGE_ROOT / "kneecosim",
    "models": PACKAGE_ROOT / "models",
    "fmus": PACKAGE_ROOT / "fmus",
}

#: FMU name -> "module:Class" of its adapter (modules under kneecosim.fmus).
ADAPTERS: dict[str, str] = {
    "KneeJoint": "knee_joint:KneeJoint",
    "DemarQuadriceps": "demar_quadriceps:DemarQuadriceps",
    "FesController": "fes_controller:FesController",
    "Reference": "reference:Reference",
    "Stimulator": "stimulator:Stimulator",
    "EmgTorqueEstimator": "emg_torque_estimator:EmgTorqueEstimator",
    "OrthosisController": "orthosis_controller:OrthosisController",
    "Wearer": "wearer:Wearer",
    "KneeJointC": "knee_joint:KneeJoint",  # native C (NATIVE_SOURCES), KneeJoint's interface
}

#: Native C FMUs: name -> C source in fmus/native/; its interface is its ADAPTERS entry's Vars.
NATIVE_SOURCES: dict[str, str] = {"KneeJointC": "knee_joint.c"}

# The native twins of the other blocks (kneecosim.fmus.native_twins, issue 16).
ADAPTERS.update({n: ADAPTERS[t.python_fmu] for n, t in TWINS.items()})
NATIVE_SOURCES.update({n: t.source for n, t in TWINS.items()})

BUILD_OPTIONS = dict(
    needsExecutionTool=False,
    canGetAndSetFMUstate=True,
    canSerializeFMUstate=True,
    canHandleVariableCommunicationStepSize=True,
)

#: Hooks run on each built FMU (path, adapter class), in order.
POSTPROCESSORS: list[Callable[[Path, type], None]] = [postprocess_fmu]


def default_build_dir() -> Path:
    """``$KNEECOSIM_FMU_DIR``, else ``build/fmus`` in a source checkout, else a user cache."""
    env = os.environ.get("KNEECOSIM_FMU_DIR")
    if env:
        return Path(env)
    if (PACKAGE_ROOT / "pyproject.toml").exists():
        return PACKAGE_ROOT / "build" / "fmus"
    return Path.home() / ".cache" / "kneecosim" / "fmus"


def adapter_class(name: str) -> type:
    try:
        module_name, class_name = ADAPTERS[name].split(":")
    except KeyError:
        raise KeyError(
            f"unknown kneecosim FMU '{name}' (known: {', '.join(sorted(ADAPTERS))})"
        ) from None
    module = importlib.import_module(f"kneecosim.fmus.{module_name}")
    return getattr(module, class_name)


def _source_files() -> list[Path]:
    """What goes into an FMU: kneecosim/*.py (not its sub-packages) and all of models/, fmus/."""
    files: list[Path] = []
    for sub, folder in SOURCE_DIRS.items():
        found = folder.rglob("*") if sub else folder.glob("*.py")
        files += sorted(
            p
            for p in found
            if p.is_file() and p.suffix in (".py", ".c", ".h") and "__pycache__" not in p.parts
        )
    return files


def source_hash() -> str:
    digest = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n".encode())
    for path in _source_files():
        digest.update(str(path.relative_to(PACKAGE_ROOT)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stage_package(dest: Path) -> Path:
    """Lay out an importable ``kneecosim`` package (models + fmus) under dest."""
    pkg = dest / "kneecosim"
    for sub, folder in SOURCE_DIRS.items():
        target = pkg / sub if sub else pkg
        target.mkdir(parents=True, exist_ok=True)
        for path in folder.iterdir():
            if path.is_file() and path.suffix == ".py":
                shutil.copy2(path, target / path.name)
            elif path.is_dir() and path.name != "__pycache__" and sub:
                shutil.copytree(
                    path, target / path.name, ignore=shutil.ignore_patterns("__pycache__")
                )
    return pkg


def build_fmu(name: str, build_dir: Path | None = None, force: bool = False) -> Path:
    """Build one FMU (if stale) and return its path."""
    cls = adapter_class(name)
    build_dir = Path(build_dir or default_build_dir())
    build_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = build_dir / f"{name}.fmu"
    stamp = build_dir / f"{name}.fmu.sha256"
    wanted = source_hash()
    if not force and fmu_path.exists() and stamp.exists() and stamp.read_text() == wanted:
        return fmu_path
    if name in TWINS:
        build_twin_fmu(name, cls, fmu_path)
        stamp.write_text(wanted)
        return fmu_path
    if name in NATIVE_SOURCES:
        from kneecosim.fmus.native_fmu import build_native_fmu

        build_native_fmu(name, cls, NATIVE_SOURCES[name], fmu_path)
        stamp.write_text(wanted)
        return fmu_path
    with tempfile.TemporaryDirectory(prefix="kneecosim_build_") as tmp:
        tmp_path = Path(tmp)
        pkg = _stage_package(tmp_path / "stage")
        module_name, class_name = ADAPTERS[name].split(":")
        script = tmp_path / f"kneecosim_fmu_{name}.py"
        script.write_text(
            f'"""Entry module of the kneecosim {name} FMU."""\n'
            f"from kneecosim.fmus.{module_name} import {class_name}  # noqa: F401\n"
            "\n"
            "# pythonfmu 0.7 releases one reference to this module's namespace when it\n"
            "# instantiates the FMU; this one keeps the namespace alive for the first instance,\n"
            "# BlockAdapter.__init__ adds one for each next instance (fmus/base.py).\n"
            "_NAMESPACE = globals()\n"
        )
        built = FmuBuilder.build_FMU(script, dest=tmp_path, project_files=[pkg], **BUILD_OPTIONS)
        for hook in POSTPROCESSORS:
            hook(Path(built), cls)
        shutil.move(str(built), fmu_path)
    stamp.write_text(wanted)
    return fmu_path


def build_all(
    names: Iterable[str] | None = None, build_dir: Path | None = None, force: bool = False
) -> list[Path]:
    """Build several FMUs. Without a C compiler the native ones are skipped (with a warning)
    when others are built too; asked for alone, a native FMU fails with the reason."""
    names = list(names or sorted(ADAPTERS))
    if len(names) > 1 and any(n in NATIVE_SOURCES for n in names):
        from kneecosim.fmus.native_fmu import find_compiler

        if find_compiler() is None:
            skipped = [n for n in names if n in NATIVE_SOURCES]
            names = [n for n in names if n not in NATIVE_SOURCES]
            print(
                f"kneecosim: warning: no C compiler, not building {', '.join(skipped)}",
                file=sys.stderr,
            )
    return [build_fmu(n, build_dir, force) for n in names]
