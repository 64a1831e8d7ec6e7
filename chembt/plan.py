"""The plan: what the task and motion planner hands to the behaviour-tree compiler.

A plan is a list of goals, one or more per XDL step, planned in order. A goal holds
actions (a skill name with bound arguments and, for motions, the timed trajectory) and
loops: a body of actions run until a sensing skill's condition holds, for steps whose
repetitions are known only at run time (water added until the solute dissolves).
``chembt plan --out plan.json`` writes this as JSON; ``chembt tree`` and ``chembt run``
read it back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from chembt.motion.trajectory import Trajectory


@dataclass
class Action:
    """One skill invocation: ``name`` is the skill (and PDDL action), ``args`` its bound parameters.

    ``remap`` binds the skill's ports to other blackboard keys in this node (port name ->
    key, BehaviorTree.CPP's ``port="{key}"``), so that two nodes of one skill can keep their
    data apart.
    """

    name: str
    args: dict = field(default_factory=dict)
    trajectory: Trajectory | None = None
    remap: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict:
        data = {"type": "action", "name": self.name, "args": self.args}
        if self.trajectory is not None:
            data["trajectory"] = self.trajectory.to_json()
        if self.remap:
            data["remap"] = dict(self.remap)
        return data

    def describe(self) -> str:
        args = " ".join(f"{k}={v}" for k, v in self.args.items())
        return f"{self.name} {args}".strip()


@dataclass
class Loop:
    """Run ``body`` until the skill ``until`` succeeds (at most ``max_iterations`` times)."""

    body: list[Action]
    until: Action
    max_iterations: int = 20
    name: str = "loop"

    def to_json(self) -> dict:
        return {
            "type": "loop",
            "name": self.name,
            "body": [a.to_json() for a in self.body],
            "until": self.until.to_json(),
            "max_iterations": self.max_iterations,
        }


Item = Action | Loop


@dataclass
class Goal:
    """An intermediate goal planned for one XDL step (``step`` is its index, from 0)."""

    step: int
    description: str
    items: list[Item] = field(default_factory=list)

    def to_json(self) -> dict:
        return {"step": self.step, "description": self.description, "items": [i.to_json() for i in self.items]}


@dataclass
class Plan:
    experiment: str
    lab: str
    robot: str
    seed: int = 0
    goals: list[Goal] = field(default_factory=list)
    stats: dict = field(default_factory=dict)  # planning time, stream evaluations, ...

    def actions(self) -> list[Action]:
        """Every action in order, loop bodies once."""
        out: list[Action] = []
        for goal in self.goals:
            for item in goal.items:
                if isinstance(item, Loop):
                    out.extend(item.body)
                    out.append(item.until)
                else:
                    out.append(item)
        return out

    def to_json(self) -> dict:
        return {
            "experiment": self.experiment,
            "lab": self.lab,
            "robot": self.robot,
            "seed": self.seed,
            "goals": [g.to_json() for g in self.goals],
            "stats": self.stats,
        }

    @classmethod
    def from_json(cls, data: dict) -> Plan:
        return cls(
            experiment=data["experiment"],
            lab=data["lab"],
            robot=data["robot"],
            seed=int(data.get("seed", 0)),
            goals=[Goal(g["step"], g["description"], [_item_from_json(i) for i in g["items"]]) for g in data["goals"]],
            stats=dict(data.get("stats", {})),
        )


def _action_from_json(data: dict) -> Action:
    traj = data.get("trajectory")
    return Action(
        data["name"],
        dict(data.get("args", {})),
        Trajectory.from_json(traj) if traj else None,
        {str(k): str(v) for k, v in (data.get("remap") or {}).items()},
    )


def _item_from_json(data: dict) -> Item:
    if data.get("type") == "loop":
        return Loop(
            body=[_action_from_json(a) for a in data["body"]],
            until=_action_from_json(data["until"]),
            max_iterations=int(data.get("max_iterations", 20)),
            name=data.get("name", "loop"),
        )
    return _action_from_json(data)
