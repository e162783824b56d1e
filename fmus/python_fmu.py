"""Package a Python block as an FMU driven by kneecosim's own loader (``native/pyfmu_*.c``).

The FMU holds, besides its modelDescription.xml:

- ``binaries/<platform>/<id>.so``: the loader, compiled here with the system C compiler from
  ``native/pyfmu_core.c``, ``pyfmu_python.c``, ``pyfmu_values.c`` and ``pyfmu_fmi2.c``
  (FMI 2.0) or ``pyfmu_fmi3.c`` (FMI 3.0). Not linked against libpython: it finds or starts
  Python itself;
- ``resources/kneecosim_loader.txt``: the instantiation token, the entry module and class, and
  the Python that built the FMU (libpython, prefix, site directories, version);
- ``resources/<module>.py`` and ``resources/kneecosim/``: the entry module and the kneecosim
  package (models and adapters), read through importlib.resources, so a wheel install builds
  the same FMU as a source checkout;
- ``sources/``: the loader's C sources.

The archive is deterministic: entries sorted, fixed timestamps and permissions, a GUID derived
from the model description. The same sources and Python give a byte-identical .fmu.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import importlib.util
import os
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from kneecosim.fmus.native_fmu import (
    NativeBuildError,
    find_compiler,
    fmi_headers_dir,
    platform_folder,
    shared_library_suffix,
    stub_source,
)

#: What the kneecosim FMUs import at run time (kneecosim itself is bundled in each FMU).
RUNTIME_PACKAGES = ("numpy", "scipy", "daqp", "control", "pythonfmu", "pylsl")
CONFIG_NAME = "kneecosim_loader.txt"
_LOADER_COMMON = (
    "pyfmu_core.h",
    "pyfmu_python.h",
    "pyfmu_core.c",
    "pyfmu_python.c",
    "pyfmu_values.c",
    "pyfmu_config.c",
)
LOADER_FILES = {
    "2.0": (*_LOADER_COMMON, "pyfmu_fmi2.c"),
    "3.0": (*_LOADER_COMMON, "pyfmu_fmi3.c"),
}
#: FMI 3.0 functions the loader does not implement: a stub returning fmi3Error each.
FMI3_UNSUPPORTED = (
    "fmi3EnterEventMode fmi3GetFloat32 fmi3GetInt8 fmi3GetUInt8 fmi3GetInt16 fmi3GetUInt16 "
    "fmi3GetUInt32 fmi3GetInt64 fmi3GetUInt64 fmi3GetBinary fmi3GetClock fmi3SetFloat32 "
    "fmi3SetInt8 fmi3SetUInt8 fmi3SetInt16 fmi3SetUInt16 fmi3SetUInt32 fmi3SetInt64 "
    "fmi3SetUInt64 fmi3SetBinary fmi3SetClock fmi3GetNumberOfVariableDependencies "
    "fmi3GetVariableDependencies fmi3GetDirectionalDerivative fmi3GetAdjointDerivative "
    "fmi3EnterConfigurationMode fmi3ExitConfigurationMode fmi3GetIntervalDecimal "
    "fmi3GetIntervalFraction fmi3GetShiftDecimal fmi3GetShiftFraction fmi3SetIntervalDecimal "
    "fmi3SetIntervalFraction fmi3SetShiftDecimal fmi3SetShiftFraction "
    "fmi3EvaluateDiscreteStates fmi3UpdateDiscreteStates fmi3EnterContinuousTimeMode "
    "fmi3CompletedIntegratorStep fmi3SetTime fmi3SetContinuousStates "
    "fmi3GetContinuousStateDerivatives fmi3GetEventIndicators fmi3GetContinuousStates "
    "fmi3GetNominalsOfContinuousStates fmi3GetNumberOfEventIndicators "
    "fmi3GetNumberOfContinuousStates fmi3GetOutputDerivatives fmi3ActivateModelPartition"
).split()
LOADER_CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
GUID_PLACEHOLDER = "00000000-0000-0000-0000-000000000000"


# -- the Python that builds the FMU --------------------------------------------------------------
def find_libpython() -> str | None:
    """The shared libpython of the running interpreter (None for a static build)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    for name in (sysconfig.get_config_var("INSTSONAME"), sysconfig.get_config_var("LDLIBRARY")):
        if name and (libdir / name).is_file():
            return str((libdir / name).resolve())
    return None


