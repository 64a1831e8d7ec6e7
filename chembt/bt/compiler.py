"""Plan -> py_trees tree, and the tree as text, dot or BehaviorTree.CPP XML.

One memory Sequence per goal, under one root Sequence for the experiment; each action
becomes an instance of the skill that implements it, bound to the plan's arguments.
Decorators carry what only execution can refine: a skill that declares ``attempts > 1``
is wrapped in :class:`Retry`, one that ``grasps`` a vessel in :class:`RefineBeforeGrasp`
(inside the Retry, so each attempt looks again), one with a ``time_limit`` in
:class:`Timeout` (innermost: it bounds the skill, not the look before it); a plan Loop
becomes :class:`RepeatUntil`. A condition skill (``manifest.condition``, or the skill of
some loop's ``until`` in the same plan) used on its own, as a reference observation, is
an observation: its FAILURE ("does not hold yet") does not fail the step.

Every argument is checked against its skill's manifest before the tree is built, and all
the problems are reported together, each naming the step, the action and the parameter.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import py_trees
from py_trees.common import Status

from chembt.bt.belief import SCENE_KEY
from chembt.bt.decorators import RefineBeforeGrasp, RepeatUntil, Retry, Timeout
from chembt.bt.phases import PhasedSkill
from chembt.bt.registry import Registry, discover
from chembt.bt.skill import Skill, SkillContext, remapped
from chembt.errors import Diagnostic, InputError, Location
from chembt.plan import Action, Loop, Plan
from chembt.units import STANDARD_UNITS


class Compiler:
    """Builds trees from plans with one registry and one context."""

    def __init__(
        self, context: SkillContext | None = None, registry: Registry | None = None, source: str | None = None
    ):
        self.context = context if context is not None else SkillContext()
        self.registry = registry if registry is not None else discover()
        self.source = source  # the plan's or experiment's file, for error locations
        self._problems: list[Diagnostic] = []
        self._earlier: list[Action] = []  # the plan's actions so far: what a skill's check() may look back on

    def compile(self, plan: Plan) -> py_trees.behaviour.Behaviour:
        self._problems = []
        self._earlier = []
        self._conditions = {item.until.name for goal in plan.goals for item in goal.items if isinstance(item, Loop)}
        goals = []
        for goal in plan.goals:
            where = f"step {goal.step} ({goal.description})"
            children = []
            for i, item in enumerate(goal.items, start=1):
                node = self._item(item, f"{where}, item {i}")
                if node is not None:
                    children.append(node)
            goals.append(
                py_trees.composites.Sequence(
                    name=f"step {goal.step}: {goal.description}", memory=True, children=children
                )
            )
        if self._problems:
            raise InputError(self._problems)
        return py_trees.composites.Sequence(name=plan.experiment or "experiment", memory=True, children=goals)

    def action_node(self, action: Action, where: str = "action"):
        """One action's node, decorated as in a compiled plan (raises InputError on bad arguments)."""
        self._problems = []
        self._earlier = []
        node = self._action(action, where)
        if self._problems or node is None:
            raise InputError(self._problems)
        return node

    # -- items -------------------------------------------------------------------
    def _item(self, item, where: str):
        if isinstance(item, Loop):
            body = [self._action(a, f"{where} (loop body {j})") for j, a in enumerate(item.body, start=1)]
            until = self._action(item.until, f"{where} (loop condition)", decorate=False)
            if until is not None and not until_is_sensing(until):
                self._problem(
                    where,
                    f"loop condition {item.until.name!r} is not a sensing skill (it writes nothing and reads no device)",
                )
            if until is None or any(b is None for b in body):
                return None
            try:
                return RepeatUntil(f"{item.name}", body, until, self.context, max_iterations=item.max_iterations)
            except ValueError as exc:
                self._problem(where, str(exc))
                return None
        node = self._action(item, where)
        if node is not None and self._is_condition(item.name):
            # a loop's condition used on its own (a reference observation): "not yet" is an outcome, not a fault
            node = py_trees.decorators.FailureIsSuccess(name=f"observe ({item.name})", child=node)
        return node

    def _is_condition(self, action_name: str) -> bool:
        entry = self.registry.find(action_name)
        return entry is not None and (entry.cls.manifest.condition or action_name in getattr(self, "_conditions", ()))

    def _action(self, action: Action, where: str, decorate: bool = True):
        earlier = tuple(self._earlier)
        self._earlier.append(action)
        entry = self.registry.find(action.name)
        if entry is None:
            self._problem(where, self.registry.unknown_message(action.name))
            return None
        cls = entry.cls
        try:
            args = cls.manifest.validate(action.args, lab=self.context.lab, where=where)
        except InputError as exc:
            self._problems.extend(self._located(d) for d in exc.diagnostics)
            return None
        missing = self._missing_capabilities(cls)
        if missing:
            self._problem(where, f"skill {cls.manifest.name} needs {', '.join(missing)}, which this run does not have")
            return None
        name = node_name(cls, {k: v for k, v in args.items() if k in action.args})
        try:
            with remapped(action.remap):  # also reaches a plugin whose __init__ predates the remap argument
                skill = cls(name, action.args, self.context, trajectory=action.trajectory)
        except InputError as exc:
            for d in exc.diagnostics:
                self._problem(where, f"{d.location}: {d.message}")
            return None
        skill.plan_args = dict(action.args)
        skill.plan_before = earlier
        problems = skill.check()
        if problems:
            for problem in problems:
                self._problem(where, f"skill {cls.manifest.name}: {problem}")
            return None
        if not decorate:
            return skill
        node: py_trees.behaviour.Behaviour = skill
        limit = skill.time_limit()
        if limit is not None:  # inside the refinement: a look takes what it takes, the grasp is bounded
            node = Timeout(f"timeout {limit:.0f} s", node, self.context, duration_s=limit, refresh=skill.time_limit)
        vessel_param = cls.grasps
        if vessel_param and args.get(vessel_param):
            belief_key = skill.ports.get("scene", SCENE_KEY)  # the grasp's own belief, remapped or not
            node = RefineBeforeGrasp(
                f"refine {args[vessel_param]}", node, self.context, vessel=args[vessel_param], belief_key=belief_key
            )
        attempts = int(self.context.options.get("attempts", cls.attempts)) if cls.attempts > 1 else 1
        if attempts > 1:
            node = Retry(f"retry x{attempts}", node, self.context, attempts=attempts)
        return node

    def _missing_capabilities(self, cls) -> list[str]:
        if self.context.backend is None:
            return []  # a tree built to be shown, not run
        return [c for c in cls.manifest.requires if c != "planner" and self.context.capability(c) is None]

    def _problem(self, where: str, message: str) -> None:
        self._problems.append(Diagnostic(Location(file=self.source, key=where), message))

    def _located(self, diagnostic: Diagnostic) -> Diagnostic:
        if self.source is None:
            return diagnostic
        return Diagnostic(Location(file=self.source, key=str(diagnostic.location)), diagnostic.message)


