"""Native C twins of the kneecosim blocks: FMUs with no Python in the host.

Each twin is one C source in ``fmus/native/`` (``<block>_c.c``) that mirrors its ``models/``
module function by function, on the shared entry points of ``twin_core.h`` (FMI 2.0:
``twin_fmi2.h``; FMI 3.0: ``twin_fmi3.h``, the same source compiled with ``-DTWIN_FMI3``) and
the Python float semantics of ``twin_pymath.h``. Its interface is generated at build time from the
SAME :class:`~kneecosim.fmus.base.Var` declarations as the Python adapter: a header of value
references, types, causalities and start values (``<block>_c_vars.h``, every FMI 2.0 type) and
the modelDescription.xml (:func:`kneecosim.fmus.native_fmu.native_model_description`; FMI 3.0:
:func:`~kneecosim.fmus.native_fmu.native_model_description3`). Rename,
add or reorder a variable in the adapter and the C build follows or fails to compile.

``TWINS`` maps the twin's FMU name to the Python FMU it replaces and its C source; ``kneecosim
build --native`` builds them, ``kneecosim run --native`` swaps them in (:func:`native_swaps`).
"""

from __future__ import annotations

import hashlib
import importlib.resources
import math
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

from kneecosim.fmus.native_fmu import (
    NativeBuildError,
    compile_shared,
    native_model_description,
    native_model_description3,
    package_fmu,
    shared_library_suffix,
    stub_source,
)

#: Longest String parameter a twin holds (bytes, terminating NUL included).
STRING_CAP = 4096
#: Shared C files every twin is compiled with.
RUNTIME_FILES = (
    "twin_fmi.h",
    "twin_core.h",
    "twin_fmi2.h",
    "twin_fmi3.h",
    "twin_pymath.h",
    "demar_model.h",
    "hill_model.h",
    "emg_model.h",
    "numpy_random.h",
    "orthosis_hardware_model.h",
)


@dataclass(frozen=True)
class Twin:
    """A native twin: its FMU name, the Python FMU it mirrors and its C source file.

    ``source`` is a file name in ``fmus/native/`` for kneecosim's own twins, or the path of
    your own C source (an absolute path: see docs/write_a_block.md).
    """

    name: str
    python_fmu: str
    source: str
    numpy_random: bool = False  # links numpy's libnpyrandom (numpy_random.h)
    daqp: bool = False  # compiles DAQP's C library in (the MPC's QP solver)


#: Twin FMU name -> Twin. Only complete twins whose differential tests pass are listed.
TWINS: dict[str, Twin] = {
    t.name: t
    for t in (
        Twin("StimulatorC", "Stimulator", "stimulator_c.c"),
        Twin("ReferenceC", "Reference", "reference_c.c"),
        Twin("DemarQuadricepsC", "DemarQuadriceps", "demar_quadriceps_c.c"),
        Twin("OrthosisControllerC", "OrthosisController", "orthosis_controller_c.c"),
        Twin("EmgTorqueEstimatorC", "EmgTorqueEstimator", "emg_torque_estimator_c.c"),
        Twin("WearerC", "Wearer", "wearer_c.c", numpy_random=True),
        Twin("FesControllerC", "FesController", "fes_controller_c.c", daqp=True),
        Twin("OrthosisEncoderC", "OrthosisEncoder", "orthosis_encoder_c.c", numpy_random=True),
        Twin("OrthosisMotorC", "OrthosisMotor", "orthosis_motor_c.c"),
    )
}


#: The native knee plant, on the same runtime; listed apart from TWINS, as
#: kneecosim.fmus.build.NATIVE_SOURCES, because it predates the twins and ships in the wheel.
KNEE_JOINT_TWIN = Twin("KneeJointC", "KneeJoint", "knee_joint.c")


def native_swaps() -> dict[str, str]:
    """Python FMU name -> its native twin (KneeJoint -> KneeJointC included)."""
    swaps = {t.python_fmu: t.name for t in TWINS.values()}
    swaps[KNEE_JOINT_TWIN.python_fmu] = KNEE_JOINT_TWIN.name
    return swaps


