"""The XDL step library as data: every step and property the reference implementations define.

``steplib.json`` (shipped beside this module) is the one place the steps are declared.
Its ``reference`` part is the step list of XDL 1.x, XDL 2.0 and ChemputerXDL as the
reference code declares it (property, Python type, default, which implementation defines
it, whether it is internal); it is imported from ``shared/reference/xdl-steps.md`` with::

    python -m chembt.xdl --import-markdown PATH/xdl-steps.md

Its ``chembt`` part is what chembt adds, per step and property: older spellings
(``aliases``), enumerated values (``choices``), defaults that ChemputerXDL keeps in its
DEFAULT_PROPS rather than in the signature, a kind where the name does not say it, the
steps that valid public files use but no reference defines (ChemputerOptimizer's
StartMonitoring, ORGANA's RunCV), the attributes every platform may add to any step
(``comment``, ``uuid``, ``queue``) and, for the steps this robot cannot do, the equipment
each needs (``needs``: "Filter: paper_lab has no filter").

:func:`load` turns both into :class:`StepSpec` objects: each property gets the kind of
value it holds (a vessel, a reagent, a quantity kind of :mod:`chembt.units`, a bool, ...)
from the reference's type and, for a float, from its default's unit or its name, as the
reference's prop limits do. A step that several implementations define is complete when
the file gives what one of them makes mandatory (ChemputerXDL's Filter has
``filter_vessel`` where XDL 2.0's has ``vessel``).
"""

from __future__ import annotations

import argparse
import functools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from chembt.units import UnitError, kind_of
from chembt.xdl import values as V

TABLE_PATH = Path(__file__).with_name("steplib.json")

CONTAINER_TYPES = ("Union[Step, List[Step]]",)
"""Reference types that hold child steps (XML children), not an attribute."""
_NOT_ATTRIBUTES = ("Callable",)  # callbacks set from Python, never written in a file

# The quantity kind of a float property without a unit in its default, from its name.
_NAME_KINDS = (
    (re.compile(r"(^|_)mass$"), "mass"),
    (re.compile(r"volume"), "volume"),
    (re.compile(r"(^|_)(temp|temperature)$|_temp_|^temp_"), "temperature"),
    (re.compile(r"pressure|^vacuum_limit$"), "pressure"),
    (re.compile(r"(^|_)(time|duration)$|^time_|_wait$"), "time"),
    (re.compile(r"(^|_)(stir|rotation)_speed$"), "speed"),
    (re.compile(r"^mol$"), "amount"),
)
_REFERENCE_KINDS = {
    "VESSEL_PROP_TYPE": V.VESSEL,
    "REAGENT_PROP_TYPE": V.REAGENT,
    "PORT_PROP_TYPE": V.TEXT,
    "bool": V.BOOL,
    "int": V.INT,
    "str": V.TEXT,
    "MEASUREMENT_PROP_LIMIT": V.NUMBER,
    "Union[bool, str]": V.STIR_MODE,
}


@dataclass(frozen=True)
class PropertySpec:
    """One step property: the kind of value it holds, its default, where it comes from."""

    name: str
    kind: str
    default: Any = None
    aliases: tuple[str, ...] = ()
    choices: tuple[str, ...] = ()
    internal: bool = False  # computed by the reference; files may still carry it
    defined_by: tuple[str, ...] = ()
    reference_type: str = ""


@dataclass(frozen=True)
class StepSpec:
    """One step: its properties, what each implementation makes mandatory, what it needs."""

    name: str
    properties: dict[str, PropertySpec]
    mandatory: dict[str, tuple[str, ...]]  # implementation -> the properties it requires
    defined_by: tuple[str, ...] = ()
    container: bool = False  # its XML children are steps
    needs: str | None = None  # the equipment a bench needs for it ("filter"), when chembt has no skill for it
    origin: str = "XDL"

    def missing(self, given: set[str]) -> tuple[str, ...]:
        """The mandatory properties not in ``given``, for the implementation the file fits best; () when complete."""
        if not self.mandatory:
            return ()
        gaps = [tuple(p for p in props if p not in given) for props in self.mandatory.values()]
        return min(gaps, key=len)


