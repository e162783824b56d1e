"""Native C FMUs: compile C sources against fmpy's FMI headers into an FMI 2.0/3.0 CS archive.

``kneecosim build KneeJointC`` makes the knee plant a second time, in C
(``native/knee_joint.c``), with no Python at run time; it is built like the other native twins
(:func:`kneecosim.fmus.native_twins.build_twin_fmu`, on the shared runtime ``twin_core.h``).
Their modelDescription.xml is the Python adapter's (:func:`native_model_description`:
pythonfmu's ``to_xml``, completed by :mod:`kneecosim.fmus.model_description`; FMI 3.0:
:func:`native_model_description3`, from :mod:`kneecosim.fmus.model_description3`).

The helpers (:func:`compile_shared`, :func:`package_fmu`) also build the tiny foreign FMUs the
tests use. Compiler: ``$CC``, else ``cc``/``gcc``/``clang`` on PATH.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Iterable
from pathlib import Path
from xml.etree import ElementTree as ET

#: C compiler flags: strict IEEE double arithmetic (no FMA contraction, no fast-math), so the C
#: plant computes the same bits as the Python one for the same sequence of operations.
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math", "-Wall")


class NativeBuildError(RuntimeError):
    """The C compiler is missing or failed; the message says which and why."""


def fmi_headers_dir() -> Path:
    """The FMI 2.0 / 3.0 headers fmpy ships (``fmpy/c-code``)."""
    import fmpy

    path = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (path / "fmi2Functions.h").exists():
        raise NativeBuildError(f"fmpy's FMI headers not found in {path}")
    return path


def find_compiler() -> str | None:
    """``$CC`` or the first of cc, gcc, clang on PATH (None if there is none)."""
    env = os.environ.get("CC")
    if env and shutil.which(env):
        return shutil.which(env)
    for name in ("cc", "gcc", "clang"):
        found = shutil.which(name)
        if found:
            return found
    return None


def platform_folder(fmi_version: str = "2.0") -> str:
    """binaries/<folder> for this machine (FMI 2: linux64..., FMI 3: x86_64-linux...)."""
    machine = platform.machine().lower()
    system = platform.system().lower()
    if fmi_version.startswith("3"):
        arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
        return f"{arch}-{ {'darwin': 'darwin', 'windows': 'windows'}.get(system, 'linux') }"
    bits = "64" if machine in ("x86_64", "amd64", "aarch64", "arm64") else "32"
    return {"darwin": "darwin", "windows": "win"}.get(system, "linux") + bits


def shared_library_suffix() -> str:
    """The file suffix of a shared library on this platform (``.so``, ``.dylib``, ``.dll``)."""
    return {"Darwin": ".dylib", "Windows": ".dll"}.get(platform.system(), ".so")


def compile_shared(
    sources: Iterable[Path], output: Path, include_dirs: Iterable[Path] = (), defines=()
) -> Path:
    """Compile C sources into a shared library with the system compiler."""
    cc = find_compiler()
    if cc is None:
        raise NativeBuildError("no C compiler found (set $CC, or install cc/gcc/clang)")
    cmd = [cc, *CFLAGS, f"-I{fmi_headers_dir()}"]
    cmd += [f"-I{d}" for d in include_dirs]
    cmd += [f"-D{d}" for d in defines]
    cmd += ["-o", str(output), *map(str, sources), "-lm"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise NativeBuildError(
            f"C compilation failed ({' '.join(cmd)}):\n{result.stderr.strip() or result.stdout}"
        )
    return output


def package_fmu(
    fmu_path: Path,
    model_description: bytes,
    library: Path,
    model_identifier: str,
    fmi_version: str = "2.0",
    sources: Iterable[Path] = (),
) -> Path:
    """Zip modelDescription.xml, binaries/<platform>/<id><ext> and sources/ into an FMU."""
    from kneecosim.fmus.python_fmu import write_fmu  # deterministic archive

    binary = f"binaries/{platform_folder(fmi_version)}/{model_identifier}"
    binary += shared_library_suffix()
    entries = {"modelDescription.xml": model_description, binary: Path(library).read_bytes()}
    for src in sources:
        entries[f"sources/{Path(src).name}"] = Path(src).read_bytes()
    return write_fmu(Path(fmu_path), entries, executables=[binary])


# -- the native FMUs' modelDescription.xml: the Python adapter's ----------------------------
def native_model_description(adapter: type, model_identifier: str, guid: str) -> bytes:
    """The adapter's modelDescription.xml (as a pythonfmu build writes and completes it),
    renamed to the native model identifier."""
    from kneecosim.fmus.build import BUILD_OPTIONS
    from kneecosim.fmus.model_description import complete_description

    instance = adapter(instance_name="native_description")
    root = instance.to_xml({**BUILD_OPTIONS, "needsExecutionTool": False})  # plain C
    root.attrib.pop("generationDateAndTime", None)  # the archive must not depend on the clock
    root.set("modelName", model_identifier)
    root.set("guid", guid)
    root.set("generationTool", "kneecosim native C build (fmus/native_fmu.py)")
    cs = root.find("CoSimulation")
    assert cs is not None
    cs.set("modelIdentifier", model_identifier)
    cs.set("canNotUseMemoryManagementFunctions", "true")
    cs.set("canBeInstantiatedOnlyOncePerProcess", "false")
    text = complete_description(ET.tostring(root, encoding="UTF-8"), adapter)
    root = ET.fromstring(text)  # make the description say it is the C implementation
    root.set("description", f"Native C implementation. {root.get('description', '')}".strip())
    body = ET.tostring(root, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + body).encode("utf-8")


def native_model_description3(adapter: type, model_identifier: str, token: str) -> bytes:
    """The adapter's FMI 3.0 modelDescription.xml (as ``build --fmi 3`` writes it for the
    Python FMU: the same Var declarations), for the native FMI 3.0 build of a twin."""
    from kneecosim.fmus.build import build_options
    from kneecosim.fmus.model_description3 import fmi3_description

    options = {**build_options(adapter), "needsExecutionTool": False}  # plain C
    root = ET.fromstring(fmi3_description(adapter, model_identifier, token, options))
    root.set("generationTool", "kneecosim native C build (fmus/native_fmu.py)")
    root.set("description", f"Native C implementation. {root.get('description', '')}".strip())
    body = ET.tostring(root, encoding="unicode")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + body).encode("utf-8")


# -- small foreign FMUs from C source text (the tests' "other tools") ---------------------------
def stub_source(function_names: Iterable[str], status: int = 3) -> str:
    """C source defining each function as ``int name(void) { return status; }``.

    For FMI functions an FMU does not support but a loader looks up by name (fmpy resolves every
    function of the standard when it loads a library): compiled in a translation unit of its own,
    without the FMI headers, each returns ``status`` (3 = fmi2Error / fmi3Error) if ever called.
    """
    lines = ["/* Unsupported FMI functions: each returns an error status. */"]
    for name in sorted(set(function_names)):
        lines.append(
            f'__attribute__((visibility("default"))) int {name}(void) {{ return {int(status)}; }}'
        )
    return "\n".join(lines) + "\n"


def build_c_fmu(
    fmu_path: Path,
    model_identifier: str,
    model_description: str | bytes,
    sources: dict[str, str],
    fmi_version: str = "2.0",
    stubs: Iterable[str] = (),
) -> Path:
    """Compile C sources (file name -> text) and package them with a modelDescription.xml."""
    with tempfile.TemporaryDirectory(prefix=f"kneecosim_{model_identifier}_") as tmp:
        tmp_path = Path(tmp)
        files = []
        for name, text in sources.items():
            (tmp_path / name).write_text(text)
            files.append(tmp_path / name)
        stub_list = list(stubs)
        if stub_list:
            (tmp_path / "stubs.c").write_text(stub_source(stub_list))
            files.append(tmp_path / "stubs.c")
        library = compile_shared(
            files, tmp_path / f"{model_identifier}{shared_library_suffix()}", [tmp_path]
        )
        xml = model_description
        if isinstance(xml, str):
            xml = xml.encode("utf-8")
        return package_fmu(
            Path(fmu_path), xml, library, model_identifier, fmi_version, sources=files
        )
