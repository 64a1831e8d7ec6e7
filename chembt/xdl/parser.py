"""From an XDL document to an :class:`~chembt.xdl.model.Experiment`, collecting every error.

The parser walks the document once: the root (``<Synthesis>``, or ``<XDL>`` holding
Blueprints and one Synthesis), the declarations (Metadata, Hardware, Reagents,
Parameters) and the Procedure with its optional sections. Each problem becomes a
Diagnostic at the element's or attribute's line and column and the walk goes on, so a
chemist sees all the mistakes of a file at once; only then is one InputError raised.

Names are resolved through a :class:`_Scope`: the file's declarations, widened inside a
Repeat by its loop variables and inside a Blueprint by the Blueprint's own hardware,
reagents and parameters (bound to the caller's values).
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from dataclasses import dataclass, field
from typing import Any

from lxml import etree

from chembt.errors import Diagnostic, InputError
from chembt.xdl import values as V
from chembt.xdl.model import Blueprint, Component, Experiment, Parameter, Reagent
from chembt.xdl.source import Source, parse_source
from chembt.xdl.steps import (
    DECLARATIONS,
    STEP_TYPES,
    Add,
    AddSolid,
    Async,
    Await,
    Block,
    BlueprintStep,
    Loop,
    Repeat,
    Step,
)

SECTIONS = ("Prep", "Reaction", "Workup", "Purification")
_SYNTHESIS_PARTS = ("Metadata", "Hardware", "Reagents", "Parameters", "Procedure")
_SYNTHESIS_ATTRIBUTES = {"id", "name", "graph_sha256", "logging_level", "version", "comment"}
_REAGENT_ATTRIBUTES = set(DECLARATIONS["Reagent"]["properties"]) | {
    "id",
    "solid",
    "comment",
    "smiles",
    "last_minute_addition",
    "last_minute_addition_volume",
    "incompatible_reagents",
    "cleaning_solvent",
    "amount",
    "mass",
    "volume",
}  # fmt: skip  (the reference's Reagent properties, and what ChemputerXDL and older files add)
_PARAMETER_ATTRIBUTES = {"id", "type", "value", "min", "max", "comment", "units"}
REAGENT_ROLES = ("solvent", "reagent", "catalyst", "substrate", "acid", "base", "activating-agent")

# Parameter types -> attribute kinds (the reference's spellings, and the quantity kinds).
_PARAMETER_KINDS = {
    "volume": "volume", "mass": "mass", "temp": "temperature", "temperature": "temperature",
    "time": "time", "pressure": "pressure", "rotation_speed": "speed", "stir_speed": "speed",
    "speed": "speed", "amount": V.AMOUNT, "moles": "amount", "mol": "amount", "equivalents": "equivalents",
    "int": V.INT, "float": V.NUMBER, "number": V.NUMBER, "bool": V.BOOL, "str": V.TEXT, "string": V.TEXT,
    "reagent": V.REAGENT, "vessel": V.VESSEL,
}  # fmt: skip


def near_miss(word: str, known) -> str | None:
    """The known name ``word`` most likely misspells (``stirspeed`` -> ``stir_speed``), or None."""
    folded = {k.replace("_", "").casefold(): k for k in known}
    key = word.replace("_", "").casefold()
    if key in folded:
        return folded[key]
    close = difflib.get_close_matches(word, list(known), n=1, cutoff=0.8)
    if not close:
        close = [folded[m] for m in difflib.get_close_matches(key, list(folded), n=1, cutoff=0.8)]
    return close[0] if close else None


def _did_you_mean(word: str, known) -> str:
    best = near_miss(word, known)
    return f" ({word}: did you mean {best}?)" if best else ""


def _value(element: etree._Element, name: str) -> str | None:
    """An attribute's text; None when absent or empty (the reference reads ``solvent=""`` as unset)."""
    text = element.get(name)
    return text if text is not None and text.strip() else None


def _local(element: etree._Element) -> str:
    return etree.QName(element).localname


