"""Goals from XDL: each step of the procedure becomes one or more intermediate goals.

The paper's algorithm 1 plans these in order, updating the scene after each. A goal is a
conjunction of PDDL facts over the chemlab domain plus the step's parameters, which are
handed to the action that achieves the goal (the pour gets its target mass, the stir
its speed and time). A Repeat that a Monitor ends becomes a :class:`LoopGoal`: its body
is planned once and the behaviour tree repeats it until the observation says so.

Step -> goal:

=====================  =========================================  ==========================
XDL step               goal facts                                 parameters (action)
=====================  =========================================  ==========================
AddSolid, Add          (added R V) (handempty)                    target_g, target_ml (pour);
                                                                  by mass, volume or amount
                                                                  (moles x molecular_weight,
                                                                  or / concentration; volumes
                                                                  x density)
Transfer               (added R TO) (handempty), R what FROM      target_g, target_ml (pour
                       holds (its stock, or what was poured in)   FROM into TO)
AddSolid, with a       (weighed S) (handempty), then the pour     key (weigh), before and
balance in the lab     with S back on its balance spot, then      after the pour
                       (weighed S) again
Stir                   (stirred V)                                speed_rpm, duration_s (stir)
StartStir / StopStir   (stirred V)                                continuous / stop (stir)
HeatChillToTemp,       (heated V)                                 temperature_c, active,
StartHeatChill,                                                   stir_speed_rpm (heat)
HeatChill
StopHeatChill          (heated V)                                 off (heat)
Wait                   (waited)                                   duration_s (wait)
Monitor                (observed V)                               quantity, threshold (observe)
Repeat count=N         the body's goals, N times
Repeat + Monitor       LoopGoal(body goals, until: observed)      max_iterations
(or XDL 2.0's Loop)
Dissolve               Add solvent; HeatChillToTemp (stirred)
                       when hot; Stir for its time
Recrystallize          Monitor (the reference look, if heated);
                       Add solvent (if given); HeatChillToTemp
                       dissolve_temp; Repeat(Stir; Monitor)
                       until dissolved; StopHeatChill;
                       HeatChillToTemp crystallize_temp
                       passively; Repeat(Wait; Monitor) until
                       crystals, within its time
Crystallize            (heater off and passive cooling if the
                       vessel was heated); Wait its time;
                       Repeat(Wait; Monitor) until crystals
Blueprint call         the goals of its steps
=====================  =========================================  ==========================

Dissolve, Recrystallize and Crystallize are expanded into the simpler steps above (as
the reference expands them into substeps) at the step's line; their goals are those of
the simpler steps.

A solid is weighed by difference, as a chemist does: its stock S is set on the precision
balance and read, poured from, set back on the same spot and read again; what it lost is
the solute (0.01 g, where the hotplate's scale under the dish resolves 1 g). The three
goals share one :class:`Weighing`; the planner then puts S back where it stood (out of
the way of the water beaker beside it). Where the lab has no balance (or, the planner
finds, no room on it) the pour alone remains and the mass is the pour's own reading.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from chembt.errors import Diagnostic, InputError, Location
from chembt.procedures.weighing import solid_weight_key
from chembt.tamp.pddl import Atom, Not
from chembt.world.capability import HOT_ABOVE_C, step_reason
from chembt.xdl import steps as S

EVENT_PREDICATES = ("added", "stirred", "heated", "observed", "weighed", "waited")
"""Facts that say a step happened; cleared before each goal so that a step can recur."""

FOCUS_PREDICATES = ("active", "pourable", "observable", "puton")
"""Facts that say what one goal may handle (the stock to pour from, the dish to look at);
they keep each goal's optimistic problem small and are replaced for every goal."""

DEFAULT_DENSITY_G_PER_ML = {"water": 0.998}

OBSERVE_THRESHOLD = 0.02  # "the turbidity stopped changing": the paper's 2 % between two looks
OBSERVE_MAX = 30  # looks before an expanded step's observation loop gives up
STIR_PERIOD_S = 60.0  # stirring between two looks while dissolving
WAIT_PERIOD_S = 120.0  # waiting between two looks while crystallising
DISSOLVE_STIR_RPM = 300.0