def compile_plan(
    plan: Plan, context: SkillContext | None = None, registry: Registry | None = None, source: str | None = None
):
    """The behaviour tree of ``plan`` (raises InputError listing every bad action)."""
    return Compiler(context, registry, source).compile(plan)


def until_is_sensing(node: Skill) -> bool:
    m = node.manifest
    return bool(m.outputs) or any(c in ("camera", "balance", "hotplate") for c in m.requires)


def node_name(cls, args: dict) -> str:
    """A short, readable node name: the skill and its identifying arguments."""
    parts = [cls.manifest.name]
    for key, param in cls.manifest.parameters.items():
        value = args.get(key)
        if value is None or isinstance(value, bool):
            continue
        if param.kind in ("vessel", "device", "text"):
            parts.append(str(value))
        elif param.kind in STANDARD_UNITS and param.kind not in ("length", "angle"):
            parts.append(f"{value:g} {param.unit}")
    name = " ".join(parts)
    return name if len(name) <= 60 else name[:57] + "..."


# -- rendering ------------------------------------------------------------------
def to_unicode(root, show_status: bool = False) -> str:
    return py_trees.display.unicode_tree(root, show_status=show_status)


def to_dot(root) -> str:
    """Graphviz dot of the tree (py_trees' own rendering: shapes by node type)."""
    return py_trees.display.dot_tree(root, with_blackboard_variables=False).to_string()