def native_source(filename: str) -> bytes:
    """Bytes of a file of ``kneecosim.fmus.native`` (found through importlib.resources)."""
    return importlib.resources.files("kneecosim.fmus.native").joinpath(filename).read_bytes()


def twin_source(twin: Twin) -> bytes:
    """The twin's C source: your own file (an absolute path) or one of ``fmus/native/``."""
    path = Path(twin.source)
    return path.read_bytes() if path.is_absolute() else native_source(twin.source)


def _c_identifier(adapter: type, name: str) -> str:
    if not name.replace("_", "").isalnum() or name[0].isdigit():
        raise NativeBuildError(f"{adapter.__name__}.{name} is not a C identifier")
    return name


def _c_string(text: str) -> str:
    data = text.encode("utf-8")
    if len(data) >= STRING_CAP:
        raise NativeBuildError(f"string start value longer than {STRING_CAP - 1} bytes")
    return (
        '"'
        + "".join(chr(b) if 32 <= b < 127 and b not in (34, 92) else f"\\{b:03o}" for b in data)
        + '"'
    )


def _c_double(x: float) -> str:
    """A C literal of exactly x (repr round-trips; math.h's INFINITY and NAN otherwise)."""
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    return repr(x)


_TYPE_LETTER = {"real": "R", "integer": "I", "boolean": "B", "string": "S"}


def variables_header(adapter: type, model_identifier: str, guid: str) -> str:
    """The twin's ``<block>_c_vars.h``: for every variable, in declaration order (= value
    reference, as pythonfmu numbers them), ``VR_<name>``; per value reference its type letter
    (R/I/B/S), causality (p/i/o) and variability (f/t/c/d); start values by type."""
    variables = adapter.VARIABLES
    strings = [v for v in variables if v.kind == "string"]
    lines = [
        f"/* Generated by kneecosim.fmus.native_twins from {adapter.__module__}."
        f"{adapter.__name__}.VARIABLES: do not edit. */",
        f"#ifndef {model_identifier.upper()}_VARS_H",
        f"#define {model_identifier.upper()}_VARS_H",
        f'#define MODEL_IDENTIFIER_STRING "{model_identifier}"',
        f'#define MODEL_GUID "{guid}"',
        f"#define N_VARS {len(variables)}",
        f"#define N_STRINGS {len(strings)}",
        f"#define STRING_CAP {STRING_CAP}",
    ]
    reals, ints = [], []
    for vr, var in enumerate(variables):
        name = _c_identifier(adapter, var.name)
        lines.append(f"#define VR_{name} {vr}u")
        reals.append(_c_double(float(var.start)) if var.kind == "real" else "0.0")
        ints.append(str(int(var.start)) if var.kind in ("integer", "boolean") else "0")
    for slot, var in enumerate(strings):
        lines.append(f"#define SLOT_{var.name} {slot}")
    lines.append(f'#define TYPES "{"".join(_TYPE_LETTER[v.kind] for v in variables)}"')
    lines.append(f'#define CAUSALITY "{"".join(v.causality[0] for v in variables)}"')
    lines.append(f'#define VARIABILITY "{"".join(v.variability[0] for v in variables)}"')
    lines.append(f"#define START_REALS {{ {', '.join(reals)} }}")
    lines.append(f"#define START_INTS {{ {', '.join(ints)} }}")
    if strings:
        lines.append(
            f"#define START_STRINGS {{ {', '.join(_c_string(v.start) for v in strings)} }}"
        )
        vrs = ", ".join(f"VR_{v.name}" for v in strings)
        lines.append(f"#define STRING_VRS {{ {vrs} }}")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def numpy_random_library() -> tuple[Path, Path]:
    """numpy's C random library and the folder of its bitgen.h: the static library numpy ships
    for C extensions (numpy/random/lib), linked into the FMU, so its Gaussian draws are numpy's."""
    import numpy as np

    root = Path(np.__file__).resolve().parent
    names = ("libnpyrandom.a", "npyrandom.lib")
    library = next(
        (root / "random" / "lib" / n for n in names if (root / "random" / "lib" / n).exists()), None
    )
    header_dir = Path(np.get_include()) / "numpy" / "random"
    if library is None or not (header_dir / "bitgen.h").exists():
        raise NativeBuildError(
            f"numpy {np.__version__} in {root} ships no C random library (random/lib/"
            "libnpyrandom.a) or no numpy/random/bitgen.h: the EMG-noise twin cannot be built"
        )
    return library, header_dir


