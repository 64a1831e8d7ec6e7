"""What a bench can execute of an experiment, step by step, and why not.

The robot this project drives is an arm with an in-hand camera beside a hotplate-stirrer
(with a scale) and a balance. Of the XDL step library it executes the steps that pour,
heat, stir, wait and look: :data:`EXECUTABLE`. Every other step needs equipment such a
bench lacks; the step table says which (``needs``: "Filter: paper_lab has no filter").
An executable step can still be out of reach for how it is written (an Add of "2 eq",
a Transfer of "all", a Monitor of a quantity the camera does not measure) or for what
the lab has (no hotplate, no stirrer, no scale to pour onto).

:func:`executability` gives a :class:`Verdict` for every step (``experiment.walk()``
order); ``chembt validate --lab`` prints them, and :func:`require_executable` (used by
``chembt plan`` and ``chembt run``) refuses an experiment with any non-executable step,
listing them all at once.
"""

from __future__ import annotations

from dataclasses import dataclass

from chembt.errors import Diagnostic, InputError, Location
from chembt.world.layout import Lab
from chembt.xdl import steps as S
from chembt.xdl.model import Experiment
from chembt.xdl.values import ALL

EXECUTABLE = (
    "Add", "AddSolid", "Transfer", "Dissolve", "HeatChill", "HeatChillToTemp", "StartHeatChill", "StopHeatChill",
    "StartStir", "StopStir", "Stir", "Wait", "Crystallize", "Recrystallize", "Monitor", "Repeat", "Loop",
)  # fmt: skip
"""The steps this kind of bench executes (Blueprint calls too, when their steps are executable)."""

OBSERVABLE = ("turbidity",)
"""The quantities the camera measures (Monitor quantity)."""

ROOM_TEMPERATURE_C = 20.0
HOT_ABOVE_C = ROOM_TEMPERATURE_C + 10.0  # a temperature that needs the heater (Dissolve, Recrystallize)

_HEATS = ("HeatChill", "HeatChillToTemp", "StartHeatChill", "StopHeatChill")
_STIRS = ("Stir", "StartStir", "StopStir", "Dissolve", "Recrystallize")
_POURS = ("Add", "AddSolid", "Transfer", "Dissolve")
_LOOKS = ("Monitor", "Crystallize", "Recrystallize")
_WATCHES = ("Crystallize", "Recrystallize")  # they end in an observation loop of their own


@dataclass(frozen=True)
class Verdict:
    """Whether this bench can execute ``step``; ``reason`` says why not ("" when it can)."""

    step: S.Step
    reason: str = ""

    @property
    def executable(self) -> bool:
        return not self.reason


def _roles(lab: Lab) -> set[str]:
    return {role for device in lab.devices.values() for role in device.roles}


def _amount_reason(step: S.Step, experiment: Experiment) -> str:
    """Why an addition's quantity cannot become a mass to pour ("" when it can)."""
    amount = getattr(step, "amount", None)
    if getattr(step, "mass", None) is not None or getattr(step, "volume", None) is not None:
        return ""
    if amount is None:
        return ""
    if amount.per_equivalent or amount.kind == "equivalents":
        return f"{step.name}: {amount} needs the amount one equivalent stands for; give a mass, a volume or moles"
    if amount.kind == "amount":
        reagent = experiment.reagents.get(getattr(step, "reagent", None) or getattr(step, "solvent", None) or "")
        if reagent is None or not (reagent.molecular_weight or reagent.concentration):
            name = reagent.name if reagent else "the reagent"
            return (
                f'{step.name}: {amount} of "{name}" cannot be weighed: declare its molecular_weight '
                "(or, for a solution, its concentration) in <Reagents>"
            )
    return ""