def _elements(element: etree._Element) -> list[etree._Element]:
    """Child elements, without comments and processing instructions."""
    return [child for child in element if isinstance(child.tag, str)]


@dataclass
class _Scope:
    """The names a step may use, and what each resolves to."""

    vessels: dict[str, str]
    reagents: dict[str, str]
    parameters: dict[str, Parameter]
    blueprint: str | None = None

    def widened(self, **extra: Any) -> _Scope:
        merged = {k: {**getattr(self, k), **extra.get(k, {})} for k in ("vessels", "reagents", "parameters")}
        return _Scope(**merged, blueprint=extra.get("blueprint", self.blueprint))


@dataclass
class _State:
    """What the walk has learned so far that later elements refer to."""

    async_pids: dict[str, int] = field(default_factory=dict)
    blueprints: dict[str, tuple[Blueprint, etree._Element | None]] = field(default_factory=dict)
    expanding: list[str] = field(default_factory=list)


class _Parser:
    def __init__(self, source: Source):
        self.source = source
        self.diagnostics: list[Diagnostic] = []
        self.state = _State()
        self._experiment: Experiment | None = None  # set once the Synthesis's declarations are read

    # -- reporting --------------------------------------------------------------------

    def error(self, element: etree._Element | None, message: str, attribute: str | None = None) -> None:
        self.diagnostics.append(Diagnostic(self.source.location(element, attribute), message))

    def _check_attributes(self, element: etree._Element, allowed: set[str], owner: str) -> None:
        for name in element.attrib:
            if name not in allowed:
                self.error(element, f"{name} is not a valid attribute for {owner}.{_did_you_mean(name, allowed)}", name)

    # -- document ---------------------------------------------------------------------

    def parse(self) -> Experiment:
        root = self.source.root
        experiment = Experiment(path=self.source.name, version=self._xdl_version())
        tag = _local(root)
        if tag == "XDL":
            syntheses = []
            for child in _elements(root):
                name = _local(child)
                if name == "Blueprint":
                    self._blueprint(child, experiment)
                elif name == "Synthesis":
                    syntheses.append(child)
                else:
                    self.error(child, f"<{name}> is not allowed in <XDL>: expected <Blueprint> or <Synthesis>")
            if not syntheses:
                self.error(root, "<XDL> holds no <Synthesis>: nothing to run")
            for extra in syntheses[1:]:
                self.error(extra, "a second <Synthesis> in one file: put each experiment in its own file")
            if syntheses:
                self._synthesis(syntheses[0], experiment)
        elif tag == "Synthesis":
            self._synthesis(root, experiment)
        else:
            self.error(root, f"the document's root is <{tag}>: an XDL file starts with <Synthesis> or <XDL>")
        return experiment

    def _xdl_version(self) -> str | None:
        node = self.source.root.getprevious()
        while node is not None:
            if isinstance(node, etree._ProcessingInstruction) and node.target == "xdl":
                match = re.search(r"version\s*=\s*[\"']([^\"']*)[\"']", node.text or "")
                return match.group(1) if match else None
            node = node.getprevious()
        return None

    def _parts(self, element: etree._Element, owner: str, allowed: tuple[str, ...]) -> dict[str, etree._Element]:
        parts: dict[str, etree._Element] = {}
        for child in _elements(element):
            name = _local(child)
            if name not in allowed:
                hint = ", ".join(f"<{a}>" for a in allowed)
                if name in STEP_TYPES:
                    self.error(child, f"step <{name}> outside <Procedure>: steps go inside <Procedure>")
                else:
                    self.error(child, f"<{name}> is not a section of <{owner}>: expected {hint}")
            elif name in parts:
                first = self.source.location(parts[name]).line
                self.error(child, f"a second <{name}> in <{owner}> (the first is at line {first})")
            else:
                parts[name] = child
        return parts

    def _synthesis(self, element: etree._Element, experiment: Experiment) -> None:
        # Any attribute: a platform keeps its settings here (ChemputerXDL's auto_clean,
        # filter_dead_volume_method, ...), as the reference reads them.
        experiment.metadata.update(
            {f"synthesis.{k}": v for k, v in element.attrib.items() if k not in _SYNTHESIS_ATTRIBUTES}
        )
        parts = self._parts(element, "Synthesis", _SYNTHESIS_PARTS)
        if "Metadata" in parts:
            experiment.metadata.update({k: v for k, v in parts["Metadata"].attrib.items() if v.strip()})
        experiment.hardware = self._hardware(parts.get("Hardware"))
        experiment.reagents = self._reagents(parts.get("Reagents"))
        experiment.parameters = self._parameters(parts.get("Parameters"))
        for blueprint_id in experiment.blueprints:
            if blueprint_id in experiment.hardware or blueprint_id in experiment.reagents:
                self.error(element, f'"{blueprint_id}" is both a Blueprint and a declared id')
        scope = _Scope(
            vessels={c: c for c in experiment.hardware},
            reagents={r: r for r in experiment.reagents},
            parameters=dict(experiment.parameters),
        )
        self._experiment = experiment
        procedure = parts.get("Procedure")
        if procedure is None:
            self.error(element, "<Synthesis> has no <Procedure>: nothing to run")
            return
        experiment.steps = self._procedure(procedure, scope)

    # -- declarations -----------------------------------------------------------------

    def _hardware(self, element: etree._Element | None) -> dict[str, Component]:
        components: dict[str, Component] = {}
        if element is None:
            return components
        for child in _elements(element):
            if _local(child) != "Component":
                self.error(child, f"<{_local(child)}> is not allowed in <Hardware>: expected <Component>")
                continue
            # any other attribute is a platform's property of the component (kept, not checked)
            ident = child.get("id", "").strip()
            line = self.source.line(child)
            if not ident:
                self.error(child, 'Component has no "id": every piece of hardware needs one')
                continue
            if ident in components:
                self.error(
                    child,
                    f'duplicate id "{ident}" in <Hardware> (first declared at line {components[ident].line})',
                    "id",
                )
                continue
            properties = {k: v for k, v in child.attrib.items() if k not in ("id", "type", "chemical") and v.strip()}
            components[ident] = Component(
                ident, child.get("type") or None, child.get("chemical") or None, line, properties
            )
        return components

    def _reagents(self, element: etree._Element | None) -> dict[str, Reagent]:
        reagents: dict[str, Reagent] = {}
        if element is None:
            return reagents
        for child in _elements(element):
            if _local(child) != "Reagent":
                self.error(child, f"<{_local(child)}> is not allowed in <Reagents>: expected <Reagent>")
                continue
            self._check_attributes(child, _REAGENT_ATTRIBUTES, "Reagent")
            name = (_value(child, "name") or _value(child, "id") or "").strip()
            line = self.source.line(child)
            if not name:
                self.error(child, 'Reagent has no "name" (or "id"): every reagent needs one')
                continue
            if name in reagents:
                self.error(
                    child, f'duplicate reagent "{name}" in <Reagents> (first declared at line {reagents[name].line})'
                )
                continue
            reagent = Reagent(
                name, line, role=_value(child, "role"), properties={k: v for k, v in child.attrib.items() if v.strip()}
            )
            if reagent.role is not None:
                try:
                    reagent.role = V.convert("Reagent", "role", reagent.role, V.TEXT, REAGENT_ROLES)
                except V.ValueProblem as exc:
                    self.error(child, str(exc), "role")
            if _value(child, "solid") is not None:
                reagent.solid = V.parse_bool(child.get("solid"))
                if reagent.solid is None:
                    self.error(
                        child,
                        f'Reagent: Value "{child.get("solid")}" does not match "solid" prop limit. Expected "true" or "false".',
                        "solid",
                    )
            reagent.density = self._ratio(child, "density", ("g/mL", "g/ml", "g/cm3", "kg/L", "kg/l"), "1.0 g/mL")
            reagent.molecular_weight = self._ratio(child, "molecular_weight", ("g/mol",), "58.44 g/mol")
            reagent.concentration = self._ratio(
                child, "concentration", ("M", "mol/L", "mol/l", "mmol/mL", "mmol/ml"), "1.0 mol/L"
            )
            reagents[name] = reagent
        return reagents

    def _ratio(self, element: etree._Element, prop: str, units: tuple[str, ...], example: str) -> float | None:
        """A number with an optional compound unit (density, molar mass, concentration)."""
        text = _value(element, prop)
        if text is None:
            return None
        match = re.fullmatch(r"\s*((?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S*)\s*", text)
        if not match or (match.group(2) and match.group(2) not in units):
            self.error(
                element,
                f'Reagent: Value "{text}" does not match "{prop}" prop limit. Expected a value such as "{example}".',
                prop,
            )
            return None
        return float(match.group(1))

    def _parameters(self, element: etree._Element | None, scope: _Scope | None = None) -> dict[str, Parameter]:
        parameters: dict[str, Parameter] = {}
        if element is None:
            return parameters
        for child in _elements(element):
            if _local(child) != "Parameter":
                self.error(child, f"<{_local(child)}> is not allowed in <Parameters>: expected <Parameter>")
                continue
            self._check_attributes(child, _PARAMETER_ATTRIBUTES, "Parameter")
            ident = child.get("id", "").strip()
            line = self.source.line(child)
            if not ident:
                self.error(child, 'Parameter has no "id"')
                continue
            if ident in parameters:
                self.error(
                    child, f'duplicate parameter "{ident}" (first declared at line {parameters[ident].line})', "id"
                )
                continue
            ptype = child.get("type")
            kind = _PARAMETER_KINDS.get((ptype or "str").strip().lower())
            if kind is None:
                known = ", ".join(sorted(_PARAMETER_KINDS))
                self.error(child, f'Parameter "{ident}": type "{ptype}" is not one of {known}', "type")
                kind = V.TEXT
            parameter = Parameter(ident, ptype, child.get("value"), line=line)
            for prop in ("value", "min", "max"):
                text = child.get(prop)
                if text is None:
                    continue
                try:
                    typed = V.convert(f"Parameter {ident}", prop, text, kind)
                except V.ValueProblem as exc:
                    self.error(child, str(exc), prop)
                    continue
                setattr(parameter, {"value": "value", "min": "minimum", "max": "maximum"}[prop], typed)
            parameters[ident] = parameter
        return parameters

    # -- blueprints -------------------------------------------------------------------

    def _blueprint(self, element: etree._Element, experiment: Experiment) -> None:
        ident = element.get("id", "").strip()
        if not ident:
            self.error(element, 'Blueprint has no "id": the id is the tag that uses it as a step')
            return
        if ident in experiment.blueprints or ident in STEP_TYPES:
            what = "a standard step" if ident in STEP_TYPES else "another Blueprint"
            self.error(element, f'Blueprint id "{ident}" is already {what}', "id")
            return
        self._check_attributes(element, {"id", "comment"}, "Blueprint")
        parts = self._parts(element, "Blueprint", ("Hardware", "Reagents", "Parameters", "Procedure"))
        blueprint = Blueprint(ident, self.source.line(element))
        blueprint.hardware = self._hardware(parts.get("Hardware"))
        blueprint.reagents = self._reagents(parts.get("Reagents"))
        blueprint.parameters = self._parameters(parts.get("Parameters"))
        procedure = parts.get("Procedure")
        if procedure is None:
            self.error(element, f"Blueprint {ident} has no <Procedure>")
        else:
            blueprint.base_scale = procedure.get("base_scale")
        experiment.blueprints[ident] = blueprint
        self.state.blueprints[ident] = (blueprint, procedure)

    def _blueprint_step(self, element: etree._Element, scope: _Scope, section: str | None) -> Step | None:
        tag = _local(element)
        blueprint, procedure = self.state.blueprints[tag]
        if tag in self.state.expanding:
            self.error(element, f"Blueprint {tag} uses itself: " + " -> ".join(self.state.expanding + [tag]))
            return None
        vessels: dict[str, str] = {}
        reagents: dict[str, str] = {}
        parameters = dict(blueprint.parameters)
        bindings: dict[str, str] = {}
        for name, text in element.attrib.items():
            bindings[name] = text
            if name == "comment" or name in ("equiv_reference", "equiv_amount"):
                continue
            key = name[len("param.") :] if name.startswith("param.") else name
            if name.startswith("param."):
                text = self._parameter_text(element, name, text, scope)
                if text is None:
                    continue
            if key in blueprint.hardware:
                resolved = self._resolve(element, name, text.strip(), scope.vessels, "vessel", "Hardware")
                if resolved:
                    vessels[key] = resolved
            elif key in blueprint.reagents:
                resolved = self._resolve(element, name, text.strip(), scope.reagents, "reagent", "Reagents")
                if resolved:
                    reagents[key] = resolved
            elif key in blueprint.parameters:
                declared = blueprint.parameters[key]
                parameters[key] = dataclasses.replace(declared, text=text, value=None)
                kind = _PARAMETER_KINDS.get((declared.type or "str").lower(), V.TEXT)
                try:
                    parameters[key].value = V.convert(tag, name, text, kind) if text is not None else None
                except V.ValueProblem as exc:
                    self.error(element, str(exc), name)
            else:
                self.error(element, f"{name} is not a valid attribute for {tag}.", name)
        step = BlueprintStep(name=tag, blueprint=tag, bindings=bindings, section=section, **self._position(element))
        if procedure is None:
            return step
        inner = scope.widened(
            vessels={k: k for k in blueprint.hardware} | vessels,
            reagents={k: k for k in blueprint.reagents} | reagents,
            parameters=parameters,
            blueprint=tag,
        )
        self.state.expanding.append(tag)
        try:
            step.body = self._steps(procedure, inner, section)
        finally:
            self.state.expanding.pop()
        return step

    # -- procedure --------------------------------------------------------------------

    def _procedure(self, element: etree._Element, scope: _Scope) -> list[Step]:
        self._check_attributes(element, {"base_scale", "comment"}, "Procedure")
        steps: list[Step] = []
        for child in _elements(element):
            name = _local(child)
            if name in SECTIONS:
                self._check_attributes(child, {"comment"}, name)
                steps.extend(self._steps(child, scope, name))
            else:
                steps.extend(self._steps_of([child], scope, None))
        if not steps and not self.diagnostics:
            self.error(element, "<Procedure> has no steps")
        return steps

    def _steps(self, element: etree._Element, scope: _Scope, section: str | None) -> list[Step]:
        return self._steps_of(_elements(element), scope, section)

    def _steps_of(self, elements: list[etree._Element], scope: _Scope, section: str | None) -> list[Step]:
        steps = []
        for child in elements:
            step = self._step(child, scope, section)
            if step is not None:
                steps.append(step)
        return steps

    def _position(self, element: etree._Element) -> dict[str, Any]:
        location = self.source.location(element)
        return {"line": location.line, "col": location.column}

    _UNSET = object()

    def _parameter_text(self, element, attribute: str, ident: str, scope: _Scope, required: bool = True):
        """The text of parameter ``ident``; None (after an error) if undeclared or without a value.

        With ``required=False`` an undeclared id is not an error: the value is then a
        literal that merely could have been a parameter id (returns _UNSET).
        """
        parameter = scope.parameters.get(ident.strip())
        if parameter is None:
            if required:
                self.error(
                    element,
                    f'"{ident}" used as parameter in procedure but not declared in <Parameters> section of XDL',
                    attribute,
                )
                return None
            return self._UNSET
        if parameter.text is None:
            self.error(
                element,
                f'parameter "{parameter.id}" has no value: give it one in <Parameters> or where the Blueprint is used',
                attribute,
            )
        return parameter.text

    def _resolve(
        self, element, attribute: str, value: str, names: dict[str, str], what: str, section: str
    ) -> str | None:
        if value in names:
            return names[value]
        self.error(
            element, f'"{value}" used as {what} in procedure but not declared in <{section}> section of XDL', attribute
        )
        return None

    def _step(self, element: etree._Element, scope: _Scope, section: str | None) -> Step | None:
        tag = _local(element)
        if tag in self.state.blueprints:
            return self._blueprint_step(element, scope, section)
        cls = STEP_TYPES.get(tag)
        if cls is None:
            if tag in SECTIONS:
                self.error(
                    element, f"<{tag}> is a section: it goes directly inside <Procedure>, not inside a step or section"
                )
            else:
                known = list(STEP_TYPES) + list(self.state.blueprints)
                self.error(element, f"{tag} is not a valid step type.{_did_you_mean(tag, known)}")
            return None
        if not issubclass(cls, (Repeat, Block)):
            for child in _elements(element):
                self.error(child, f"<{tag}> cannot contain other elements (found <{_local(child)}>)")
        values, loop_variables, given = self._attribute_values(element, cls, scope)
        if values is None:
            return None
        try:
            step = cls(section=section, given=given, **self._position(element), **values)
        except TypeError as exc:  # pragma: no cover - a mismatch between spellings and fields is a bug
            raise AssertionError(f"{tag}: {exc}") from exc
        if isinstance(step, Repeat):
            self._repeat(element, step, loop_variables, scope, section)
        elif isinstance(step, Block):
            step.body = self._steps(element, scope, section)
            if not step.body and not _elements(element):
                self.error(element, f"{tag}: No children specified.")
            if isinstance(step, Async) and step.pid is not None:
                self.state.async_pids.setdefault(step.pid, step.line or 0)
        elif isinstance(step, Await) and step.pid not in self.state.async_pids:
            self.error(element, f'Await: no <Async pid="{step.pid}"> before this step', "pid")
        self._check_quantities(element, step)
        return step

    def _attribute_values(self, element, cls: type[Step], scope: _Scope):
        """The typed keyword arguments of a step, a Repeat's loop variables and the fields the file gave.

        An empty attribute is unset (but its name must still be one the step has).
        """
        tag = cls.name
        spellings = cls.spellings()
        fields = cls.attributes()
        values: dict[str, Any] = {}
        loop_variables: dict[str, list[tuple[str, str]]] = {}
        present: set[str] = set()
        ok = True
        for name, text in element.attrib.items():
            attribute = name
            if name.startswith("param."):
                name = name[len("param.") :]
                if not text.strip():
                    continue
                text = self._parameter_text(element, attribute, text, scope)
                if text is None:
                    ok = False
                    continue
            elif issubclass(cls, Repeat) and "." in name:
                var, _, prop = name.partition(".")
                loop_variables.setdefault(var, []).append((prop, text))
                continue
            field_name = spellings.get(name)
            if field_name is None:
                self.error(
                    element, f"{name} is not a valid attribute for {tag}.{_did_you_mean(name, spellings)}", attribute
                )
                ok = False
                continue
            if not text.strip():
                continue  # unset, as the reference reads it
            present.add(field_name)
            if field_name in values:
                self.error(element, f'{tag}: "{name}" and another spelling of it are both given', attribute)
                continue
            kind = fields[field_name].metadata["kind"]
            if kind == V.VESSEL:
                resolved = self._resolve(element, attribute, text.strip(), scope.vessels, "vessel", "Hardware")
                ok = ok and resolved is not None
                values[field_name] = resolved
                continue
            if kind == V.REAGENT:
                resolved = self._resolve(element, attribute, text.strip(), scope.reagents, "reagent", "Reagents")
                ok = ok and resolved is not None
                values[field_name] = resolved
                continue
            if kind != V.TEXT:  # a parameter id in place of a value
                resolved = self._parameter_text(element, attribute, text, scope, required=False)
                if resolved is None:
                    ok = False
                    continue
                text = text if resolved is self._UNSET else resolved
            try:
                values[field_name] = V.convert(tag, name, text, kind, fields[field_name].metadata["choices"])
            except V.ValueProblem as exc:
                self.error(element, str(exc), attribute)
                ok = False
        given = frozenset(values)
        if cls.spec is not None:
            for missing in cls.spec.missing(present):
                kind = fields[missing].metadata["kind"] if missing in fields else V.TEXT
                self.error(element, f'{tag}: missing mandatory attribute "{missing}" ({V.hint(kind)})')
                ok = False
        return (values if ok else None), loop_variables, given

    def _check_quantities(self, element, step: Step) -> None:
        """Fill mass/volume from a plain ``amount`` and refuse an addition of nothing said."""
        if isinstance(step, (Add, AddSolid)):
            if getattr(step, "mol", None) is not None and step.amount is None:  # XDL 1.x's AddSolid mol
                step.amount = step.mol
            amount = step.amount
            if amount is not None and not amount.per_equivalent:
                if amount.kind == "volume" and getattr(step, "volume", None) is None and isinstance(step, Add):
                    step.volume, step.amount = amount.value, None
                elif amount.kind == "mass" and step.mass is None:
                    step.mass, step.amount = amount.value, None
            how_much = (getattr(step, "volume", None), step.mass, step.amount)
            if all(value is None for value in how_much):
                need = "volume, mass or amount" if isinstance(step, Add) else "mass or amount"
                self.error(element, f"{step.name}: say how much to add ({need})")

    def _repeat(self, element, step: Repeat, loop_variables, scope: _Scope, section: str | None) -> None:
        matches: dict[str, list[str]] = {}
        for var, specs in loop_variables.items():
            if var in scope.vessels or var in scope.reagents or var in scope.parameters:
                self.error(
                    element,
                    f"{var} used as a general variable in Repeat but also found as an id in Reagents, Parameters or Hardware.",
                )
                continue
            matches[var] = self._loop_matches(specs)
            if not matches[var]:
                spec = ", ".join(f'{p}="{v}"' for p, v in specs)
                self.error(element, f"Repeat: loop variable {var} ({spec}) matches no reagent or hardware")
        step.loop_variables = loop_variables
        step.matches = matches
        inner = scope.widened(vessels={v: v for v in loop_variables}, reagents={v: v for v in loop_variables})
        step.body = self._steps(element, inner, section)
        if not step.body and not _elements(element):
            self.error(element, "Repeat: No children specified.")
        monitors = [s for s in step.body if s.name in ("Monitor", "MockMeasure")]
        if step.count is not None and loop_variables:
            self.error(element, "Repeat step cannot have both repeats and general variables.")
        if step.count is not None and monitors:
            self.error(element, "Repeat step cannot have both repeats and a measurement.")
        if loop_variables and monitors:
            self.error(element, "Repeat step cannot have both loop variables and a measurement.")
        if len(monitors) > 1:
            self.error(element, "Repeat: more than one <Monitor> child; one Monitor decides when the Repeat ends")
        if step.count is None and not loop_variables and not monitors and step.body and not isinstance(step, Loop):
            self.error(element, 'Repeat without "repeats", loop variables or a <Monitor> child would never end')

    def _loop_matches(self, specs: list[tuple[str, str]]) -> list[str]:
        experiment = self._experiment
        if experiment is None:
            return []

        def fits(properties: dict[str, str]) -> bool:
            for prop, wanted in specs:
                if prop == "kind":
                    continue
                have = properties.get(prop)
                if have is None or have.strip().lower() != wanted.strip().lower():
                    return False
            return True

        kinds = {v for p, v in specs if p == "kind"}
        found = []
        if not kinds or "Reagent" in kinds:
            found += [r.name for r in experiment.reagents.values() if fits(r.properties)]
        if not kinds or "Hardware" in kinds:
            found += [c.id for c in experiment.hardware.values() if fits({"type": c.type or "", **c.properties})]
        return found


def parse(source: Source) -> Experiment:
    """Parse a loaded :class:`Source`; raises InputError with every diagnostic of the file."""
    parser = _Parser(source)
    experiment = parser.parse()
    if parser.diagnostics:
        unique = list(dict.fromkeys(parser.diagnostics))
        unique.sort(key=lambda d: (d.location.line or 0, d.location.column or 0))
        raise InputError(unique)
    return experiment


def parse_bytes(data: bytes | str, name: str) -> Experiment:
    return parse(parse_source(data, name))
