"""The skill plugin contract: a py_trees behaviour with a declarative manifest.

A skill says up front what it takes and what it touches (BehaviorTree.CPP's
``providedPorts``): its parameters with units and ranges, the capabilities it needs
("arm", "gripper", "hotplate", "balance", "camera", "planner"), the blackboard keys it
reads and writes, and the PDDL action it implements. The compiler checks a plan's
arguments against the manifest before anything moves, so a bad argument is an error
naming the skill and the parameter, not a fault half-way through a run.

Lifecycle (py_trees): ``initialise`` when the skill starts, ``update`` on every tick at
the control rate on the run's clock (it must never block: start a motion or a device
change and return RUNNING; look again next tick), ``terminate`` when it finishes or is
interrupted. A sensing skill used as a loop's condition (``Loop.until``) returns SUCCESS
when its condition holds and FAILURE when it does not yet hold; a fault (a device that
stopped answering) is raised as a :class:`chembt.errors.ChembtError` and halts the run
safely.

Results go to the blackboard under ``/results/<key>`` (``self.result(key, value)``) and
end up in the run's summary.json.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Protocol

import numpy as np
import py_trees

from chembt.errors import Diagnostic, InputError, Location
from chembt.units import STANDARD_UNITS, UnitError, parse_quantity

CAPABILITIES = ("arm", "gripper", "hotplate", "balance", "camera", "planner")
# kinds that are not physical quantities
PLAIN_KINDS = ("vessel", "device", "pose", "text", "number", "integer", "bool", "list", "json", "trajectory")
RESULTS = "/results"


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Param:
    """One parameter of a skill.

    ``kind`` is a quantity kind of :mod:`chembt.units` ("mass", "time", "temperature",
    "speed", "volume", ...; values are normalised to its standard unit, which ``unit``
    names) or one of PLAIN_KINDS. ``minimum``/``maximum`` are in the standard unit.
    """

    kind: str
    doc: str = ""
    default: Any = REQUIRED
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple = ()

    def __post_init__(self) -> None:
        if self.kind not in STANDARD_UNITS and self.kind not in PLAIN_KINDS:
            raise ValueError(f"unknown parameter kind {self.kind!r}")

    @property
    def unit(self) -> str | None:
        return STANDARD_UNITS.get(self.kind)

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def summary(self) -> str:
        text = self.kind + (f" [{self.unit}]" if self.unit else "")
        if self.minimum is not None or self.maximum is not None:
            lo = "" if self.minimum is None else f"{self.minimum:g}"
            hi = "" if self.maximum is None else f"{self.maximum:g}"
            text += f" {lo}..{hi}"
        if not self.required:
            text += f" = {self.default!r}"
        return text


@dataclass(frozen=True)
class SkillManifest:
    """What a skill takes, needs and touches; checked before a run starts."""

    name: str
    description: str
    parameters: dict[str, Param] = field(default_factory=dict)
    requires: tuple[str, ...] = ()
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    pddl_action: str | None = None
    condition: bool = False  # a sensing skill whose FAILURE means "does not hold yet", never a fault

    def __post_init__(self) -> None:
        unknown = [c for c in self.requires if c not in CAPABILITIES]
        if unknown:
            raise ValueError(f"skill {self.name}: unknown capabilities {unknown} (known: {', '.join(CAPABILITIES)})")

    def validate(self, args: dict, lab=None, where: str | None = None) -> dict:
        """Check and normalise ``args``; raise InputError naming the skill and each bad parameter.

        Quantities become floats in their standard unit; missing optional parameters take
        their defaults; vessel and device ids are checked against ``lab`` when given.
        """
        args = dict(args or {})
        place = f"skill {self.name}" + (f" ({where})" if where and where != self.name else "")
        problems: list[str] = []
        out: dict = {}
        for key in sorted(set(args) - set(self.parameters)):
            known = ", ".join(self.parameters) or "none"
            problems.append(f"unknown parameter {key!r} (parameters: {known})")
        for key, param in self.parameters.items():
            if key not in args or args[key] is None:
                if param.required:
                    problems.append(f"parameter {key!r} is required ({param.summary()})")
                else:
                    out[key] = param.default
                continue
            try:
                out[key] = _convert(param, args[key], lab)
            except (UnitError, ValueError, TypeError) as exc:
                problems.append(f"parameter {key!r}: {exc}")
        if problems:
            raise InputError([Diagnostic(Location(file=place), p) for p in problems])
        return out


def _convert(param: Param, value, lab):
    kind = param.kind
    if kind in STANDARD_UNITS:
        number = parse_quantity(value, kind).value
        _check_range(param, number)
        return number
    if kind in ("number", "integer"):
        if isinstance(value, bool):
            raise ValueError(f"expected a {kind}, got {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise ValueError(f"expected a finite {kind}, got {value!r}")
        if kind == "integer":
            if number != int(number):
                raise ValueError(f"expected an integer, got {value!r}")
            number = int(number)
        _check_range(param, number)
        return number
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"expected true or false, got {value!r}")
        return value
    if kind == "text":
        text = str(value)
        if param.choices and text not in param.choices:
            raise ValueError(f"expected one of {', '.join(map(str, param.choices))}, got {text!r}")
        return text
    if kind == "vessel":
        vid = str(value)
        if lab is not None and vid not in lab.vessels:
            raise ValueError(f"no vessel {vid!r} in lab {lab.name} (vessels: {', '.join(lab.vessels)})")
        return vid
    if kind == "device":
        did = str(value)
        if lab is not None and did not in lab.devices:
            raise ValueError(f"no device {did!r} in lab {lab.name} (devices: {', '.join(lab.devices)})")
        return did
    if kind == "pose":
        pose = np.asarray(value, dtype=float)
        if pose.shape == (16,):
            pose = pose.reshape(4, 4)
        if pose.shape not in ((4, 4), (3,), (7,)) or not np.all(np.isfinite(pose)):
            raise ValueError("expected a 4x4 pose, xyz or xyz+quaternion")
        return pose
    if kind == "list":
        if not isinstance(value, (list, tuple, np.ndarray)):
            raise ValueError(f"expected a list, got {value!r}")
        return list(value)
    if kind == "json":  # structured planner data (a configuration, a grasp) passed through as is
        return value
    if kind == "trajectory":
        from chembt.motion.trajectory import Trajectory

        if isinstance(value, Trajectory):
            return value
        if not isinstance(value, dict):
            raise ValueError("expected a trajectory (its JSON object)")
        try:
            return Trajectory.from_json(value)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a trajectory: {exc}") from None
    raise ValueError(f"unknown kind {kind}")  # pragma: no cover (Param checks kinds)


def _check_range(param: Param, number: float) -> None:
    unit = f" {param.unit}" if param.unit else ""
    if param.minimum is not None and number < param.minimum:
        raise ValueError(f"{number:g}{unit} is below the minimum {param.minimum:g}{unit}")
    if param.maximum is not None and number > param.maximum:
        raise ValueError(f"{number:g}{unit} is above the maximum {param.maximum:g}{unit}")


class EventRecorder(Protocol):
    """What a skill needs of the run record (chembt.bt.record.RunRecord implements it)."""

    def event(self, kind: str, **fields) -> None: ...


class NullRecord:
    """A record that keeps nothing (for trees built only to be shown)."""

    def event(self, kind: str, **fields) -> None:
        pass


@dataclass
class SkillContext:
    """Everything a skill may use; nothing else (no simulator truth).

    ``perception`` is a hook ``(vessel_id) -> updated 4x4 pose or None`` that the
    perception module fills in; ``refine`` is what RefineBeforeGrasp and Retry call.
    """

    backend: Any = None  # chembt.backends.base.Backend
    robot: Any = None  # chembt.robots model (kinematics)
    planner: Any = None  # chembt.motion.MotionPlanner or None
    lab: Any = None  # chembt.world.layout.Lab
    record: EventRecorder = field(default_factory=NullRecord)
    blackboard: Any = None  # a py_trees blackboard Client for the executive's own keys
    perception: Callable[[str], Any] | None = None
    scene: Any = None  # the executive's belief of the workspace (poses of vessels), may be None
    options: dict = field(default_factory=dict)

    @property
    def clock(self):
        return self.backend.clock

    def now(self) -> float:
        return self.backend.clock.now() if self.backend is not None else 0.0

    def perceive(self, vessel_id: str):
        """Look at ``vessel_id`` again: its updated pose (4x4) or None when not seen."""
        if self.perception is None:
            return None
        return self.perception(vessel_id)

    def device(self, device_id: str | None, kind: str = "hotplate"):
        """The backend device ``device_id``, or the lab's one ``kind`` device when None.

        Raises DeviceError naming the device when the backend has no such device.
        """
        from chembt.errors import DeviceError

        devices = getattr(self.backend, "devices", {}) or {}
        if device_id is not None:
            if device_id not in devices:
                raise DeviceError(f"no device {device_id!r} on this backend (devices: {', '.join(devices) or 'none'})")
            return devices[device_id]
        return self.backend.hotplate() if kind == "hotplate" else self.backend.balance()

    def capability(self, name: str):
        """The backend object behind a capability, or None when this lab lacks it."""
        from chembt.errors import DeviceError

        backend = self.backend
        if backend is None:
            return None
        try:
            if name == "arm":
                return backend.arm
            if name == "gripper":
                return backend.gripper
            if name == "camera":
                return backend.camera
            if name == "hotplate":
                return backend.hotplate()
            if name == "balance":
                return backend.balance()
            if name == "planner":
                return self.planner
        except (DeviceError, AttributeError):
            return None
        return None


class Skill(py_trees.behaviour.Behaviour):
    """Base class of every skill plugin.

    Subclasses set ``manifest`` and implement ``initialise``/``update`` (and
    ``terminate`` to leave hardware safe when interrupted). ``self.args`` holds the
    validated arguments (quantities in standard units), ``self.context`` the
    :class:`SkillContext`, ``self.trajectory`` the plan's timed trajectory when the
    action has one. Set ``self.progress = (done, total, unit)`` for the live view's
    progress bar and ``self.feedback_message`` for its text.
    """

    manifest: ClassVar[SkillManifest]
    package: ClassVar[str] = ""  # set by the registry: the distribution that provides it
    attempts: ClassVar[int] = 1  # > 1: the compiler wraps the skill in Retry (replan, try again)
    grasps: ClassVar[str | None] = None  # the parameter naming the vessel grasped: RefineBeforeGrasp

    def __init__(self, name: str, args: dict | None = None, context: SkillContext | None = None, trajectory=None):
        super().__init__(name=name)
        self.context = context if context is not None else SkillContext()
        self.args = self.manifest.validate(args or {}, lab=self.context.lab, where=name)
        self.trajectory = trajectory
        self.progress: tuple[float, float, str] | None = None
        self.started_at: float | None = None
        self.runs = 0  # how many times this node has started (loops run it again)
        self._bb = self.attach_blackboard_client(name=name)
        for key in self.manifest.reads:
            self._bb.register_key(key=_absolute(key), access=py_trees.common.Access.READ)
        for key in self.manifest.writes:
            self._bb.register_key(key=_absolute(key), access=py_trees.common.Access.WRITE)

    # -- helpers for subclasses -------------------------------------------------
    @property
    def backend(self):
        return self.context.backend

    def now(self) -> float:
        return self.context.now()

    def elapsed(self) -> float:
        """Seconds on the run clock since this skill started."""
        return 0.0 if self.started_at is None else self.now() - self.started_at

    def event(self, kind: str, **fields) -> None:
        self.context.record.event(kind, skill=self.manifest.name, node=self.name, **fields)

    def read(self, key: str, default=None):
        """A blackboard value this skill declared in ``reads``; ``default`` when unset."""
        key = _absolute(key)
        storage = py_trees.blackboard.Blackboard.storage
        if key not in storage:
            return default
        return self._bb.get(key)

    def write(self, key: str, value) -> None:
        """Set a blackboard key this skill declared in ``writes``."""
        self._bb.set(_absolute(key), value, overwrite=True)

    def result(self, key: str, value) -> None:
        """Report a result (goes to summary.json); ``/results/<key>`` must be in ``writes``."""
        self.write(f"{RESULTS}/{key}", value)
        self.event("result", key=key, value=value)

    def replan(self, reason: str = "") -> bool:
        """Called by Retry and RefineBeforeGrasp before another attempt: plan the motion again.

        Return True when there is something new to try. Motion skills override this.
        """
        return False

    def time_limit(self) -> float | None:
        """Seconds on the run clock after which this skill has surely failed (Timeout), or None."""
        if self.trajectory is not None:
            return 2.0 * self.trajectory.duration + 10.0
        return None

    # -- py_trees lifecycle ------------------------------------------------------
    def tick(self):
        if self.status != py_trees.common.Status.RUNNING:
            self.started_at = self.now()
            self.runs += 1
        yield from super().tick()

    @classmethod
    def summary(cls) -> str:
        m = cls.manifest
        params = ", ".join(f"{k}: {p.summary()}" for k, p in m.parameters.items())
        return f"{m.description} ({params})" if params else m.description


def _absolute(key: str) -> str:
    return key if key.startswith("/") else "/" + key


def results() -> dict:
    """Every value under ``/results`` on the blackboard, keyed without the prefix."""
    prefix = RESULTS + "/"
    return {k[len(prefix):]: v for k, v in py_trees.blackboard.Blackboard.storage.items() if k.startswith(prefix)}


def clear_blackboard() -> None:
    """Forget every key (one run per process state; tests call this between runs)."""
    py_trees.blackboard.Blackboard.clear()
