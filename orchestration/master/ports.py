"""Typed ports: which FMI type may drive which, and the value buffers a component's step moves.

Real (FMI 2) and Float64 (FMI 3) scalars go through a preallocated ctypes
:class:`~kneecosim.orchestration.master.fmi.RealBuffer` (the hot path). Every other type (Float32,
Integer, Int8 ... UInt64, Boolean, Enumeration, String) and every FMI 3 array goes through a
:class:`ValueGroup`: one get/set call per type and component. A connection is allowed only where
the conversion is lossless (every value of the source type exists in the target type).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from kneecosim.orchestration.master.fmi import RealBuffer, Slave, Variable

#: Value range of each FMI integer type (FMI 2's Integer is 32-bit).
INT_RANGES: dict[str, tuple[int, int]] = {
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "Integer": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
#: Integers a float type holds exactly: |v| <= 2**mantissa bits.
FLOAT_EXACT = {"Real": 2**53, "Float64": 2**53, "Float32": 2**24}
FAST_REAL = ("Real", "Float64")  # scalars moved through a RealBuffer


def _int_range(var: Variable, fmi3: bool) -> tuple[int, int] | None:
    if var.fmi_type == "Enumeration":  # FMI 2 enumerations are Integer, FMI 3 ones Int64
        return INT_RANGES["Int64" if fmi3 else "Integer"]
    return INT_RANGES.get(var.fmi_type)


def conversion_problem(src: Variable, src_fmi3: bool, dst: Variable, dst_fmi3: bool) -> str | None:
    """Why ``src`` cannot drive ``dst`` without losing values, or None if it can."""
    s, d = src.fmi_type, dst.fmi_type
    if src.is_array or dst.is_array:
        return "arrays cannot be connected (record them instead)"
    if s == d and s not in ("Enumeration",):
        return None
    if s == "Enumeration" and d == "Enumeration":
        return None
    if s in ("Boolean", "String") or d in ("Boolean", "String"):
        return None if s == d else f"{s} -> {d} is no conversion of the same kind of value"
    if s in FLOAT_EXACT:
        if d in FLOAT_EXACT and (FLOAT_EXACT[d] >= FLOAT_EXACT[s]):
            return None
        return f"a {s} -> {d} conversion would lose values"
    src_range = _int_range(src, src_fmi3)
    if src_range is None:
        return f"type {s} cannot be connected"
    if d in FLOAT_EXACT:
        if max(abs(src_range[0]), src_range[1]) <= FLOAT_EXACT[d]:
            return None
        return f"a {s} -> {d} conversion would lose values beyond {FLOAT_EXACT[d]}"
    if d == "Enumeration":
        return f"a {s} -> Enumeration conversion could give values that are no enumeration item"
    dst_range = _int_range(dst, dst_fmi3)
    if dst_range is None:
        return f"type {d} cannot be connected"
    if dst_range[0] <= src_range[0] and src_range[1] <= dst_range[1]:
        return None
    return f"a {s} -> {d} conversion would lose values outside {dst_range[0]}..{dst_range[1]}"


def exact_in_float(var: Variable) -> bool:
    """A recorded value of this type is written as a float without loss (as it always was)."""
    if var.kind in ("real", "boolean"):
        return True
    rng = INT_RANGES.get("Integer" if var.fmi_type == "Enumeration" else var.fmi_type)
    return var.kind == "integer" and rng is not None and max(-rng[0], rng[1]) <= 2**53


@dataclass
class ValueGroup:
    """Variables of one FMI type of one component, read or written with one call.

    ``values`` is updated in place (its identity is what connections and the recorder hold),
    one entry per element: an array variable of n elements takes n consecutive entries.
    """

    fmi_type: str
    vrs: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)  # element names: "x" or "x[1]", "x[2]", ...
    values: list[Any] = field(default_factory=list)
    sources: list[tuple[Any, int]] = field(default_factory=list)  # inputs: (values, index)

    def add(self, var: Variable) -> int:
        """Add ``var``; return the index of its first element."""
        first = len(self.values)
        self.vrs.append(var.vr)
        if var.is_array:
            self.names.extend(f"{var.name}[{k}]" for k in range(1, var.size + 1))
        else:
            self.names.append(var.name)
        self.values.extend([None] * var.size)
        return first

    def read(self, slave: Slave) -> None:
        self.values[:] = slave.get_values(self.fmi_type, self.vrs, len(self.values))

    def write(self, slave: Slave) -> None:
        values = self.values
        for i, (source, j) in enumerate(self.sources):
            values[i] = source[j]
        slave.set_values(self.fmi_type, self.vrs, values)


@dataclass
class Ports:
    """What one component's step moves: the Real fast path and the other typed groups."""

    outputs: RealBuffer | None = None
    output_names: list[str] = field(default_factory=list)
    inputs: RealBuffer | None = None
    input_sources: list[tuple[Any, int]] = field(default_factory=list)  # (values, index)
    output_groups: list[ValueGroup] = field(default_factory=list)
    input_groups: list[ValueGroup] = field(default_factory=list)
    #: "variable" or "variable[k]" -> (values container, index) of each readable output element
    where: dict[str, tuple[Any, int]] = field(default_factory=dict)

    @property
    def typed(self) -> bool:
        """Anything beyond Real scalars to move (then the step takes the generic path)."""
        return bool(self.output_groups or self.input_groups)

    def read_groups(self, slave: Slave) -> None:
        for group in self.output_groups:
            group.read(slave)

    def write_groups(self, slave: Slave) -> None:
        for group in self.input_groups:
            group.write(slave)


def build_ports(
    slave: Slave,
    variables: dict[str, Variable],
    used_outputs: list[str],
) -> Ports:
    """Output buffers for ``used_outputs`` (connected or recorded); the input side is filled by
    :func:`link_inputs` once every component's outputs exist."""
    ports = Ports()
    reals = [n for n in used_outputs if variables[n].fmi_type in FAST_REAL]
    reals = [n for n in reals if not variables[n].is_array]
    if reals:
        ports.outputs = RealBuffer([variables[n].vr for n in reals])
        ports.output_names = reals
        for i, n in enumerate(reals):
            ports.where[n] = (ports.outputs.values, i)
    groups: dict[str, ValueGroup] = {}
    for name in used_outputs:
        var = variables[name]
        if name in ports.where:
            continue
        group = groups.setdefault(var.fmi_type, ValueGroup(var.fmi_type))
        first = group.add(var)
        if var.is_array:
            for k in range(var.size):
                ports.where[f"{name}[{k + 1}]"] = (group.values, first + k)
        else:
            ports.where[name] = (group.values, first)
    # one call per type: FMI 3 takes nValues = all elements, arrays included
    ports.output_groups = list(groups.values())
    return ports


def link_inputs(ports: Ports, links: list[tuple[Variable, tuple[Any, int]]]) -> None:
    """Input buffers of one component: each (target variable, (source values, index))."""
    fast = [(var, src) for var, src in links if var.fmi_type in FAST_REAL]
    if fast:
        ports.inputs = RealBuffer([var.vr for var, _ in fast])
        ports.input_sources = [src for _, src in fast]
    groups: dict[str, ValueGroup] = {}
    for var, src in links:
        if var.fmi_type in FAST_REAL:
            continue
        group = groups.setdefault(var.fmi_type, ValueGroup(var.fmi_type))
        group.add(var)
        group.sources.append(src)
    ports.input_groups = list(groups.values())