@dataclass
class Weighing:
    """How one AddSolid's mass is measured: by difference on ``balance``, or (``balance`` None) by the pour's scale."""

    reagent: str  # the XDL reagent poured
    stock: str  # PDDL name of the vessel it is poured from
    balance: str | None  # PDDL name of the balance; None: no weighing by difference
    why: str = ""  # when not by difference: why
    home: Atom | None = None  # the planner's: where the stock stood before it was set on the balance
    left_on_balance: str = ""  # the planner's: why it was not put back there
    standing: tuple = ()  # the planner's: where the other vessels on the balance stood before (their atpose atoms)
    left_off_balance: str = ""  # the planner's: which of those could not be put back, and why

    def summary(self, names: Names) -> dict:
        """What the plan's stats say about it."""
        if self.balance is None:
            return {"by": "pour reading (the scale under the target)", "why": self.why}
        out = {
            "by": "difference on the balance",
            "stock": names.ident(self.stock),
            "balance": names.ident(self.balance),
        }
        if self.left_on_balance:
            out["left_on_balance"] = self.left_on_balance
        if self.left_off_balance:
            out["left_off_balance"] = self.left_off_balance
        return out


@dataclass
class StepGoal:
    step: int  # index of the top-level step it comes from
    description: str
    atoms: list[Atom | Not]  # literals: a clearing goal's Not(atpose ...) too
    action: str  # the PDDL action whose effect achieves the goal
    params: dict = field(default_factory=dict)
    line: int | None = None
    focus: list[Atom] = field(default_factory=list)  # what the goal may handle (see FOCUS_PREDICATES)
    weighing: Weighing | None = None  # an AddSolid's weighing by difference (its weigh goals and its pour)


@dataclass
class LoopGoal:
    step: int
    description: str
    body: list[StepGoal]
    until: StepGoal  # an observation
    max_iterations: int
    line: int | None = None


Goal = StepGoal | LoopGoal


class Names:
    """PDDL names for lab objects and reagents (lower case, letters, digits, ``_``)."""

    def __init__(self):
        self.to_pddl: dict[tuple[str, str], str] = {}
        self.from_pddl: dict[str, str] = {}

    def name(self, kind: str, ident: str) -> str:
        key = (kind, ident)
        if key not in self.to_pddl:
            base = "".join(c if c.isalnum() else "_" for c in ident.lower()).strip("_") or kind
            if not base[0].isalpha():
                base = f"{kind[0]}_{base}"
            if kind == "reagent":
                base = f"r_{base}"
            name, n = base, 1
            while name in self.from_pddl:
                n += 1
                name = f"{base}_{n}"
            self.to_pddl[key] = name
            self.from_pddl[name] = ident
        return self.to_pddl[key]

    def ident(self, name: str) -> str:
        return self.from_pddl.get(name, name)


def goals_from_experiment(experiment, binding, names: Names) -> list[Goal]:
    """The experiment's goals in order; InputError for steps this bench cannot plan."""
    builder = _Builder(experiment, binding, names)
    goals: list[Goal] = []
    for index, step in enumerate(experiment.steps):
        goals.extend(builder.step(step, index))
    if builder.diagnostics:
        raise InputError(builder.diagnostics)
    return goals


