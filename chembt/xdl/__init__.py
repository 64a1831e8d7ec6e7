"""The XDL front end: experiment files in, typed and normalised steps out.

Public API (stable; other parts of chembt build on it)::

    from chembt.xdl import parse_file, parse_string
    experiment = parse_file("trees/solubility_nacl.xdl")      # -> Experiment
    experiment = parse_string(text, source="inline.xdl")      # same, from text or bytes

Both raise :class:`chembt.errors.InputError` whose ``diagnostics`` hold *every* problem
of the file, each at ``file:line:column`` in the reference implementation's wording
(``Mix is not a valid step type.``, ``"reactor2" used as vessel in procedure but not
declared in <Hardware> section of XDL``, ``Add: Value "-5 mL" does not match "volume"
prop limit. Expected ...``).

``Experiment(path, metadata, hardware, reagents, parameters, steps, blueprints, version)``:
``hardware`` maps id -> Component(id, type, chemical, line); ``reagents`` maps name ->
Reagent(name, line, role, solid, density, molecular_weight, concentration);
``steps`` is the procedure, each a typed :class:`~chembt.xdl.steps.Step` with ``.name``
(the XDL tag), ``.line``, ``.comment``, ``.section`` and its attributes in standard units
(mL, g, °C, s, mbar, rpm): ``Add.volume``, ``Add.mass``, ``Add.reagent``, ``Add.vessel``;
``Stir.time``, ``Stir.stir_speed``; ``HeatChillToTemp.temp``; ``Repeat.count``,
``Repeat.children``, ``Repeat.monitor``, ``Repeat.max_iterations``; ``Monitor.quantity``,
``Monitor.threshold``, ``Monitor.max_repeats``; ... ``step.describe()`` gives one
normalised line; ``experiment.walk()`` visits nested steps; ``experiment.outline()``
yields (depth, step). :data:`STEP_TYPES` maps every known tag to its class: the whole
step library of XDL 1.x, XDL 2.0 and ChemputerXDL, generated from one table
(``steplib.json``, :mod:`chembt.xdl.library`; ``python -m chembt.xdl --summary``).

Binding an experiment to a lab layout is :func:`chembt.world.binding.bind`; what a bench
can execute of it, step by step, is :func:`chembt.world.capability.executability`.
"""

from __future__ import annotations

import os

from chembt.xdl.model import Blueprint, Component, Experiment, Parameter, Reagent
from chembt.xdl.parser import parse_bytes
from chembt.xdl.source import read_bytes
from chembt.xdl.steps import STEP_TYPES, Monitor, Repeat, Step
from chembt.xdl.values import ALL, Amount

__all__ = [
    "ALL",
    "Amount",
    "Blueprint",
    "Component",
    "Experiment",
    "Monitor",
    "Parameter",
    "Reagent",
    "Repeat",
    "STEP_TYPES",
    "Step",
    "parse_file",
    "parse_string",
]


def parse_file(path: str | os.PathLike) -> Experiment:
    """Read and parse an XDL file; InputError (with every diagnostic) if it is not valid."""
    return parse_bytes(read_bytes(path), str(path))


def parse_string(text: str | bytes, source: str = "<string>") -> Experiment:
    """Parse XDL given as text or bytes; ``source`` names it in diagnostics."""
    return parse_bytes(text, source)
