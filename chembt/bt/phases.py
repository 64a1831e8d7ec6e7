"""Skills whose phases are visible: a skill node that is a sequence of small behaviours.

A skill that used to be a state machine inside one ``update`` (settle, capture, stir on,
judge) hides what it does from the live view, the record and Groot. A
:class:`PhasedSkill` is instead the root of a small subtree: ``phases()`` returns its
phases, :class:`Phase` behaviours that the skill ticks as a memory sequence (py_trees'
``Sequence(memory=True)``), so each phase is a status change of its own in ``--live``,
events.jsonl and the BT.CPP export (a ``<SubTree ID="skill">``).

The skill stays one node for everything above it: the compiler builds it from a plan
action like any skill, Retry and RefineBeforeGrasp find it among ``leaves()``, its
``feedback_message`` and ``progress`` are those of the phase that runs. The phases share
state through blackboard ports that each declares (``reads``/``writes``), under the skill
node's own namespace (``/phases/<node>/<port>``), never through attributes of each other;
configuration comes from the skill's validated ``args``.
"""

from __future__ import annotations

from typing import ClassVar, TypeVar

import py_trees
from py_trees.common import Access, Status

from chembt.bt.skill import Skill

PHASES_NAMESPACE = "/phases"
P = TypeVar("P", bound="Phase")


class Phase(py_trees.behaviour.Behaviour):
    """One phase of a :class:`PhasedSkill`: a small behaviour with declared ports.

    ``reads``/``writes`` name the ports (relative to the skill's namespace) this phase uses;
    ``get``/``set`` reach only those. ``self.skill`` gives the skill's ``args``, ``context``,
    ``now()`` and ``event()``.
    """

    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()

    def __init__(self, name: str, skill: PhasedSkill):
        super().__init__(name=name)
        self.skill = skill
        self.progress: tuple[float, float, str] | None = None
        self._ports = self.attach_blackboard_client(name=f"{skill.name}/{name}", namespace=skill.namespace)
        for port in self.reads:
            self._ports.register_key(key=port, access=Access.READ)
        for port in self.writes:
            self._ports.register_key(key=port, access=Access.WRITE)

    @property
    def args(self) -> dict:
        return self.skill.args

    @property
    def context(self):
        return self.skill.context

    @property
    def backend(self):
        return self.skill.context.backend

    def now(self) -> float:
        return self.skill.now()

    def event(self, kind: str, **fields) -> None:
        self.skill.event(kind, **{"step": self.name, **fields})

    def tick(self):
        if self.status != Status.RUNNING:
            self.feedback_message = ""  # each run of the phase says its own
            self.progress = None
        yield from super().tick()

    def get(self, port: str, default=None):
        """A port's value (``default`` when unset); the port must be in ``reads`` or ``writes``."""
        key = f"{self.skill.namespace}/{port}"
        if key not in py_trees.blackboard.Blackboard.storage:
            return default
        return self._ports.get(port)

    def set(self, port: str, value) -> None:
        """Set a port declared in ``writes``."""
        self._ports.set(port, value, overwrite=True)


class PhasedSkill(Skill):
    """A skill ticked as a memory sequence of its phases (subclasses implement ``phases``).

    ``initialise`` (per run of the node) clears the skill's ports, so every start begins
    afresh; a phase that fails fails the skill, the last phase's success is the skill's.
    """

    def __init__(self, name, args=None, context=None, trajectory=None, remap=None):
        super().__init__(name, args, context, trajectory, remap)
        self.namespace = f"{PHASES_NAMESPACE}/{_key(name)}_{self.id.hex[:6]}"
        self.children: list[py_trees.behaviour.Behaviour] = []
        for phase in self.phases():
            phase.parent = self
            self.children.append(phase)
        self.running_phase: py_trees.behaviour.Behaviour | None = None

    def phases(self) -> list[Phase]:
        raise NotImplementedError

    def variant(self) -> str:
        """Which set of phases this node has, when they depend on its arguments ("" when always the same):
        the BT.CPP export writes one ``<BehaviorTree ID="skill.variant">`` per set."""
        return ""

    def port(self, name: str, default=None):
        """A port's value as the phases left it (for reports and tests)."""
        return py_trees.blackboard.Blackboard.storage.get(f"{self.namespace}/{name}", default)

    def phase(self, cls: type[P]) -> P:
        """The phase of type ``cls`` (LookupError when this skill has none)."""
        for child in self.children:
            if isinstance(child, cls):
                return child
        raise LookupError(f"{self.name} has no {cls.__name__} phase")

    def initialise(self) -> None:
        storage = py_trees.blackboard.Blackboard.storage
        for key in [k for k in storage if k.startswith(self.namespace + "/")]:
            del storage[key]
        self.running_phase = self.children[0] if self.children else None

    def tick(self):
        if self.status != Status.RUNNING:
            self.started_at = self.now()
            self.runs += 1
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
        index = self.children.index(self.running_phase) if self.running_phase in self.children else 0
        for phase in self.children[index:]:
            self.running_phase = phase
            yield from phase.tick()
            self.feedback_message = phase.feedback_message or self.feedback_message
            self.progress = phase.progress
            if phase.status == Status.SUCCESS:
                self.phase_succeeded(phase)
            else:
                if phase.status == Status.RUNNING:
                    self.status = Status.RUNNING
                else:
                    self.stop(phase.status)
                yield self
                return
        self.stop(Status.SUCCESS)
        yield self

    def phase_succeeded(self, phase: Phase) -> None:
        """Called when ``phase`` succeeds (subclasses: remember how far a run got, for a retry)."""

    def update(self) -> Status:  # pragma: no cover (tick drives the phases)
        return self.status

    def stop(self, new_status: Status = Status.INVALID) -> None:
        if new_status == Status.INVALID:  # interrupted: the running phase leaves its hardware safe
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(new_status)
            self.running_phase = None
        super().stop(new_status)


def _key(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_") or "skill"