# -- reading the reference's step list ------------------------------------------------------


def from_markdown(text: str) -> dict[str, dict]:
    """The ``reference`` part of the table from xdl-steps.md (one ``## Step`` table per step)."""
    steps: dict[str, dict] = {}
    current: dict | None = None
    for line in text.splitlines():
        if line.startswith("## "):
            current = steps.setdefault(line[3:].strip(), {"properties": {}})
            continue
        if current is None or not line.startswith("| ") or line.startswith(("| property", "|---")):
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) != 4:
            continue
        name, ptype, default, defined = cells
        internal = name.endswith("(internal)")
        name = name.removesuffix("(internal)").strip()
        entry: dict[str, Any] = {"type": ptype, "defined_by": [d.strip() for d in defined.split(",") if d.strip()]}
        if default:
            entry["default"] = default
        else:
            entry["mandatory"] = True
        if internal:
            entry["internal"] = True
        current["properties"][name] = entry
    return steps


def import_markdown(md_path: Path, table_path: Path = TABLE_PATH) -> dict:
    """Replace the table's reference part with the markdown's, keeping chembt's part."""
    table = json.loads(table_path.read_text(encoding="utf-8")) if table_path.is_file() else {}
    table["reference"] = from_markdown(md_path.read_text(encoding="utf-8"))
    table.setdefault("chembt", {"platform_attributes": {}, "steps": {}})
    table_path.write_text(json.dumps(table, indent=1, ensure_ascii=False, sort_keys=False) + "\n", encoding="utf-8")
    return table


# -- from the table to specs ----------------------------------------------------------------


def _float_kind(name: str, default: str | None) -> str:
    if default:
        unit_kind = kind_of(default.strip("'\"f{}"))
        if unit_kind is not None:
            return unit_kind
    for pattern, kind in _NAME_KINDS:
        if pattern.search(name):
            return kind
    return V.NUMBER


def property_kind(name: str, reference_type: str, default: str | None) -> str | None:
    """The kind of value a reference property holds; None for one that is not an attribute."""
    if reference_type in CONTAINER_TYPES or reference_type in _NOT_ATTRIBUTES:
        return None
    if reference_type == "float":
        return _float_kind(name, default)
    if name == "amount" and reference_type == "str":
        return V.AMOUNT
    return _REFERENCE_KINDS.get(reference_type, V.TEXT)


def typed_default(step: str, name: str, text: str | None, kind: str) -> Any:
    """The reference's default (Python source text) as a normalised value; None when unset or not a value."""
    if text is None or text in ("None", "[]", "{}", "''", '""'):
        return None
    if text == "ROOM_TEMPERATURE":
        text = "25 °C"
    literal = text.strip("'\"")
    if kind == V.BOOL and text in ("True", "False"):
        return text == "True"
    if "{" in literal or literal.startswith("["):
        return None  # computed from a constant in the reference code
    try:
        return V.convert(step, name, literal, kind)
    except (V.ValueProblem, UnitError, KeyError):
        return None