def package_root(name: str) -> str | None:
    """The sys.path entry a package is imported from (None if it is not installed)."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin:
        return None
    origin = Path(spec.origin)
    top = origin.parent.parent if origin.name == "__init__.py" else origin.parent
    return str(top.resolve())


def python_settings() -> dict[str, Any]:
    """library, home, version and site directories of this Python, as an FMU records them.

    The directories: this Python's site-packages (``site.getsitepackages``, which covers a venv
    and its base), then the roots of the run-time packages if they come from elsewhere.
    """
    import site

    paths: list[str] = []
    for entry in [*site.getsitepackages(), *(package_root(n) for n in RUNTIME_PACKAGES)]:
        if entry and Path(entry).is_dir() and entry not in paths:
            paths.append(entry)
    return {
        "library": find_libpython() or "",
        "home": sys.base_prefix,
        "version": f"{sys.version_info.major}.{sys.version_info.minor}",
        "paths": paths,
    }


def loader_config(token: str, module: str, class_name: str, settings: Mapping[str, Any]) -> str:
    """The loader's configuration file: the Python that built the FMU and the slave to load.

    Parameters
    ----------
    token : str
        The FMU's GUID / instantiation token.
    module, class_name : str
        Where the slave class is, in the FMU's ``resources/``.
    settings : Mapping
        The Python's ``library``, ``home``, ``version`` and ``paths``.

    Returns
    -------
    str
        The text of ``resources/kneecosim_loader.txt``.
    """
    lines = [
        "# kneecosim FMU loader: the Python that built this FMU (see docs/other_tools.md).",
        "# Overrides: KNEECOSIM_LIBPYTHON, KNEECOSIM_PYTHONHOME, KNEECOSIM_PYTHONPATH.",
        f"token={token}",
        f"module={module}",
        f"class={class_name}",
        f"library={settings['library']}",
        f"home={settings['home']}",
        f"version={settings['version']}",
        *(f"path={p}" for p in settings["paths"]),
    ]
    return "\n".join(lines) + "\n"


# -- the loader binary ---------------------------------------------------------------------------
def _native_bytes(name: str) -> bytes:
    return importlib.resources.files("kneecosim.fmus.native").joinpath(name).read_bytes()


def loader_sources(fmi_version: str) -> dict[str, bytes]:
    """The C sources of the loader binary for one FMI version, by file name."""
    return {name: _native_bytes(name) for name in LOADER_FILES[fmi_version]}


def pyconfig_flags() -> tuple[str, ...]:
    """Compiler flags for the loader's PyConfig start-up (pyfmu_config.c): the building
    Python's headers, where it ships them; without them the loader starts Python the
    pre-PEP 587 way."""
    import sysconfig

    include = sysconfig.get_paths().get("include")
    if include and Path(include, "Python.h").exists():
        return ("-DPF_PYCONFIG", f"-I{include}")
    return ()


def compile_loader(fmi_version: str, cache_dir: Path) -> bytes:
    """The loader library for one FMI version (compiled once per source version into
    ``cache_dir``; the same sources and compiler give the same bytes)."""
    cc = find_compiler()
    if cc is None:
        raise NativeBuildError(
            "no C compiler found: the Python FMUs' loader is compiled at build time "
            "(set $CC, or install cc/gcc/clang)"
        )
    sources = loader_sources(fmi_version)
    if fmi_version.startswith("3"):
        sources["pyfmu_fmi3_stubs.c"] = stub_source(FMI3_UNSUPPORTED).encode()
    flags = (*LOADER_CFLAGS, *pyconfig_flags())
    digest = hashlib.sha256(repr((cc, flags, sorted(sources.items()))).encode())
    cached = cache_dir / f"pyfmu_fmi{fmi_version[0]}-{digest.hexdigest()[:16]}.so"
    if cached.exists():
        return cached.read_bytes()
    import subprocess

    cache_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="kneecosim_loader_") as tmp:
        for name, data in sources.items():
            Path(tmp, name).write_bytes(data)
        out = Path(tmp, "loader.so")
        c_files = sorted(n for n in sources if n.endswith(".c"))
        cmd = [cc, *flags, f"-I{fmi_headers_dir()}", "-I.", "-o", "loader.so", *c_files]
        result = subprocess.run(
            [*cmd, "-ldl", "-lpthread"], cwd=tmp, capture_output=True, text=True
        )
        if result.returncode != 0:
            raise NativeBuildError(
                f"compiling the FMU loader failed ({' '.join(cmd)}):\n{result.stderr.strip()}"
            )
        tmp_cached = cached.with_name(cached.name + f".{os.getpid()}.tmp")
        tmp_cached.write_bytes(out.read_bytes())
        tmp_cached.replace(cached)
    return cached.read_bytes()


# -- the bundled package -------------------------------------------------------------------------
#: Packages bundled in resources/ (their .py files; sub-packages are listed separately).
BUNDLED_PACKAGES = ("kneecosim", "kneecosim.models", "kneecosim.fmus")


def bundled_sources() -> dict[str, bytes]:
    """resources/ path -> bytes of every .py file of the bundled packages."""
    files: dict[str, bytes] = {}
    for package in BUNDLED_PACKAGES:
        folder = "/".join(package.split("."))
        for item in importlib.resources.files(package).iterdir():
            if item.is_file() and item.name.endswith(".py"):
                files[f"{folder}/{item.name}"] = item.read_bytes()
    return dict(sorted(files.items()))


# -- the archive ---------------------------------------------------------------------------------
def write_fmu(
    fmu_path: Path, entries: Mapping[str, bytes], executables: Iterable[str] = ()
) -> Path:
    """Write a zip deterministically: sorted names, fixed time stamps and permissions."""
    executables = set(executables)
    fmu_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = fmu_path.with_name(fmu_path.name + f".{os.getpid()}.tmp")
    with zipfile.ZipFile(tmp, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = (0o100755 if name in executables else 0o100644) << 16
            zf.writestr(info, entries[name], compresslevel=9)
    os.replace(tmp, fmu_path)
    return fmu_path


def derive_guid(description: bytes) -> str:
    """A GUID that is a function of the model description (written with the placeholder)."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, hashlib.sha256(description).hexdigest()))