def _written_reason(step: S.Step, experiment: Experiment) -> str:
    """Why this bench cannot do the step as written ("" when it can)."""
    name = step.name
    if name in ("Add", "AddSolid"):
        return _amount_reason(step, experiment)
    if name == "Transfer":
        if step.volume == ALL:
            return 'Transfer: volume="all": this bench pours a measured amount; give the volume or the mass to pour'
        if step.volume is None and step.amount is None:
            return "Transfer: give the volume (or amount) to pour"
        if step.amount is not None and step.amount.kind not in ("mass", "volume"):
            return f"Transfer: {step.amount}: this bench pours by volume or mass"
    if (
        name == "Dissolve"
        and step.volume is None
        and (step.amount is None or step.amount.kind not in ("mass", "volume"))
    ):
        return "Dissolve: give the solvent's volume (this bench pours a measured amount)"
    if name == "Crystallize" and (step.ramp_time is not None or step.ramp_temp is not None):
        return "Crystallize: ramp_time/ramp_temp: this bench's hotplate cannot follow a temperature ramp"
    if name == "Monitor" and (step.quantity or "").lower() not in OBSERVABLE:
        return f'Monitor: this bench observes {", ".join(OBSERVABLE)} only, not "{step.quantity}"'
    if isinstance(step, S.Repeat):
        body = [s for s in step.body if s is not step.monitor]
        if any(isinstance(s, (S.Repeat, S.Block, S.BlueprintStep)) or s.name in _WATCHES for s in body):
            return f"{name}: a block of steps (or a step that watches until done) inside a {name} cannot be planned on this bench"
        if step.monitor is not None and step.monitor.name != "Monitor":
            return f'{name}: {step.monitor.name} cannot end it on this bench (use Monitor quantity="turbidity")'
        if step.count is None and step.monitor is None and not step.loop_variables:
            return f"{name}: without a count or a Monitor child it would run for ever"
        if step.loop_variables:
            return f"{name}: loop variables ({', '.join(step.loop_variables)}) are not planned on this bench"
    return ""


def _equipment_reason(step: S.Step, lab: Lab) -> str:
    roles = _roles(lab)
    name = step.name
    wanted = []
    hot = any((getattr(step, a, None) or 0.0) > HOT_ABOVE_C for a in ("temp", "dissolve_temp"))
    if name in _HEATS or (name in ("Dissolve", "Recrystallize") and hot):
        wanted.append(("hotplate", "hotplate (heater)"))
    stirred = (
        name in _STIRS
        or (name in ("HeatChill", "HeatChillToTemp") and step.stir)
        or (name == "Crystallize" and step.stir)
    )
    if stirred:
        wanted.append(("stirrer", "stirrer"))
    pours = name in _POURS or (name == "Recrystallize" and step.solvent)
    if pours and not roles & {"scale", "balance"}:
        return f"{name}: {lab.name} has no scale to pour onto (it pours by weight)"
    for role, what in wanted:
        if role not in roles:
            return f"{name}: {lab.name} has no {what}"
    if name in _LOOKS and lab.camera is None:
        return f"{name}: {lab.name} has no camera"
    return ""


def step_reason(step: S.Step, lab: Lab, experiment: Experiment) -> str:
    """Why this bench cannot execute ``step`` ("" when it can); containers answer for themselves only."""
    if isinstance(step, S.BlueprintStep):
        return ""
    if step.name not in EXECUTABLE:
        needs = step.spec.needs if step.spec is not None else None
        if step.name in ("Async", "Await"):
            return f"{step.name}: this bench runs one step at a time (no steps in the background)"
        if needs:
            return f"{step.name}: {lab.name} has no {needs}"
        return f"{step.name}: chembt has no skill for it (this bench executes {', '.join(EXECUTABLE)})"
    return _written_reason(step, experiment) or _equipment_reason(step, lab)


def executability(experiment: Experiment, lab: Lab) -> list[Verdict]:
    """A verdict for every step, in ``experiment.walk()`` order.

    A container (Repeat, a Blueprint call) that is fine itself but holds a step that is not
    cannot run either; its reason names the first such step's line.
    """
    verdicts: dict[int, Verdict] = {}

    def visit(step: S.Step) -> str:
        own = step_reason(step, lab, experiment)
        inner = [visit(child) for child in step.children]
        if not own:
            bad = next((c for c, why in zip(step.children, inner) if why), None)
            if bad is not None:
                own = f"{step.name}: its step {bad.name} at line {bad.line} cannot run here"
        verdicts[id(step)] = Verdict(step, own)
        return own

    for step in experiment.steps:
        visit(step)
    return [verdicts[id(step)] for step in experiment.walk()]


def not_executable(experiment: Experiment, lab: Lab) -> list[Verdict]:
    """The verdicts of the steps this bench cannot execute whose own fault it is (not a container's echo)."""
    verdicts = executability(experiment, lab)
    return [v for v in verdicts if v.reason and not v.reason.startswith(f"{v.step.name}: its step ")]


def require_executable(experiment: Experiment, lab: Lab) -> None:
    """InputError listing every step ``lab`` cannot execute (at its line), or nothing."""
    problems = not_executable(experiment, lab)
    if problems:
        raise InputError(
            [
                Diagnostic(Location(experiment.path, v.step.line, v.step.col), f"cannot run on {lab.name}: {v.reason}")
                for v in problems
            ]
        )
