"""The tables of a scenario file other than metrics and criteria (see :mod:`.scenario`)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Field, model_validator

from kneecosim.orchestration.scenario.base import (
    FileModel,
    InstanceName,
    PlainName,
    Positive,
    Real,
    Value,
    VariableRef,
    fail,
)

ALGORITHMS = ("gauss-seidel", "jacobi")


class Simulation(FileModel):
    """``[simulation]``: the time grid and the coupling."""

    name: PlainName | None = Field(
        None, description="the run's name and default output folder (default: the file's stem)"
    )
    description: str = Field("", description="one line for a reader")
    start_time: Real = Field(0.0, description="s")
    stop_time: Real = Field(10.0, description="s; stop - start a whole number of every step")
    step: Positive = Field(1e-3, description="base communication step, s")
    algorithm: Literal["gauss-seidel", "jacobi"] = Field(
        "gauss-seidel", description="coupling: sequential (gauss-seidel) or parallel (jacobi)"
    )
    output_interval: Positive | None = Field(
        None,
        description="recording interval, s: a multiple of step dividing the run (default step)",
    )
    step_timeout: Positive | None = Field(
        None, description="wall seconds one doStep may take before the run fails"
    )
    order: list[InstanceName] | None = Field(
        None, description="stepping order: every component exactly once (default: from the graph)"
    )


class Component(FileModel):
    """``[components.NAME]``: one FMU instance."""

    fmu: str = Field(
        min_length=1,
        description="a kneecosim FMU by name, or a path to a .fmu (relative to the file)",
    )
    step: Positive | None = Field(
        None, description="its communication step, s: a whole multiple of the base step"
    )
    parameters: dict[str, Value] = Field(
        default_factory=dict, description="start values of parameters and inputs"
    )
    #: the instance name (the table's key; filled in, not written in the file)
    name: str = Field("", exclude=True, json_schema_extra={"internal": True})
    #: where a parameter value came from when not the file ("--set a.b", "case 'x'")
    sources: dict[str, str] = Field(
        default_factory=dict, exclude=True, json_schema_extra={"internal": True}
    )


class Connection(FileModel):
    """One ``connections`` entry: ``"source.output -> target.input"``."""

    source: VariableRef = Field(description="an output, `instance.variable`")
    target: VariableRef = Field(description="an input, `instance.variable`")

    @model_validator(mode="before")
    @classmethod
    def _parse(cls, item: Any) -> Any:
        if isinstance(item, str):
            if "->" not in item:
                raise fail(f'connection {item!r} must be written "source.output -> target.input"')
            src, dst = (s.strip() for s in item.split("->", 1))
            return {"source": src, "target": dst}
        if isinstance(item, list | tuple) and len(item) == 2:
            return {"source": item[0], "target": item[1]}
        if isinstance(item, dict) and set(item) == {"from", "to"}:
            return {"source": item["from"], "target": item["to"]}
        if isinstance(item, dict) and set(item) == {"source", "target"}:
            return item
        raise fail(f'connection {item!r:.60} must be written "source.output -> target.input"')

    @property
    def source_instance(self) -> str:
        """The instance the connection reads from."""
        return self.source.split(".", 1)[0]

    @property
    def target_instance(self) -> str:
        """The instance the connection writes to."""
        return self.target.split(".", 1)[0]

    def __str__(self) -> str:
        """The connection as a scenario file writes it, ``"a.y -> b.u"``."""
        return f"{self.source} -> {self.target}"


class Event(FileModel):
    """``[[events]]``: start values changed at a time during the run."""

    model_config = ConfigDict(populate_by_name=True)

    time: Real = Field(description="s, within [start_time, stop_time]")
    values: dict[VariableRef, Value] = Field(
        alias="set", min_length=1, description='``{ "instance.variable" = value }``'
    )


class Case(FileModel):
    """``[[cases]]``: one run of a multi-case scenario, written to OUT/<name>/."""

    name: PlainName = Field(description="unique; the case's output folder")
    label: str | None = Field(None, description="legend label (default: the name)")
    set: dict[VariableRef, Value] = Field(
        default_factory=dict, description="start values of this case"
    )
    law: Literal["paper", "extension", "hypothesis"] | None = Field(
        None, description="whether the case runs the paper's law, an extension or a hypothesis"
    )
    note: str | None = Field(
        None, description="reason and source; required for an extension or a hypothesis"
    )

    @model_validator(mode="after")
    def _note_for_non_paper(self) -> Case:
        if self.law in ("extension", "hypothesis") and not (self.note or "").strip():
            raise fail(f"case '{self.name}': law = \"{self.law}\" needs a note (reason, source)")
        return self

    @property
    def display(self) -> str:
        """The case's label, else its name."""
        return self.label if self.label is not None else self.name


class Panel(FileModel):
    """``[[plot.panels]]``: one axis of the figure."""

    signals: list[VariableRef] = Field(min_length=1, description="recorded columns drawn")
    labels: list[str] | None = Field(None, description="legend labels, one per signal")
    scale: Real | list[Real] = Field(1.0, description="one factor or one per signal")
    styles: list[str] | None = Field(None, description="matplotlib formats, one per signal")
    shared: list[VariableRef] = Field([], description="signals equal in every run: drawn once")
    ylabel: str | None = Field(None, description="y axis label, with its unit")
    ylim: Annotated[list[Real], Field(min_length=2, max_length=2)] | None = Field(
        None, description="[low, high]"
    )
    title: str | None = None
    legend: Literal["right", "below", "none"] | None = Field(
        None, description="legend beside the panel (right, the default), below it, or none"
    )

    @model_validator(mode="after")
    def _one_per_signal(self) -> Panel:
        n = len(self.signals)
        for key in ("labels", "styles", "scale"):
            value = getattr(self, key)
            if isinstance(value, list) and len(value) != n:
                raise fail(f"{key} has {len(value)} entries for {n} signals")
        scales = self.scale if isinstance(self.scale, list) else [self.scale]
        for factor in scales:
            if factor == 0 or abs(factor) > 1e12:
                raise fail(f"scale {factor}: a unit factor must be non-zero and at most 1e12")
        stray = [s for s in self.shared if s not in self.signals]
        if stray:
            raise fail(f"shared {', '.join(stray)} is not among the panel's signals")
        return self


class Plot(FileModel):
    """``[plot]``: the figure of the run (figure.png)."""

    title: str | None = None
    dpi: int | None = Field(None, gt=0, le=1200)
    panels: list[Panel] = []

    @property
    def signals(self) -> list[str]:
        """Every signal the figure's panels plot, in panel order."""
        return [s for p in self.panels for s in p.signals]

    def layout(self) -> dict[str, Any]:
        """The plain-dict layout that :func:`.plotting.plot_runs` takes."""
        data = self.model_dump(exclude_none=True)
        for panel in data.get("panels", []):
            for key, value in panel.items():
                if isinstance(value, list):
                    panel[key] = list(value)
        return data
