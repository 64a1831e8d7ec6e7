"""Behaviour trees written as BehaviorTree.CPP v4 XML, loaded into py_trees with chembt's skills.

What ``chembt tree --format btcpp-xml`` writes, or what a person writes or edits in Groot,
runs with ``chembt run TREE.xml``::

    <root BTCPP_format="4" main_tree_to_execute="hotplate_check">
      <BehaviorTree ID="hotplate_check">
        <Sequence name="stir and heat">
          <stir vessel="dish" speed_rpm="300 rpm" duration_s="1 min"/>
          <heat temperature_c="40 °C" hold_s="2 min"/>
        </Sequence>
      </BehaviorTree>
    </root>

A node's tag (or its ``ID`` in the v3 form ``<Action ID="stir" .../>``) is a skill's name
(or its PDDL action's); its attributes are the skill's parameters, quantities with their
units ("60 °C", "300 rpm", "2 min"; a bare number is in the parameter's standard unit),
``name`` names the node, and ``port="{key}"`` binds a port to another blackboard key
(BT.CPP's remapping; ``chembt skills list`` and the TreeNodesModel name the ports).
A skill whose phases are a subtree (:class:`chembt.bt.phases.PhasedSkill`) is exported as
``<SubTree ID="skill" .../>`` with a ``<BehaviorTree ID="skill">`` showing its phases; it
loads back as the skill (the phases are the skill's own, not the file's).

Control nodes and decorators map onto py_trees and chembt's run-clock decorators:
Sequence/SequenceWithMemory (memory), ReactiveSequence (no memory), Fallback,
ReactiveFallback, Parallel (``success_count`` -1/all or 1), RetryUntilSuccessful
(``num_attempts``: chembt's Retry, which asks the skills to replan between attempts),
Timeout (``msec``, on the run clock), Repeat (``num_cycles``), Inverter,
ForceSuccess/ForceFailure, and chembt's RepeatUntil (``max_iterations``: its child is a
Sequence whose last node is the sensing skill) and RefineBeforeGrasp (``vessel``,
``bound_m``). ``<SubTree ID="other"/>`` runs another BehaviorTree of the same file.

A motion skill given no planned trajectory (a hand-written tree) plans its own motion at
run time with the context's MotionPlanner. Every problem (an unknown node ID, an unknown
or bad attribute, a bad unit, a missing capability) is reported at once as
``file:line:column: message`` (an InputError: exit 2), before anything moves.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import py_trees
from lxml import etree

from chembt.bt.compiler import node_name
from chembt.bt.decorators import RefineBeforeGrasp, RepeatUntil, Retry, Timeout
from chembt.bt.registry import Registry, discover
from chembt.bt.skill import Skill, SkillContext, remapped
from chembt.errors import Diagnostic, InputError
from chembt.plan import Action
from chembt.xdl.source import Source, parse_source, read_bytes

REMAP = re.compile(r"^\{\s*([A-Za-z_/][\w/.\-]*)\s*\}$")
CONTROLS = ("Sequence", "SequenceWithMemory", "ReactiveSequence", "Fallback", "ReactiveFallback", "Parallel")
DECORATORS = (
    "RetryUntilSuccessful",
    "Timeout",
    "Repeat",
    "Inverter",
    "ForceSuccess",
    "ForceFailure",
    "RepeatUntil",
    "RefineBeforeGrasp",
)
GENERIC = ("Action", "Condition", "Control", "Decorator")  # BT.CPP v3's <Action ID="..."/>
IGNORED = ("TreeNodesModel",)
SUMMARY = re.compile(r"^\d+ samples, [\d.]+ s$")  # what the exporter writes in place of a trajectory


@dataclass
class LoadedTree:
    root: py_trees.behaviour.Behaviour
    tree_id: str
    source: str


def is_btcpp(path: str | Path) -> bool:
    """Whether ``path`` holds a BehaviorTree.CPP tree (an XML file whose root element is ``<root>``)."""
    path = Path(path)
    if path.suffix.lower() != ".xml" or not path.is_file():
        return False
    head = path.read_text(encoding="utf-8", errors="replace")[:4096]
    head = re.sub(r"<\?.*?\?>|<!--.*?-->", "", head, flags=re.S)
    match = re.search(r"<\s*([A-Za-z_][\w.\-]*)", head)
    return match is not None and match.group(1) == "root"


def load_tree(path: str | Path, context: SkillContext | None = None, registry: Registry | None = None) -> LoadedTree:
    """The py_trees tree of the BT.CPP file at ``path`` (InputError listing every problem, at file:line)."""
    name = str(path)
    return Loader(parse_source(read_bytes(path), name), context, registry).load()


def loads_tree(
    text: str, context: SkillContext | None = None, registry: Registry | None = None, name: str = "<tree>"
) -> LoadedTree:
    """As :func:`load_tree`, from the XML text."""
    return Loader(parse_source(text, name), context, registry).load()


class Loader:
    """Builds one file's tree; problems are gathered, then raised together."""

    def __init__(self, source: Source, context: SkillContext | None, registry: Registry | None):
        self.source = source
        self.context = context if context is not None else SkillContext()
        self.registry = registry if registry is not None else discover()
        self.problems: list[Diagnostic] = []
        self.trees: dict[str, etree._Element] = {}
        self._expanding: list[str] = []
        self._earlier: list[Action] = []  # the skills before the one being built, in the file's order

    # -- the document ----------------------------------------------------------------------
    def load(self) -> LoadedTree:
        root = self.source.root
        if root.tag != "root":
            raise InputError(
                self._diag(root, f"not a BehaviorTree.CPP file: the root element is <{root.tag}>, expected <root>")
            )
        fmt = root.get("BTCPP_format")
        if fmt is not None and fmt not in ("3", "4"):
            self._problem(root, f"BTCPP_format {fmt!r}: chembt reads formats 3 and 4", "BTCPP_format")
        for element in _elements(root):
            if element.tag == "BehaviorTree":
                tree_id = element.get("ID")
                if not tree_id:
                    self._problem(element, "a <BehaviorTree> needs an ID")
                elif tree_id in self.trees:
                    self._problem(element, f"BehaviorTree {tree_id!r} is defined twice", "ID")
                else:
                    self.trees[tree_id] = element
            elif element.tag not in IGNORED:
                self._problem(
                    element,
                    f"<{element.tag}> is not part of a BT.CPP file here (expected <BehaviorTree> or <TreeNodesModel>)",
                )
        main = self._main(root)
        node = None
        if main is not None:
            node = self._tree(main)
        if self.problems or node is None:
            raise InputError(self.problems or [self._diag(root, "no tree to run")])
        return LoadedTree(node, main, self.source.name)

    def _main(self, root) -> str | None:
        wanted = root.get("main_tree_to_execute")
        if wanted:
            if wanted not in self.trees:
                self._problem(
                    root,
                    f"main_tree_to_execute {wanted!r}: no BehaviorTree with that ID "
                    f"(trees: {', '.join(self.trees) or 'none'})",
                    "main_tree_to_execute",
                )
                return None
            return wanted
        # a skill's phases exported beside the main tree are not candidates
        candidates = [t for t in self.trees if self._phased_skill(t) is None]
        if len(candidates) == 1:
            return candidates[0]
        self._problem(
            root, "which tree runs? set main_tree_to_execute" if candidates else "the file holds no BehaviorTree"
        )
        return None

    def _tree(self, tree_id: str):
        element = self.trees[tree_id]
        children = list(_elements(element))
        if len(children) != 1:
            self._problem(element, f"BehaviorTree {tree_id!r} must hold exactly one node, it holds {len(children)}")
            return None
        self._expanding.append(tree_id)
        try:
            return self._node(children[0])
        finally:
            self._expanding.pop()

    # -- nodes -----------------------------------------------------------------------------
    def _node(self, element):
        tag = element.tag
        if tag in GENERIC:
            if not element.get("ID"):
                self._problem(element, f"<{tag}> needs an ID (the skill or node it is)")
                return None
            tag = element.get("ID")
        if tag in CONTROLS:
            return self._control(tag, element)
        if tag in DECORATORS:
            return self._decorator(tag, element)
        if tag == "SubTree":
            return self._subtree(element)
        if self.registry.find(tag) is not None:
            return self._skill(tag, element)
        known = ", ".join([*CONTROLS, *DECORATORS, "SubTree"])
        self._problem(
            element,
            f"unknown node ID {tag!r}: not a skill ({', '.join(self.registry.names()) or 'none'}) "
            f"nor a control node or decorator ({known})",
        )
        return None

    def _children(self, element) -> list:
        built = [self._node(child) for child in _elements(element)]
        return [b for b in built if b is not None] if all(b is not None for b in built) else []

    def _control(self, tag: str, element):
        allowed = {"name"} | ({"success_count", "failure_count"} if tag == "Parallel" else set())
        self._check_attributes(element, allowed)
        name = element.get("name") or tag
        children = self._children(element)
        if not list(_elements(element)):
            self._problem(element, f"<{tag}> has no children")
            return None
        if not children:
            return None
        if tag in ("Sequence", "SequenceWithMemory", "ReactiveSequence"):
            return py_trees.composites.Sequence(name=name, memory=tag != "ReactiveSequence", children=children)
        if tag in ("Fallback", "ReactiveFallback"):
            return py_trees.composites.Selector(name=name, memory=tag == "Fallback", children=children)
        success = self._integer(element, "success_count", -1)
        failure = self._integer(element, "failure_count", 1)
        if success is None or failure is None:
            return None
        if failure != 1:
            self._problem(
                element, f"failure_count {failure}: chembt's Parallel fails when one child fails (1)", "failure_count"
            )
            return None
        policy: py_trees.common.ParallelPolicy.Base
        if success in (-1, len(children)):
            policy = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True)
        elif success == 1:
            policy = py_trees.common.ParallelPolicy.SuccessOnOne()
        else:
            self._problem(
                element, f"success_count {success}: chembt's Parallel succeeds on all (-1) or one (1)", "success_count"
            )
            return None
        return py_trees.composites.Parallel(name=name, policy=policy, children=children)

    def _decorator(self, tag: str, element):
        params = {
            "RetryUntilSuccessful": {"num_attempts"},
            "Timeout": {"msec"},
            "Repeat": {"num_cycles"},
            "RepeatUntil": {"max_iterations"},
            "RefineBeforeGrasp": {"vessel", "bound_m"},
        }.get(tag, set())
        self._check_attributes(element, {"name"} | params)
        kids = list(_elements(element))
        if len(kids) != 1:
            self._problem(element, f"<{tag}> decorates exactly one node, it holds {len(kids)}")
            return None
        name = element.get("name") or tag
        if tag == "RepeatUntil":
            return self._repeat_until(element, kids[0], name)
        child = self._node(kids[0])
        if child is None:
            return None
        context = self.context
        if tag == "RetryUntilSuccessful":
            attempts = self._integer(element, "num_attempts", None, minimum=1)
            return None if attempts is None else Retry(name, child, context, attempts=attempts)
        if tag == "Timeout":
            msec = self._number(element, "msec", minimum=1.0)
            return None if msec is None else Timeout(name, child, context, duration_s=msec / 1000.0)
        if tag == "Repeat":
            cycles = self._integer(element, "num_cycles", None, minimum=1)
            return None if cycles is None else py_trees.decorators.Repeat(name=name, child=child, num_success=cycles)
        if tag == "Inverter":
            return py_trees.decorators.Inverter(name=name, child=child)
        if tag == "ForceSuccess":
            return py_trees.decorators.FailureIsSuccess(name=name, child=child)
        if tag == "ForceFailure":
            return py_trees.decorators.SuccessIsFailure(name=name, child=child)
        # RefineBeforeGrasp
        vessel = element.get("vessel")
        lab = context.lab
        if not vessel:
            self._problem(element, "RefineBeforeGrasp needs vessel= (the vessel looked at again)")
            return None
        if lab is not None and vessel not in lab.vessels:
            self._problem(
                element, f"no vessel {vessel!r} in lab {lab.name} (vessels: {', '.join(lab.vessels)})", "vessel"
            )
            return None
        bound = self._number(element, "bound_m", minimum=0.0, default=0.05)
        return None if bound is None else RefineBeforeGrasp(name, child, context, vessel=vessel, bound_m=bound)

    def _repeat_until(self, element, child_element, name: str):
        rounds = self._integer(element, "max_iterations", 20, minimum=1)
        if child_element.tag not in ("Sequence", "SequenceWithMemory"):
            self._problem(child_element, "RepeatUntil's child is a <Sequence> whose last node is the sensing skill")
            return None
        self._check_attributes(child_element, {"name"})
        nodes = self._children(child_element)
        if not nodes or rounds is None:
            return None
        until = nodes[-1]
        if not isinstance(until, Skill):
            self._problem(
                list(_elements(child_element))[-1], "RepeatUntil's condition (the round's last node) must be a skill"
            )
            return None
        return RepeatUntil(name, nodes[:-1], until, self.context, max_iterations=rounds)

    def _subtree(self, element):
        tree_id = element.get("ID")
        if not tree_id:
            self._problem(element, "<SubTree> needs an ID")
            return None
        skill = self._phased_skill(tree_id)
        if skill is not None:  # an exported skill whose phases are a subtree: the phases are the skill's own
            return self._skill(skill, element, ignore=("ID", "_autoremap"))
        if tree_id not in self.trees:
            self._problem(element, f"SubTree {tree_id!r}: no BehaviorTree or skill with that ID", "ID")
            return None
        if tree_id in self._expanding:
            self._problem(
                element, f"SubTree {tree_id!r} contains itself ({' -> '.join([*self._expanding, tree_id])})", "ID"
            )
            return None
        self._check_attributes(element, {"ID", "name", "_autoremap"})
        return self._tree(tree_id)

    def _phased_skill(self, tree_id: str) -> str | None:
        """The skill a SubTree ID names ("observe_turbidity", or one set of its phases: "observe_turbidity.none")."""
        for candidate in (tree_id, tree_id.split(".", 1)[0]):
            if self.registry.find(candidate) is not None:
                return candidate
        return None

    def _skill(self, tag: str, element, ignore: tuple[str, ...] = ("ID",)):
        cls = self.registry.find(tag).cls
        manifest = cls.manifest
        args, remap, problems_before = {}, {}, len(self.problems)
        name = None
        for attribute, text in element.attrib.items():
            if attribute in ignore:
                continue
            if attribute == "name":
                name = text
                continue
            braces = REMAP.match(text.strip())
            if braces:
                if attribute not in manifest.ports:
                    kind = "a parameter: give it a value" if attribute in manifest.parameters else "no port of it"
                    self._problem(
                        element,
                        f"{attribute}={text!r}: {{key}} remaps a port, and {attribute!r} is {kind} "
                        f"(ports of {manifest.name}: {', '.join(manifest.ports) or 'none'})",
                        attribute,
                    )
                    continue
                remap[attribute] = braces.group(1)
                continue
            param = manifest.parameters.get(attribute)
            planned_motion = attribute == "trajectory" or (param is not None and param.kind == "trajectory")
            if planned_motion and SUMMARY.match(text.strip()):
                continue  # the exporter's summary of a planned motion: the skill plans it again at run time
            if param is None:
                if attribute in manifest.ports:
                    self._problem(
                        element,
                        f'{attribute}={text!r}: a port is bound to a blackboard key, written {attribute}="{{key}}"',
                        attribute,
                    )
                else:
                    self._problem(
                        element,
                        f"skill {manifest.name} has no parameter {attribute!r} (parameters: "
                        f"{', '.join(manifest.parameters) or 'none'}; ports: "
                        f"{', '.join(manifest.ports) or 'none'})",
                        attribute,
                    )
                continue
            try:
                value = _value(param.kind, text)
            except ValueError as exc:
                self._problem(element, f"parameter {attribute!r}: {exc}", attribute)
                continue
            if value is not None:
                args[attribute] = value
        try:  # the parameters given are checked even when some attribute was wrong: every problem at once
            validated = manifest.validate(args, lab=self.context.lab, where=name or manifest.name)
            manifest.bind_ports(remap, where=name or manifest.name)
        except InputError as exc:
            for diagnostic in exc.diagnostics:
                bad = re.search(r"parameter '([^']+)'|port '([^']+)'", diagnostic.message)
                attribute = next((g for g in bad.groups() if g), None) if bad else None
                self._problem(element, f"skill {manifest.name}: {diagnostic.message}", attribute)
            return None
        if len(self.problems) > problems_before:
            return None
        missing = self._missing_capabilities(cls)
        if missing:
            self._problem(element, f"skill {manifest.name} needs {', '.join(missing)}, which this run does not have")
            return None
        node_name = name or _node_name(cls, validated, args)
        try:
            with remapped(remap):  # as the compiler does: also reaches a plugin whose __init__ predates remap
                skill = cls(node_name, args, self.context, trajectory=None)
        except InputError as exc:
            for diagnostic in exc.diagnostics:
                self._problem(element, diagnostic.message)
            return None
        skill.plan_before = tuple(self._earlier)  # what check() knows of the tree before it, as for a plan
        self._earlier.append(
            Action(manifest.name, {k: v for k, v in validated.items() if k in args})
        )  # in standard units
        for problem in skill.check():
            self._problem(element, f"skill {manifest.name}: {problem}")
        skill.plan_args = dict(args)
        return skill

    def _missing_capabilities(self, cls) -> list[str]:
        if self.context.backend is None:
            return []  # a tree built to be shown, not run
        return [c for c in cls.manifest.requires if c != "planner" and self.context.capability(c) is None]

    # -- attributes ------------------------------------------------------------------------
    def _check_attributes(self, element, allowed: set[str]) -> None:
        for attribute in element.attrib:
            if attribute not in allowed:
                self._problem(
                    element,
                    f"<{element.tag}> has no attribute {attribute!r} (attributes: {', '.join(sorted(allowed))})",
                    attribute,
                )

    def _integer(self, element, attribute: str, default, minimum: int | None = None) -> int | None:
        return self._numeric(element, attribute, int, "an integer", default, minimum)

    def _number(
        self, element, attribute: str, minimum: float | None = None, default: float | None = None
    ) -> float | None:
        return self._numeric(element, attribute, float, "a number", default, minimum)

    def _numeric(self, element, attribute: str, parse, what: str, default, minimum):
        """A control node's numeric attribute (``default`` None: required), reported where it is wrong."""
        text = element.get(attribute)
        if text is None:
            if default is None:
                self._problem(element, f"<{element.tag}> needs {attribute}=")
            return default
        try:
            value = parse(text.strip())
        except ValueError:
            self._problem(element, f"{attribute}: expected {what}, got {text!r}", attribute)
            return None
        if minimum is not None and value < minimum:
            self._problem(element, f"{attribute}: at least {minimum:g}, got {value:g}", attribute)
            return None
        return value

    def _diag(self, element, message: str, attribute: str | None = None) -> Diagnostic:
        return Diagnostic(self.source.location(element, attribute), message)

    def _problem(self, element, message: str, attribute: str | None = None) -> None:
        self.problems.append(self._diag(element, message, attribute))


def _elements(element):
    return (child for child in element if isinstance(child.tag, str))


def _value(kind: str, text: str):
    """An attribute's text as the parameter's kind takes it (quantities stay text: the manifest parses units)."""
    text = text.strip()
    if kind == "bool":
        lowered = text.lower()
        if lowered not in ("true", "false", "1", "0"):
            raise ValueError(f"expected true or false, got {text!r}")
        return lowered in ("true", "1")
    if kind in ("list", "pose"):
        try:
            return [float(v) for v in re.split(r"[;,\s]+", text.strip("[]")) if v]
        except ValueError:
            raise ValueError(f"expected numbers separated by ';', got {text!r}") from None
    if kind == "json":
        if text in ("", "null"):
            return None
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            if ";" in text:
                return _value("list", text)
            return text
    if kind == "trajectory":
        raise ValueError("a trajectory is planned, not written: leave it out and the skill plans its own motion")
    return text


def _node_name(cls, validated: dict, given: dict) -> str:
    """The compiler's readable node name, from the parameters the file gave."""
    return node_name(cls, {k: v for k, v in validated.items() if k in given})