class _Builder:
    def __init__(self, experiment, binding, names: Names):
        self.last_solid: tuple[str, float] | None = None  # (reagent, g) of the latest AddSolid
        self.contents: dict[str, list[str]] = {}  # PDDL vessel -> the reagents poured into it, in order
        self.heat_phase: dict[str, str] = {}  # vessel -> "hot" / "cooling", from the heat steps so far
        self.setpoint: dict[str, float] = {}  # vessel -> the latest heating setpoint (°C)
        self.reference_looks: list = []  # the Monitors a Recrystallize adds before heating (held: compared by identity)
        self.experiment = experiment
        self.binding = binding
        self.names = names
        self.diagnostics: list[Diagnostic] = []

    def error(self, step, message: str) -> None:
        self.diagnostics.append(
            Diagnostic(Location(self.experiment.path, step.line, getattr(step, "col", None)), message)
        )

    def vessel(self, step, xdl_id: str | None) -> str | None:
        if xdl_id is None:
            self.error(step, f"{step.name}: no vessel given")
            return None
        lab_id = self.binding.vessels.get(xdl_id, xdl_id)
        if lab_id not in self.binding.lab.vessels:
            self.error(step, f'{step.name}: "{xdl_id}" is not a vessel of lab {self.binding.lab.name}')
            return None
        return self.names.name("vessel", lab_id)

    def step(self, step, index: int) -> list[Goal]:
        if isinstance(step, S.Repeat):
            return self.repeat(step, index)
        if isinstance(step, S.BlueprintStep):
            return [g for child in step.body for g in self.step(child, index)]
        expanded = self.expand(step)
        if expanded is not None:
            return [g for child in expanded for g in self.step(child, index)]
        goal = self.simple(step, index)
        if goal is not None and isinstance(step, S.AddSolid):
            return [*self.weighed(goal)]
        return [goal] if goal is not None else []

    def weighed(self, pour: StepGoal) -> list[StepGoal]:
        """The pour of a solid between two readings of its stock on the balance (see the module's docstring).

        Only for steps of their own: in a loop's body the stock would have to be back on
        the table each round, so there the pour's own reading is the mass.
        """
        reagent = pour.params["reagent"]
        stock = next(a.args[0] for a in pour.focus if a.predicate == "active")
        balances = [did for did, d in self.binding.lab.devices.items() if "balance" in d.roles]
        if not balances:
            pour.weighing = Weighing(reagent, stock, None, f"lab {self.binding.lab.name} has no balance")
            return [pour]
        balance = self.names.name("device", balances[0])
        weighing = pour.weighing = Weighing(reagent, stock, balance)
        lab_stock = self.names.ident(stock)

        def weigh(when: str) -> StepGoal:
            # before: the stock may be carried onto the balance; after: it is read where the pour left it
            focus = [Atom("active", (stock,)), Atom("puton", (stock, balance))] if when == "before" else []
            return StepGoal(
                pour.step,
                f"weigh {lab_stock} on {balances[0]} {when} pouring {reagent}",
                [Atom("weighed", (stock,)), Atom("handempty")],
                "weigh",
                {"key": solid_weight_key(reagent, when)},
                pour.line,
                focus,
                weighing,
            )

        return [weigh("before"), pour, weigh("after")]

    def simple(self, step, index: int) -> StepGoal | None:
        text = step.describe()
        if isinstance(step, (S.Add, S.AddSolid)):
            vessel = self.vessel(step, step.vessel)
            if vessel is None:
                return None
            if step.reagent not in self.binding.reagents:
                self.error(
                    step, f'{step.name}: no container in lab {self.binding.lab.name} holds reagent "{step.reagent}"'
                )
                return None
            params = self.quantity(step, step.reagent)
            if params is None:
                return None
            if isinstance(step, S.AddSolid):
                self.last_solid = (step.reagent, params["target_g"])
            return self.pour(step, index, text, self.binding.reagents[step.reagent], step.reagent, vessel, params)
        if isinstance(step, S.Transfer):
            source, target = self.vessel(step, step.from_vessel), self.vessel(step, step.to_vessel)
            if source is None or target is None:
                return None
            reagent = self.stock_in(self.names.ident(source)) or self.liquid_in(source)
            if reagent is None:
                self.error(
                    step,
                    f"Transfer: nothing known is in {step.from_vessel} to pour (no stock of the lab, nothing poured in before)",
                )
                return None
            params = self.quantity(step, reagent)
            return (
                self.pour(step, index, text, self.names.ident(source), reagent, target, params)
                if params is not None
                else None
            )
        if isinstance(step, S.Stir):
            vessel = self.vessel(step, step.vessel)
            return (
                StepGoal(
                    index,
                    text,
                    [Atom("stirred", (vessel,))],
                    "stir",
                    {"speed_rpm": step.stir_speed, "duration_s": step.time},
                    step.line,
                )
                if vessel is not None
                else None
            )
        if isinstance(step, (S.StartStir, S.StopStir)):
            vessel = self.vessel(step, step.vessel)
            params = (
                {"speed_rpm": step.stir_speed, "continuous": True} if isinstance(step, S.StartStir) else {"stop": True}
            )
            return (
                StepGoal(index, text, [Atom("stirred", (vessel,))], "stir", params, step.line)
                if vessel is not None
                else None
            )
        if isinstance(step, (S.HeatChillToTemp, S.StartHeatChill, S.HeatChill)):
            vessel = self.vessel(step, step.vessel)
            # StartHeatChill sets the heater going and goes on; the others wait for the temperature
            active = bool(getattr(step, "active", True)) and not isinstance(step, S.StartHeatChill)
            params = {"temperature_c": step.temp, "active": active}
            if getattr(step, "stir", False):
                params["stir_speed_rpm"] = getattr(step, "stir_speed", None)
            if isinstance(step, S.HeatChill):
                params["duration_s"] = step.time
            if vessel is not None and step.temp is not None:
                self.follow_heat(vessel, float(step.temp))
            return (
                StepGoal(index, text, [Atom("heated", (vessel,))], "heat", params, step.line)
                if vessel is not None
                else None
            )
        if isinstance(step, S.StopHeatChill):
            vessel = self.vessel(step, step.vessel)
            if vessel in self.heat_phase:
                self.heat_phase[vessel] = "cooling"
            return (
                StepGoal(index, text, [Atom("heated", (vessel,))], "heat", {"off": True}, step.line)
                if vessel is not None
                else None
            )
        if isinstance(step, S.Wait):
            return StepGoal(index, text, [Atom("waited")], "wait", {"duration_s": step.time}, step.line)
        if isinstance(step, S.Monitor):
            vessel = self.vessel(step, step.vessel)
            reason = step_reason(step, self.binding.lab, self.experiment)
            if reason:
                self.error(step, reason)
                return None
            # the chemist's estimate of a solubility (g per 100 g water), only where the experiment gives one
            params = {"threshold": step.threshold, "estimate": getattr(step, "solubility_estimate", None)}
            # the solid before heating: what "dissolved" is judged against
            if any(step is look for look in self.reference_looks):
                params.update(procedure="recrystallisation", phase="heating")
            return (
                StepGoal(
                    index,
                    text,
                    [Atom("observed", (vessel,)), Atom("handempty")],
                    "observe_turbidity",
                    {k: v for k, v in params.items() if v is not None},
                    step.line,
                    [Atom("observable", (vessel,))],
                )
                if vessel is not None
                else None
            )
        self.error(
            step, step_reason(step, self.binding.lab, self.experiment) or f"{step.name} cannot be planned on this bench"
        )
        return None

    def pour(self, step, index: int, text: str, stock_lab_id: str, reagent: str, vessel: str, params: dict) -> StepGoal:
        """Pour ``reagent`` from the lab vessel ``stock_lab_id`` into ``vessel`` (a PDDL name); the pour skill's own parameters only."""
        stock = self.names.name("vessel", stock_lab_id)
        self.contents.setdefault(vessel, []).append(reagent)
        focus = [Atom("active", (stock,)), Atom("pourable", (stock, vessel))]
        atoms: list[Atom | Not] = [Atom("added", (self.names.name("reagent", reagent), vessel)), Atom("handempty")]
        return StepGoal(index, text, atoms, "pour", {"reagent": reagent} | params, step.line, focus)

    def liquid_in(self, vessel: str) -> str | None:
        """What a Transfer from ``vessel`` (a PDDL name) pours: the first liquid poured into it, else the first reagent."""
        poured = self.contents.get(vessel, [])
        liquids = [r for r in poured if not (self.experiment.reagents.get(r) and self.experiment.reagents[r].solid)]
        return (liquids or poured or [None])[0]

    def stock_in(self, lab_vessel: str) -> str | None:
        """The reagent whose stock the lab keeps in ``lab_vessel`` (as the binding names it)."""
        return next((name for name, vessel in self.binding.reagents.items() if vessel == lab_vessel), None)

    def quantity(self, step, reagent: str) -> dict | None:
        """target_g (and target_ml for a volume) of an addition: by mass, by volume x density, or by moles.

        Moles become a volume with the reagent's concentration, else a mass with its molecular weight.
        """
        declared = self.experiment.reagents.get(reagent)
        mass, volume, amount = getattr(step, "mass", None), getattr(step, "volume", None), getattr(step, "amount", None)
        if amount is not None and not amount.per_equivalent and mass is None and volume is None:
            if amount.kind == "mass":
                mass = amount.value
            elif amount.kind == "volume":
                volume = amount.value
            elif amount.kind == "amount" and declared is not None and declared.concentration:
                volume = amount.value / float(declared.concentration)  # mmol / (mol/L) = mL
            elif amount.kind == "amount" and declared is not None and declared.molecular_weight:
                mass = amount.value * float(declared.molecular_weight) / 1000.0
        if isinstance(mass, (int, float)):
            return {"target_g": round(float(mass), 6)}
        if isinstance(volume, (int, float)):
            return {"target_ml": round(float(volume), 6), "target_g": round(float(volume) * self.density(reagent), 6)}
        self.error(
            step,
            step_reason(step, self.binding.lab, self.experiment)
            or f"{step.name}: give a mass or a volume to pour (the robot weighs what it pours)",
        )
        return None

    def expand(self, step) -> list | None:
        """The simpler steps a Dissolve, Recrystallize or Crystallize stands for (None for any other step).

        They keep the step's line, so that what goes wrong is reported where the chemist wrote it.
        """
        at = {"line": step.line, "col": step.col, "section": step.section}
        if isinstance(step, S.Dissolve):
            add = S.Add(vessel=step.vessel, reagent=step.solvent, volume=step.volume, amount=step.amount, **at)
            steps = [add]
            if step.temp is not None and step.temp > HOT_ABOVE_C:
                steps.append(
                    S.HeatChillToTemp(vessel=step.vessel, temp=step.temp, stir=True, stir_speed=step.stir_speed, **at)
                )
            return steps + [S.Stir(vessel=step.vessel, time=step.time, stir_speed=step.stir_speed, **at)]
        if isinstance(step, S.Recrystallize):
            steps = []
            hot = step.dissolve_temp is not None and step.dissolve_temp > HOT_ABOVE_C
            if hot:  # a look at the solid before solvent and heat: the contrast that "dissolved hot" needs
                reference = S.Monitor(vessel=step.vessel, quantity="turbidity", threshold=OBSERVE_THRESHOLD, **at)
                self.reference_looks.append(reference)
                steps.append(reference)
            if step.solvent:
                steps.append(S.Add(vessel=step.vessel, reagent=step.solvent, volume=step.solvent_volume, **at))
            if hot:
                steps.append(
                    S.HeatChillToTemp(
                        vessel=step.vessel, temp=step.dissolve_temp, stir=True, stir_speed=DISSOLVE_STIR_RPM, **at
                    )
                )
            steps.append(
                self.observe_loop(
                    step, S.Stir(vessel=step.vessel, time=STIR_PERIOD_S, stir_speed=DISSOLVE_STIR_RPM, **at)
                )
            )
            return steps + self.cool_and_watch(step, step.crystallize_temp, None, hot, at)
        if isinstance(step, S.Crystallize):
            vessel = self.names.name("vessel", self.binding.vessels.get(step.vessel, step.vessel))
            return self.cool_and_watch(step, step.temp, step.time, vessel in self.heat_phase, at)
        return None

    def cool_and_watch(self, step, temp: float | None, wait_s: float | None, heated: bool, at: dict) -> list:
        """Let a heated vessel cool (heater off, no chiller) to ``temp``, wait, then look until the crystals stop changing.

        Recrystallize's ``time`` bounds the looks (one every WAIT_PERIOD_S).
        """
        steps = []
        if heated:
            steps.append(S.StopHeatChill(vessel=step.vessel, **at))
            if temp is not None:
                steps.append(
                    S.HeatChillToTemp(
                        vessel=step.vessel, temp=temp, active=False, continue_heatchill=False, stir=False, **at
                    )
                )
        if wait_s:
            steps.append(S.Wait(time=wait_s, **at))
        iterations = OBSERVE_MAX
        if isinstance(step, S.Recrystallize) and step.time:
            iterations = max(1, int(step.time // WAIT_PERIOD_S))
        if getattr(step, "stir", False):  # Crystallize stir="true": stirred between the looks
            between = S.Stir(
                vessel=step.vessel, time=WAIT_PERIOD_S, stir_speed=step.stir_speed or DISSOLVE_STIR_RPM, **at
            )
        else:
            between = S.Wait(time=WAIT_PERIOD_S, **at)
        return steps + [self.observe_loop(step, between, iterations)]

    @staticmethod
    def observe_loop(step, body, iterations: int = OBSERVE_MAX):
        at = {"line": step.line, "col": step.col, "section": step.section}
        monitor = S.Monitor(
            vessel=step.vessel, quantity="turbidity", threshold=OBSERVE_THRESHOLD, max_repeats=iterations, **at
        )
        return S.Repeat(body=[body, monitor], **at)

    def follow_heat(self, vessel: str, setpoint_c: float) -> None:
        """A setpoint above the last one heats the vessel; one below it (or the same, once switched off) lets it cool."""
        previous = self.setpoint.get(vessel)
        cooler = previous is not None and (
            setpoint_c < previous or (setpoint_c == previous and self.heat_phase.get(vessel) == "cooling")
        )
        self.heat_phase[vessel] = "cooling" if cooler else "hot"
        self.setpoint[vessel] = setpoint_c

    def link_recrystallisation_loop(self, until: StepGoal) -> bool:
        """Tie "stir/wait until" on a heated vessel to the recrystallisation monitor.

        While the vessel is hot the loop waits for the solute to dissolve; once the heater
        is off (or set lower) it waits for crystals. False when the vessel was never heated.
        """
        observed = until.atoms[0]
        assert isinstance(observed, Atom)  # an observation's goal: observed(vessel)
        vessel = observed.args[0]
        phase = self.heat_phase.get(vessel)
        if phase is None:
            return False
        until.params.setdefault("procedure", "recrystallisation")
        until.params.setdefault("phase", phase)
        until.params.setdefault("until", "dissolved" if phase == "hot" else "crystals")
        return True

    def link_solubility_loop(self, body: list, until: StepGoal) -> None:
        """Tie "add until dissolved" to the solubility procedure the skills run.

        A loop that adds a liquid to the vessel it watches is a solubility search: the
        observation knows the solute (the last solid added to that vessel) and the
        liquid's source to weigh by difference, and sets the next increment, which the
        pour skill takes in place of the XDL's first one (``/procedure/next_increment``).
        """
        adds = [g for g in body if g.action == "pour" and "target_g" in g.params]
        if not adds:
            if not self.link_recrystallisation_loop(until):
                until.params.setdefault("procedure", "none")
            return
        add = adds[0]
        until.params.setdefault("procedure", "solubility")
        until.params.setdefault("water_source", self.binding.reagents.get(add.params["reagent"]))
        if self.last_solid is not None:  # its mass is what the pour measured, not the XDL's figure
            until.params.setdefault("solute", self.last_solid[0])

    def density(self, reagent: str) -> float:
        declared = self.experiment.reagents.get(reagent)
        if declared is not None and declared.density:
            return float(declared.density)
        return DEFAULT_DENSITY_G_PER_ML.get(reagent.lower(), 1.0)

    def repeat(self, step: S.Repeat, index: int) -> list[Goal]:
        monitor = step.monitor
        body_steps = [s for s in step.body if s is not monitor]
        if any(isinstance(s, S.Repeat) for s in body_steps):
            self.error(step, "Repeat: a Repeat inside a Repeat cannot be planned on this bench")
            return []
        if monitor is not None:
            if not isinstance(monitor, S.Monitor):
                self.error(
                    monitor, f'{monitor.name} cannot end a Repeat on this bench (use Monitor quantity="turbidity")'
                )
                return []
            until = self.simple(monitor, index)
            body = [g for s in body_steps for g in self.plain(s, index)]
            if until is None:
                return []
            self.link_solubility_loop(body, until)
            return [LoopGoal(index, step.describe(), body, until, int(step.max_iterations or 20), step.line)]
        if step.count is None:
            self.error(step, "Repeat: give a count, or a Monitor child that says when to stop")
            return []
        goals: list[Goal] = []
        for _ in range(int(step.count)):
            for child in step.body:
                goals.extend(self.plain(child, index))
        return goals

    def plain(self, step, index: int) -> list[StepGoal]:
        """The goals of a step inside a loop: one each, an expanded step's in turn (no loops, no weighing by difference)."""
        expanded = self.expand(step)
        if expanded is None:
            goal = self.simple(step, index)
            return [goal] if goal is not None else []
        if any(isinstance(s, S.Repeat) for s in expanded):
            self.error(step, f"{step.name}: its observation loop cannot run inside a Repeat on this bench")
            return []
        return [g for s in expanded for g in self.plain(s, index)]