def model_description(
    cls: type, name: str, fmi_version: str, options: Mapping[str, Any]
) -> tuple[bytes, str]:
    """(modelDescription.xml, GUID) of a slave class for FMI 2.0 or 3.0."""
    if fmi_version.startswith("3"):
        from kneecosim.fmus.model_description3 import fmi3_description

        text = fmi3_description(cls, name, GUID_PLACEHOLDER, options)
    else:
        text = fmi2_description(cls, name, options)
    guid = derive_guid(text)
    return text.replace(GUID_PLACEHOLDER.encode(), guid.encode()), guid


def generation_tool() -> str:
    """The ``generationTool`` attribute of a built FMU's model description."""
    import pythonfmu

    from kneecosim import __version__

    return f"kneecosim {__version__} (loader fmus/native/pyfmu; pythonfmu {pythonfmu.__version__})"


def fmi2_description(cls: type, name: str, options: Mapping[str, Any]) -> bytes:
    """pythonfmu's description of the class, completed from its Var declarations."""
    from xml.etree import ElementTree as ET

    from kneecosim.fmus.model_description import complete_description

    slave = cls(instance_name="description")
    root = slave.to_xml({k: v for k, v in options.items()})
    root.set("modelName", name)
    root.set("guid", GUID_PLACEHOLDER)
    root.set("generationTool", generation_tool())
    root.attrib.pop("generationDateAndTime", None)  # the archive must not depend on the clock
    cs = root.find("CoSimulation")
    assert cs is not None
    cs.set("modelIdentifier", name)
    xml = ET.tostring(root, encoding="UTF-8")
    if getattr(cls, "VARIABLES", None):
        return complete_description(xml, cls)
    return xml


def build_python_fmu(
    name: str,
    cls: type,
    module: str,
    module_source: bytes,
    fmu_path: Path,
    cache_dir: Path,
    fmi_version: str = "2.0",
    options: Mapping[str, Any] | None = None,
) -> Path:
    """Package the slave class ``cls`` (defined in or imported by ``module_source``, which the
    FMU imports as ``module``) with the loader into ``fmu_path``."""
    fmi_version = "3.0" if str(fmi_version).startswith("3") else "2.0"
    description, guid = model_description(cls, name, fmi_version, options or {})
    binary = f"binaries/{platform_folder(fmi_version)}/{name}{shared_library_suffix()}"
    entries = {
        "modelDescription.xml": description,
        binary: compile_loader(fmi_version, cache_dir),
        f"resources/{CONFIG_NAME}": loader_config(
            guid, module, cls.__name__, python_settings()
        ).encode(),
        f"resources/{module}.py": module_source,
        **{f"resources/{path}": data for path, data in bundled_sources().items()},
        **{f"sources/{n}": data for n, data in loader_sources(fmi_version).items()},
    }
    return write_fmu(fmu_path, entries, executables=[binary])
