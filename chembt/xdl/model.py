"""The parsed experiment: what the rest of chembt reads instead of XML.

Everything here is plain data with normalised values (see :mod:`chembt.xdl.steps` for the
steps); each declaration keeps the line it came from so that later checks (binding an
experiment to a lab, planning) can point the chemist back to the file.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from chembt.xdl.steps import Step


@dataclass
class Component:
    """A vessel or device declared in <Hardware>: ``<Component id type chemical>``."""

    id: str
    type: str | None = None
    chemical: str | None = None
    line: int | None = None
    properties: dict[str, str] = field(default_factory=dict)


@dataclass
class Reagent:
    """A reagent declared in <Reagents> (``name``, or ``id`` in old files).

    ``density`` in g/mL, ``molecular_weight`` in g/mol, ``concentration`` in mol/L, when given.
    """

    name: str
    line: int | None = None
    role: str | None = None
    solid: bool | None = None
    density: float | None = None
    molecular_weight: float | None = None
    concentration: float | None = None
    properties: dict[str, str] = field(default_factory=dict)


@dataclass
class Parameter:
    """A value declared once in <Parameters> and used by id (``time="reaction_time"``
    or ``param.time="reaction_time"``). ``value`` is normalised like a step attribute of
    its ``type``; ``text`` is what the file says; both are None without a default."""

    id: str
    type: str | None = None
    text: str | None = None
    value: Any = None
    minimum: Any = None
    maximum: Any = None
    line: int | None = None


@dataclass
class Blueprint:
    """A reusable procedure (<Blueprint id>, XDL 2.0) that a Synthesis uses as a step."""

    id: str
    line: int | None = None
    hardware: dict[str, Component] = field(default_factory=dict)
    reagents: dict[str, Reagent] = field(default_factory=dict)
    parameters: dict[str, Parameter] = field(default_factory=dict)
    base_scale: str | None = None


@dataclass
class Experiment:
    """One XDL file: metadata, declarations and the procedure as typed steps.

    ``steps`` is the procedure in order (sections flattened; each step's ``section`` says
    which one it came from). Repeat, Async and Blueprint steps hold their own children;
    :meth:`walk` visits every step at any depth.
    """

    path: str
    metadata: dict[str, str] = field(default_factory=dict)
    hardware: dict[str, Component] = field(default_factory=dict)
    reagents: dict[str, Reagent] = field(default_factory=dict)
    parameters: dict[str, Parameter] = field(default_factory=dict)
    steps: list[Step] = field(default_factory=list)
    blueprints: dict[str, Blueprint] = field(default_factory=dict)
    version: str | None = None  # from <?xdl version="..."?> when present

    def walk(self) -> Iterator[Step]:
        """Every step, depth first, containers before their children."""
        for step in self.steps:
            yield from step.walk()

    def outline(self) -> Iterator[tuple[int, Step]]:
        """(depth, step) for every step, for printing the procedure as an indented list."""

        def visit(steps: list[Step], depth: int) -> Iterator[tuple[int, Step]]:
            for step in steps:
                yield depth, step
                yield from visit(step.children, depth + 1)

        yield from visit(self.steps, 0)
