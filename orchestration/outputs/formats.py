"""Result files of a run: the units sidecar ``results.json`` and the MATLAB / Parquet writers.

``results.csv`` is streamed row by row by
:class:`~kneecosim.orchestration.outputs.recorder.Recorder`
(whole rows whatever stops the run). With ``--format mat`` or ``--format parquet`` the rows are
kept in memory and written here when the run ends, failed or not. Every format comes with
``results.json``: one entry per column with its unit, type, causality and description, read from
the FMU's model description, so the data file itself stays plain.

MATLAB names cannot contain dots, so ``results.mat`` holds one struct per instance:
column ``knee.phi`` is ``knee.phi`` in MATLAB (struct ``knee``, field ``phi``) and ``time`` is a
top-level vector. A name that is not a MATLAB identifier is made one (every other character
becomes ``_``, a leading digit or ``_`` gets an ``x`` in front, at most 63 characters, a clash gets
``_2``...); ``results.json`` and the ``kneecosim_columns`` cell array give the mapping.
``kneecosim_data`` is the whole table as one matrix in CSV column order.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: ``--format`` choices, and the file each writes.
FORMATS: dict[str, str] = {"csv": "results.csv", "mat": "results.mat", "parquet": "results.parquet"}
#: ``--figure-format`` choices (PNG is always written).
FIGURE_FORMATS: tuple[str, ...] = ("svg", "pdf")
#: Top-level names results.mat uses besides the instance structs.
MAT_META = ("time", "kneecosim_columns", "kneecosim_units", "kneecosim_matlab", "kneecosim_data")
MATLAB_NAME_MAX = 63  # MATLAB's namelengthmax


class OutputFormatError(ValueError):
    """An output format that cannot be written here (bad input: exit status 2)."""


@dataclass(frozen=True)
class Column:
    """One recorded column: its name in every format and what the FMU declares about it."""

    name: str
    unit: str | None
    description: str | None = None
    instance: str | None = None
    variable: str | None = None
    causality: str | None = None
    type: str | None = None
    matlab: str = ""


def check_formats(output_format: str, figure_formats: Iterable[str] = ()) -> None:
    """Refuse an unknown or unavailable format before the run starts.

    Raises
    ------
    OutputFormatError
        One line naming the format and what to do.
    """
    if output_format not in FORMATS:
        raise OutputFormatError(
            f"--format {output_format}: unknown format (choose one of {', '.join(FORMATS)})"
        )
    if output_format == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise OutputFormatError(
                "--format parquet needs pyarrow: pip install 'kneecosim[parquet]'"
            ) from None
    for fmt in figure_formats:
        if fmt not in FIGURE_FORMATS:
            raise OutputFormatError(
                f"--figure-format {fmt}: unknown figure format "
                f"(PNG is always written; add {' or '.join(FIGURE_FORMATS)})"
            )


def _identifier(text: str) -> str:
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    if not name or not name[0].isalpha():
        name = "x" + name
    return name[:MATLAB_NAME_MAX]


def _unique(name: str, taken: set[str]) -> str:
    candidate, k = name, 2
    while candidate in taken:
        suffix = f"_{k}"
        candidate = name[: MATLAB_NAME_MAX - len(suffix)] + suffix
        k += 1
    taken.add(candidate)
    return candidate


def matlab_names(names: Sequence[str]) -> dict[str, str]:
    """MATLAB path of each column: ``"knee.phi" -> "knee.phi"``, ``"a.v[2]" -> "a.v_2_"``.

    The part before the first dot is the struct (the instance), the rest its field; both are
    made valid, unique MATLAB identifiers. ``time`` stays ``time``.
    """
    top: set[str] = set(MAT_META)
    structs: dict[str, str] = {}
    fields: dict[str, set[str]] = {}
    out: dict[str, str] = {}
    for name in names:
        if name == "time":
            out[name] = "time"
            continue
        instance, _, variable = name.partition(".")
        if instance not in structs:
            structs[instance] = _unique(_identifier(instance), top)
            fields[structs[instance]] = set()
        struct = structs[instance]
        field = _unique(_identifier(variable or "value"), fields[struct])
        out[name] = f"{struct}.{field}"
    return out


def describe_columns(names: Sequence[str], lookup: Callable[[str], Any]) -> list[Column]:
    """Columns ``["time", *names]`` with what the model descriptions declare.

    Parameters
    ----------
    names
        Recorded ``instance.variable`` names, in column order (without ``time``).
    lookup
        Returns the model variable of a name (an object with ``unit``, ``description``,
        ``causality`` and ``fmi_type`` attributes, as ``System.variable`` gives).
    """
    mat = matlab_names(["time", *names])
    columns = [Column("time", "s", "simulation time", matlab="time")]
    for name in names:
        var = lookup(name)
        instance, _, variable = name.partition(".")
        columns.append(
            Column(
                name=name,
                unit=getattr(var, "unit", None) or None,
                description=getattr(var, "description", None),
                instance=instance,
                variable=variable,
                causality=getattr(var, "causality", None),
                type=getattr(var, "fmi_type", None),
                matlab=mat[name],
            )
        )
    return columns


def write_units(out_dir: Path, columns: Sequence[Column], output_format: str, rows: int) -> Path:
    """Write ``results.json``: the data file's name, format, row count and every column's unit."""
    sidecar = {
        "file": FORMATS[output_format],
        "format": output_format,
        "rows": rows,
        "columns": [{k: v for k, v in asdict(c).items() if v is not None} for c in columns],
    }
    path = out_dir / "results.json"
    path.write_text(json.dumps(sidecar, indent=2) + "\n", encoding="utf-8")
    return path


def _column_array(values: np.ndarray) -> np.ndarray:
    """Floats as floats, integers as integers (int64 / uint64 kept exact), strings as text."""
    array = np.asarray(values)
    if array.dtype.kind in "iuf":
        return array
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):  # strings (FMI String variables): kept as text
        return np.asarray([str(v) for v in values], dtype=object)


def write_mat(path: Path, data: dict[str, np.ndarray], columns: Sequence[Column]) -> Path:
    """MATLAB v5 file (``scipy.io.savemat``): ``time``, one struct per instance, the mapping and
    the whole table as ``kneecosim_data``. Loadable by MATLAB ``load`` and ``scipy.io.loadmat``.
    """
    from scipy.io import savemat

    content: dict[str, Any] = {}
    matrix = []
    for col in columns:
        values = _column_array(data[col.name])
        struct, _, field = col.matlab.partition(".")
        if field:
            content.setdefault(struct, {})[field] = values
        else:
            content[struct] = values
        # the one-matrix view is float: text is NaN there (it is in its struct field)
        matrix.append(
            values.astype(float) if values.dtype != object else np.full(len(values), np.nan)
        )
    content["kneecosim_columns"] = np.array([c.name for c in columns], dtype=object)
    content["kneecosim_units"] = np.array([c.unit or "" for c in columns], dtype=object)
    content["kneecosim_matlab"] = np.array([c.matlab for c in columns], dtype=object)
    rows = len(data["time"]) if "time" in data else 0
    content["kneecosim_data"] = (
        np.column_stack(matrix) if matrix and rows else np.zeros((0, len(columns)))
    )
    savemat(str(path), content, oned_as="column", do_compression=True, long_field_names=True)
    return path


def write_parquet(path: Path, data: dict[str, np.ndarray], columns: Sequence[Column]) -> Path:
    """Apache Parquet (pyarrow): the CSV's column names; unit and description as field metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields, arrays = [], []
    for col in columns:
        values = _column_array(data[col.name])
        array = pa.array(values.tolist() if values.dtype == object else values)
        meta = {"unit": col.unit or "", "description": col.description or ""}
        fields.append(pa.field(col.name, array.type, metadata=meta))
        arrays.append(array)
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), path)
    return path


def write_outputs(
    out_dir: Path,
    data: dict[str, np.ndarray],
    columns: Sequence[Column],
    output_format: str = "csv",
) -> list[Path]:
    """At the end of a run: the data file (unless CSV, streamed already) and ``results.json``."""
    out_dir.mkdir(parents=True, exist_ok=True)  # a case's folder, when nothing streamed into it
    written = []
    if output_format == "mat":
        written.append(write_mat(out_dir / FORMATS["mat"], data, columns))
    elif output_format == "parquet":
        written.append(write_parquet(out_dir / FORMATS["parquet"], data, columns))
    rows = len(data["time"]) if "time" in data else 0
    written.append(write_units(out_dir, columns, output_format, rows))
    return written
