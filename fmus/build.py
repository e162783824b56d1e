"""Build the kneecosim FMUs (FMI 2.0 or 3.0 co-simulation) into a build folder.

A Python FMU is its adapter class (``kneecosim.fmus.<module>``), the kneecosim package bundled
in ``resources/`` and kneecosim's own loader binary (:mod:`kneecosim.fmus.python_fmu`), so it
runs wherever a Python with numpy, scipy, daqp, control and pythonfmu is found (by default the
Python that built it); its entry module has a distinctive top-level name
(``kneecosim_fmu_<Name>``) so that FMUs sharing one interpreter do not collide in
``sys.modules``. A build is skipped when the FMU on disk was made from identical sources.
FMI 3.0 FMUs go to ``<build folder>/fmi3/``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.resources
import os
import sys
from collections.abc import Iterable
from pathlib import Path

from kneecosim.fmus.native_twins import TWINS, build_twin_fmu

#: The repository root in a source checkout (scenarios/ live there); FMU sources are read
#: through importlib.resources, never from here.
PACKAGE_ROOT = Path(__file__).resolve().parent.parent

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
    "OrthosisEncoder": "orthosis_hardware:OrthosisEncoder",
    "OrthosisMotor": "orthosis_hardware:OrthosisMotor",
    "LslInlet": "lsl_inlet:LslInlet",  # live signals (Lab Streaming Layer)
    "LslOutlet": "lsl_outlet:LslOutlet",
    "KneeJointC": "knee_joint:KneeJoint",  # native C (NATIVE_SOURCES), KneeJoint's interface
}

#: Blocks that need something live to initialise (the inlet: its LSL stream); the tests that
#: cycle every FMU alone leave them out, tests/test_live.py runs them against a real stream.
LIVE_FMUS: dict[str, str] = {"LslInlet": "needs a live LSL stream to initialise"}

#: Blocks with no native twin, by design: they talk Lab Streaming Layer through pylsl.
NO_NATIVE_TWIN = ("LslInlet", "LslOutlet")

#: Native C FMUs: name -> C source in fmus/native/; its interface is its ADAPTERS entry's Vars.
NATIVE_SOURCES: dict[str, str] = {"KneeJointC": "knee_joint.c"}

# The native twins of the other blocks (kneecosim.fmus.native_twins).
ADAPTERS.update({n: ADAPTERS[t.python_fmu] for n, t in TWINS.items()})
NATIVE_SOURCES.update({n: t.source for n, t in TWINS.items()})

#: Capability flags every FMU declares. needsExecutionTool: a Python FMU runs only where a
#: Python with the run-time packages is installed (an execution environment outside the FMU);
#: the native C FMUs need nothing (native_fmu sets false).
BUILD_OPTIONS = dict(
    needsExecutionTool=True,
    canGetAndSetFMUstate=True,
    canSerializeFMUstate=True,
    canHandleVariableCommunicationStepSize=True,
)

FMI_VERSIONS = ("2.0", "3.0")


def build_options(cls: type) -> dict[str, bool]:
    """BUILD_OPTIONS for one adapter: a fixed-step block (``VARIABLE_STEP = False``, e.g. a
    sampled controller) says it cannot handle a variable communication step."""
    options = dict(BUILD_OPTIONS)
    options["canHandleVariableCommunicationStepSize"] = bool(getattr(cls, "VARIABLE_STEP", True))
    if not getattr(cls, "FMU_STATE", True):  # a live block cannot go back in time
        options["canGetAndSetFMUstate"] = options["canSerializeFMUstate"] = False
    return options


def default_build_dir() -> Path:
    """``$KNEECOSIM_FMU_DIR``, else ``build/fmus`` in a source checkout, else a user cache."""
    env = os.environ.get("KNEECOSIM_FMU_DIR")
    if env:
        return Path(env)
    if (PACKAGE_ROOT / "pyproject.toml").exists():
        return PACKAGE_ROOT / "build" / "fmus"
    return Path.home() / ".cache" / "kneecosim" / "fmus"


def adapter_class(name: str) -> type:
    """The adapter class of a kneecosim FMU.

    Parameters
    ----------
    name : str
        An FMU name of :data:`ADAPTERS`, e.g. ``"KneeJoint"``.

    Returns
    -------
    type
        The :class:`~kneecosim.fmus.base.BlockAdapter` subclass.

    Raises
    ------
    KeyError
        For a name kneecosim does not build, listing the known ones.
    """
    try:
        module_name, class_name = ADAPTERS[name].split(":")
    except KeyError:
        raise KeyError(
            f"unknown kneecosim FMU '{name}' (known: {', '.join(sorted(ADAPTERS))})"
        ) from None
    module = importlib.import_module(f"kneecosim.fmus.{module_name}")
    return getattr(module, class_name)


_HASHES: dict[tuple, str] = {}


def _sources_signature() -> tuple:
    """(name, size, mtime) of every file of the bundled packages and the native folder: the
    files ``source_hash`` reads, so that a changed one changes the signature."""
    from kneecosim.fmus.python_fmu import BUNDLED_PACKAGES

    entries = []
    for package in (*BUNDLED_PACKAGES, "kneecosim.fmus.native"):
        for item in importlib.resources.files(package).iterdir():
            try:
                st = os.stat(str(item))
            except (OSError, TypeError):  # not a plain file (a zip import): no memo
                return ()
            entries.append((str(item), st.st_size, st.st_mtime_ns))
    return tuple(entries)


def source_hash(fmi_version: str = "2.0") -> str:
    """sha256 of everything an FMU is made from: the bundled package, the loader and native
    sources, the Python that builds it and the pythonfmu version (memoised per process while
    no source file changes size or modification time)."""
    from kneecosim.fmus.python_fmu import python_settings

    signature = _sources_signature()
    key = (fmi_version, repr(sorted(python_settings().items())), signature)
    if signature and key in _HASHES:
        return _HASHES[key]
    digest = _source_hash(fmi_version)
    if signature:
        _HASHES[key] = digest
    return digest


def _source_hash(fmi_version: str) -> str:
    import pythonfmu

    from kneecosim.fmus.python_fmu import (
        _native_bytes,
        bundled_sources,
        loader_sources,
        python_settings,
    )

    digest = hashlib.sha256(f"pythonfmu {pythonfmu.__version__} fmi {fmi_version}\n".encode())
    digest.update(repr(sorted(python_settings().items())).encode())
    for path, data in bundled_sources().items():
        digest.update(path.encode() + b"\0" + data)
    for name, data in loader_sources(fmi_version).items():
        digest.update(name.encode() + b"\0" + data)
    from kneecosim.fmus.native_twins import RUNTIME_FILES

    for source in [*NATIVE_SOURCES.values(), *RUNTIME_FILES]:
        digest.update(_native_bytes(source))
    return digest.hexdigest()


def fmu_path_for(name: str, build_dir: Path, fmi_version: str = "2.0") -> Path:
    """Where ``build_fmu`` puts an FMU: ``<dir>/<Name>.fmu``, FMI 3.0 in ``<dir>/fmi3/``."""
    folder = build_dir / "fmi3" if str(fmi_version).startswith("3") else build_dir
    return folder / f"{name}.fmu"


def build_fmu(
    name: str, build_dir: Path | None = None, force: bool = False, fmi_version: str = "2.0"
) -> Path:
    """Build one FMU (if stale) and return its path."""
    from kneecosim.fmus.python_fmu import build_python_fmu

    fmi_version = "3.0" if str(fmi_version).startswith("3") else "2.0"
    if name not in ADAPTERS:
        adapter_class(name)  # the KeyError naming the known FMUs
    build_dir = Path(build_dir or default_build_dir())
    fmu_path = fmu_path_for(name, build_dir, fmi_version)
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    stamp = fmu_path.with_name(fmu_path.name + ".sha256")
    wanted = source_hash(fmi_version)
    if not force and fmu_path.exists() and stamp.exists() and stamp.read_text() == wanted:
        return fmu_path
    cls = adapter_class(name)  # imported only to build: an up-to-date FMU needs no models
    if name in TWINS or name in NATIVE_SOURCES:
        build_twin_fmu(name, cls, fmu_path, fmi_version)
    else:
        module_name, class_name = ADAPTERS[name].split(":")
        module = f"kneecosim_fmu_{name}"
        source = (
            f'"""Entry module of the kneecosim {name} FMU (imported by its loader)."""\n'
            f"from kneecosim.fmus.{module_name} import {class_name}  # noqa: F401\n"
        )
        build_python_fmu(
            name,
            cls,
            module,
            source.encode(),
            fmu_path,
            cache_dir=build_dir / ".loader",
            fmi_version=fmi_version,
            options=build_options(cls),
        )
    stamp.write_text(wanted)
    return fmu_path


def build_all(
    names: Iterable[str] | None = None,
    build_dir: Path | None = None,
    force: bool = False,
    fmi_version: str = "2.0",
) -> list[Path]:
    """Build several FMUs. Without a C compiler the native ones are skipped (with a warning)
    when others are built too; asked for alone, a native FMU fails with the reason. Every FMU,
    native ones included, has an FMI 3.0 build."""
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
    return [build_fmu(n, build_dir, force, fmi_version) for n in names]


def build_script_fmu(
    script: Path,
    class_name: str,
    fmu_path: Path,
    fmi_version: str = "2.0",
    options: dict[str, bool] | None = None,
) -> Path:
    """Build an FMU from a Python file defining a slave class (a BlockAdapter or any pythonfmu
    ``Fmi2Slave``), with kneecosim's loader; the FMU imports the file under its own stem."""
    import importlib.util

    from kneecosim.fmus.python_fmu import build_python_fmu

    script = Path(script)
    spec = importlib.util.spec_from_file_location(f"{script.stem}__build", script)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    cls = getattr(module, class_name)
    return build_python_fmu(
        class_name,
        cls,
        script.stem,
        script.read_bytes(),
        Path(fmu_path),
        cache_dir=default_build_dir() / ".loader",
        fmi_version=fmi_version,
        options=options if options is not None else build_options(cls),
    )