BTCPP_DECORATORS = {
    Retry: ("RetryUntilSuccessful", lambda n: {"num_attempts": str(n.attempts)}),
    Timeout: ("Timeout", lambda n: {"msec": str(int(round(n.duration_s * 1000)))}),
    py_trees.decorators.FailureIsSuccess: ("ForceSuccess", lambda n: {}),
    RepeatUntil: ("RepeatUntil", lambda n: {"max_iterations": str(n.max_iterations)}),
    RefineBeforeGrasp: ("RefineBeforeGrasp", lambda n: {"vessel": n.vessel, "bound_m": f"{n.bound_m:g}"}),
}
CUSTOM_DECORATORS = {
    "RepeatUntil": {"max_iterations": "run the round until its last child (a sensing skill) succeeds"},
    "RefineBeforeGrasp": {"vessel": "the vessel to look at again", "bound_m": "largest shift accepted (m)"},
}


def to_btcpp_xml(root, tree_id: str = "experiment") -> str:
    """The tree as BehaviorTree.CPP v4 XML with a TreeNodesModel, so Groot can show it."""
    xml_root = ET.Element("root", {"BTCPP_format": "4", "main_tree_to_execute": tree_id})
    tree = ET.SubElement(xml_root, "BehaviorTree", {"ID": tree_id})
    skills: dict[str, type[Skill]] = {}
    _btcpp_node(root, tree, skills)
    phases: dict[str, type] = {}
    for key, node in list(skills.items()):
        if isinstance(key, tuple):  # ("subtree", ID): a skill whose phases are a subtree; its BehaviorTree shows them
            skills.pop(key)
            skills.pop(node.manifest.name, None)  # the model names each SubTree ID with the skill's ports
            skills[key[1]] = type(node)
            definition = ET.SubElement(xml_root, "BehaviorTree", {"ID": key[1]})
            sequence = ET.SubElement(definition, "Sequence", {"name": node.manifest.name})
            for phase in node.children:
                phases[type(phase).__name__] = type(phase)
                ET.SubElement(sequence, type(phase).__name__, {"name": phase.name})
    model = ET.SubElement(xml_root, "TreeNodesModel")
    for name, cls in sorted(phases.items()):
        ET.SubElement(model, "Action", {"ID": name}).text = " ".join((cls.__doc__ or "").split("\n\n")[0].split())
    for name, ports in CUSTOM_DECORATORS.items():
        deco = ET.SubElement(model, "Decorator", {"ID": name})
        for port, doc in ports.items():
            ET.SubElement(deco, "input_port", {"name": port}).text = doc
    for name, cls in sorted(skills.items()):
        action = ET.SubElement(model, "SubTree" if issubclass(cls, PhasedSkill) else "Action", {"ID": name})
        for key, param in cls.manifest.parameters.items():
            attrs = {"name": key, "type": "std::string" if param.unit is None else "double"}
            default = (
                None if param.required or isinstance(param.default, (list, np.ndarray)) else _port_value(param.default)
            )
            if default is not None:
                attrs["default"] = default
            doc = param.doc + (f" [{param.unit}]" if param.unit else "")
            ET.SubElement(action, "input_port", attrs).text = doc.strip()
        for pname, out in cls.manifest.outputs.items():
            ET.SubElement(
                action,
                "output_port",
                {"name": pname, "default": "{" + out.key.lstrip("/") + "}", "type": out.type_name()},
            ).text = out.doc or out.key
        for pname, inp in cls.manifest.inputs.items():
            if pname not in cls.manifest.outputs:
                ET.SubElement(
                    action,
                    "input_port",
                    {"name": pname, "default": "{" + inp.key.lstrip("/") + "}", "type": inp.type_name()},
                ).text = inp.doc or inp.key
    ET.indent(xml_root)
    return ET.tostring(xml_root, encoding="unicode") + "\n"