def source_digest(twin: Twin, adapter: type) -> str:
    """sha256 of what the twin is built from: its C source, the runtime, its generated header."""
    digest = hashlib.sha256(twin_source(twin))
    for name in RUNTIME_FILES:
        digest.update(native_source(name))
    digest.update(variables_header(adapter, twin.name, "").encode())
    digest.update(data_header(twin).encode())
    if twin.numpy_random:
        digest.update(numpy_random_library()[0].read_bytes())
    if twin.daqp:
        from importlib.metadata import version

        digest.update(f"daqp {version('daqp')}".encode())
    return digest.hexdigest()


def data_header(twin: Twin) -> str:
    """The twin's generated model constants (kneecosim.fmus.native_data), "" if it has none."""
    from kneecosim.fmus.native_data import DATA

    make = DATA.get(twin.name)
    return make() if make is not None else ""


def build_twin_fmu(
    name: str, adapter: type, fmu_path: Path, fmi_version: str = "2.0", twin: Twin | None = None
) -> Path:
    """Compile a native twin with its adapter's generated header into an FMU.

    Parameters
    ----------
    name : str
        The twin's FMU name (its model identifier), e.g. ``"StimulatorC"``.
    adapter : type
        The Python adapter whose ``Var`` declarations the twin implements.
    fmu_path : Path
        Where to write the FMU.
    fmi_version : str
        ``"2.0"``, or ``"3.0"`` for the same C source as an FMI 3.0 FMU (``-DTWIN_FMI3``; the
        FMI 3.0 functions a twin does not offer come from a stub, as in the Python FMUs'
        loader).
    twin : Twin, optional
        Your own twin (its ``source`` an absolute path); by default kneecosim's twin ``name``.

    Returns
    -------
    Path
        ``fmu_path``.
    """
    from kneecosim.fmus.python_fmu import FMI3_UNSUPPORTED

    fmi3 = str(fmi_version).startswith("3")
    if twin is None:
        twin = KNEE_JOINT_TWIN if name == KNEE_JOINT_TWIN.name else TWINS[name]
    key = f"kneecosim:{name}:{source_digest(twin, adapter)}"
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"{key}:fmi3" if fmi3 else key))
    with tempfile.TemporaryDirectory(prefix=f"kneecosim_{name}_") as tmp:
        work = Path(tmp)
        source = work / Path(twin.source).name
        source.write_bytes(twin_source(twin))
        files = [source]
        for filename in RUNTIME_FILES:
            (work / filename).write_bytes(native_source(filename))
            files.append(work / filename)
        header = work / f"{source.stem}_vars.h"
        header.write_text(variables_header(adapter, name, guid))
        generated = [header]
        data = data_header(twin)
        if data:
            generated.append(work / f"{source.stem}_data.h")
            generated[-1].write_text(data)
        inputs, include_dirs = [source], [work]
        if fmi3:
            generated.append(work / "twin_fmi3_stubs.c")
            generated[-1].write_text(stub_source(FMI3_UNSUPPORTED))
            inputs.append(generated[-1])
        if twin.numpy_random:
            library_path, header_dir = numpy_random_library()
            inputs.append(library_path)
            include_dirs.append(header_dir)
        if twin.daqp:
            from kneecosim.fmus.daqp_source import daqp_sources

            daqp_c, daqp_include = daqp_sources()
            inputs += daqp_c
            include_dirs.append(daqp_include)
        library = compile_shared(
            inputs,
            work / f"{name}{shared_library_suffix()}",
            include_dirs=include_dirs,
            defines=("TWIN_FMI3",) if fmi3 else (),
        )
        if fmi3:
            description = native_model_description3(adapter, name, guid)
        else:
            description = native_model_description(adapter, name, guid)
        return package_fmu(
            fmu_path,
            description,
            library,
            name,
            fmi_version="3.0" if fmi3 else "2.0",
            sources=[*files, *generated],
        )