def _build(name: str, reference: dict | None, extra: dict, needs: str | None = None) -> StepSpec:
    props: dict[str, PropertySpec] = {}
    mandatory: dict[str, list[str]] = {}
    overrides = extra.get("properties", {})
    for prop, entry in (reference or {}).get("properties", {}).items():
        kind = property_kind(prop, entry["type"], entry.get("default"))
        if kind is None:
            continue
        over = overrides.get(prop, {})
        kind = over.get("kind", kind)
        default = over["default"] if "default" in over else typed_default(name, prop, entry.get("default"), kind)
        if isinstance(default, str) and "default" in over:
            default = typed_default(name, prop, default, kind) if kind != V.TEXT else default
        props[prop] = PropertySpec(
            prop,
            kind,
            default,
            tuple(over.get("aliases", ())),
            tuple(over.get("choices", ())),
            bool(entry.get("internal")),
            tuple(entry.get("defined_by", ())),
            entry["type"],
        )
        required = entry.get("mandatory") and not entry.get("internal")
        if over.get("required") is not None:
            required = over["required"]
        if required:
            for implementation in entry.get("defined_by", ()):
                mandatory.setdefault(implementation, []).append(prop)
    for prop, over in overrides.items():  # properties chembt adds
        if prop in props:
            continue
        kind = over["kind"]
        default = over.get("default")
        if isinstance(default, str) and kind != V.TEXT:
            default = typed_default(name, prop, default, kind)
        props[prop] = PropertySpec(
            prop,
            kind,
            default,
            tuple(over.get("aliases", ())),
            tuple(over.get("choices", ())),
            False,
            ("chembt",),
            over.get("reference_type", ""),
        )
        if over.get("required"):
            for implementation in mandatory or {"chembt": []}:
                mandatory.setdefault(implementation, []).append(prop)
    for prop in list(props):  # an alias that the reference lists as a property of its own is one property
        for alias in props[prop].aliases:
            if alias in props:
                del props[alias]
                mandatory = {k: [prop if p == alias else p for p in v] for k, v in mandatory.items()}
    mandatory = {k: list(dict.fromkeys(v)) for k, v in mandatory.items()}
    defined = sorted({d for p in props.values() for d in p.defined_by if d != "chembt"}) or [
        extra.get("origin", "chembt")
    ]
    for implementation in defined:  # an implementation that requires nothing of this step
        if implementation not in mandatory and any(implementation in p.defined_by for p in props.values()):
            mandatory[implementation] = []
    container = any(e["type"] in CONTAINER_TYPES for e in (reference or {}).get("properties", {}).values())
    return StepSpec(
        name,
        props,
        {k: tuple(v) for k, v in mandatory.items()},
        tuple(defined),
        container or bool(extra.get("container")),
        extra.get("needs", needs),
        extra.get("origin", "XDL"),
    )


@functools.cache
def load(path: str = str(TABLE_PATH)) -> tuple[dict[str, StepSpec], dict[str, PropertySpec], dict[str, dict]]:
    """(steps by tag, the platform attributes every step accepts, the declarations' attributes).

    Declarations are the reference's Reagent and Metadata entries: not steps, but their
    properties are what a <Reagent> and <Metadata> may say.
    """
    table = json.loads(Path(path).read_text(encoding="utf-8"))
    reference, chembt = table["reference"], table["chembt"]
    declarations = {name: reference[name] for name in chembt.get("declarations", ()) if name in reference}
    steps = {}
    for name in list(reference) + [n for n in chembt["steps"] if n not in reference]:
        if name in declarations:
            continue
        needs = next(
            (what for prefix, what in chembt.get("needs_by_prefix", {}).items() if name.startswith(prefix)), None
        )
        steps[name] = _build(name, reference.get(name), chembt["steps"].get(name, {}), needs)
    platform = {
        prop: PropertySpec(
            prop, over.get("kind", V.TEXT), None, (), (), False, tuple(over.get("defined_by", ("platform",)))
        )
        for prop, over in chembt.get("platform_attributes", {}).items()
    }
    return steps, platform, declarations


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m chembt.xdl", description=__doc__.split("\n\n")[0])
    parser.add_argument("--import-markdown", metavar="MD", help="refill the reference part from xdl-steps.md")
    parser.add_argument("--summary", action="store_true", help="print how many steps and properties the table holds")
    args = parser.parse_args(argv)
    if args.import_markdown:
        import_markdown(Path(args.import_markdown))
        load.cache_clear()
    steps, platform, _ = load()
    count = sum(len(s.properties) for s in steps.values())
    print(f"{len(steps)} steps, {count} properties, {len(platform)} platform attributes ({TABLE_PATH.name})")
    return 0