def _btcpp_node(node, parent, skills: dict) -> None:
    if isinstance(node, Skill):
        name = node.manifest.name
        skills.setdefault(name, type(node))
        attrs = {"name": node.name}
        for key, value in node.args.items():
            param = node.manifest.parameters[key]
            if value is None:
                continue
            if param.kind == "json":  # planner data (configurations, grasps), for the tree to run again
                text = json.dumps(_jsonable(value))
            elif param.kind == "trajectory":  # the motion is planned again when the tree runs again
                text = f"{len(value)} samples, {value.duration:.2f} s"
            elif param.unit and isinstance(value, (int, float)) and not isinstance(value, bool):
                text = f"{value:.10g} {param.unit}"
            else:
                text = _port_value(value)
            if text is not None:
                attrs[key] = text
        if node.trajectory is not None:
            attrs["trajectory"] = f"{len(node.trajectory)} samples, {node.trajectory.duration:.2f} s"
        ports = node.manifest.ports
        for pname, key in node.ports.items():  # a remapped port, the BT.CPP way: port="{key}"
            if key != ports[pname].key:
                attrs[pname] = "{" + key.lstrip("/") + "}"
        if isinstance(node, PhasedSkill):  # BT.CPP's SubTree, one BehaviorTree per set of phases
            subtree_id = name if not node.variant() else f"{name}.{node.variant()}"
            skills.setdefault(("subtree", subtree_id), node)
            ET.SubElement(parent, "SubTree", {"ID": subtree_id, **attrs})
            return
        ET.SubElement(parent, name, attrs)
        return
    for cls, (tag, attrs_of) in BTCPP_DECORATORS.items():
        if isinstance(node, cls):
            element = ET.SubElement(parent, tag, {"name": node.name, **attrs_of(node)})
            _btcpp_node(node.decorated, element, skills)
            return
    if isinstance(node, py_trees.composites.Sequence):
        element = ET.SubElement(parent, "Sequence", {"name": node.name})
    elif isinstance(node, py_trees.composites.Selector):
        element = ET.SubElement(parent, "Fallback", {"name": node.name})
    elif isinstance(node, py_trees.composites.Parallel):
        element = ET.SubElement(parent, "Parallel", {"name": node.name})
    else:
        element = ET.SubElement(parent, type(node).__name__, {"name": node.name})
    for child in node.children:
        _btcpp_node(child, element, skills)


def _jsonable(value):
    """Planner data as plain JSON (arrays as lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _port_value(value) -> str | None:
    if value is None:
        return None
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (np.ndarray, list, tuple)):
        flat = np.asarray(value, dtype=object).ravel()
        return ";".join(f"{float(v):g}" if isinstance(v, (int, float, np.floating)) else str(v) for v in flat)
    return str(value)


def count_nodes(root) -> dict[str, int]:
    """How many nodes of each kind a tree has (for reports)."""
    counts: dict[str, int] = {}
    for node in root.iterate():
        key = "skill" if isinstance(node, Skill) else type(node).__name__
        counts[key] = counts.get(key, 0) + 1
    return counts


__all__ = ["Compiler", "compile_plan", "to_unicode", "to_dot", "to_btcpp_xml", "node_name", "count_nodes", "Status"]
