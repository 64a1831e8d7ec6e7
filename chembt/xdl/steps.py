"""A typed class for every XDL step: its attributes, their kinds, defaults and units.

Each class is a dataclass whose fields are the step's XDL attributes, declared with
:func:`attr` (the kind of value, the default, whether it is mandatory, older spellings).
Values are normalised when parsed: volumes in mL, masses in g, temperatures in °C, times
in s, pressures in mbar, stirring speeds in rpm. ``None`` means "not given, no default".
The parser (:mod:`chembt.xdl.parser`) refuses a tag that is not in :data:`STEP_TYPES` and
an attribute that is not a field of its class, as the reference implementation does.

The standard steps follow the reference implementation (the Cronin group's xdl and
ChemputerXDL step libraries, with the attributes the published files use). Extension
steps used by valid public files are here too, each saying where it comes from:
ChemputerOptimizer's StartMonitoring / StopMonitoring / FinalAnalysis, xdl's MockMeasure,
ORGANA's RunCV.

How chembt's experiments say "add water until the solute dissolves"::

    <Repeat>
      <Add vessel="dish" reagent="water" volume="4 mL"/>        first increment
      <Stir vessel="dish" time="60 s" stir_speed="300 rpm"/>
      <Monitor vessel="dish" quantity="turbidity" threshold="2 %" max_repeats="30"/>
    </Repeat>

A Repeat without ``repeats`` runs its children until its Monitor child says done (the
reference's semantics). chembt's Monitor adds ``threshold``: done when the relative change
of the quantity between two successive observations falls below it (the paper's
criterion), and ``max_repeats``: the most iterations before giving up.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, Iterator

from chembt.xdl.values import (
    AMOUNT,
    BOOL,
    FRACTION,
    INT,
    NUMBER,
    REAGENT,
    STIR_MODE,
    TEXT,
    VESSEL,
    VOLUME_OR_ALL,
    Amount,
    format_value,
)

VOLUME, MASS, TEMP, TIME, PRESSURE, SPEED = "volume", "mass", "temperature", "time", "pressure", "speed"


def attr(
    kind: str, default: Any = None, *, required: bool = False, aliases: tuple[str, ...] = (), choices: tuple[str, ...] = ()
) -> Any:
    """Declare a step attribute: its kind (see :mod:`chembt.xdl.values`), default, mandatory-ness.

    ``aliases`` are older spellings the reference also reads (``filter_vessel`` for
    ``vessel`` in Filter, ``rotavap_name`` in Evaporate); ``choices`` the only values a
    text attribute may take (the reference's enumerated prop limits).
    """
    metadata = {"kind": kind, "required": required, "aliases": aliases, "choices": choices}
    return field(default=default, metadata=metadata)


# The reference's enumerated prop limits.
ADD_PURPOSES = ("neutralize", "precipitate", "dissolve", "basify", "acidify", "dilute")
HEATCHILL_PURPOSES = ("control-exotherm", "reaction", "unstable-reagent")
STIR_PURPOSES = ("dissolve",)
SEPARATION_PURPOSES = ("extract", "wash")
PHASES = ("top", "bottom")
COLORS = ("red", "green", "blue", "white", "UV365", "UV395")


@dataclass(kw_only=True)
class Step:
    """One step of a procedure. ``name`` is its XDL tag; ``line`` where it starts in the file."""

    name: ClassVar[str] = "Step"
    origin: ClassVar[str] = "XDL"  # the step library that defines it
    line: int | None = field(default=None, compare=False)
    col: int | None = field(default=None, compare=False)  # "column" is RunColumn's attribute
    comment: str | None = attr(TEXT)
    section: str | None = field(default=None, compare=False)  # Prep, Reaction, Workup, Purification

    @classmethod
    def attributes(cls) -> dict[str, dataclasses.Field]:
        """The step's XDL attributes (``comment`` included), by name."""
        return {f.name: f for f in dataclasses.fields(cls) if "kind" in f.metadata}

    @classmethod
    def spellings(cls) -> dict[str, str]:
        """Every accepted attribute spelling -> the field it sets."""
        names = {}
        for name, f in cls.attributes().items():
            names[name] = name
            for alias in f.metadata["aliases"]:
                names[alias] = name
        return names

    def values(self) -> dict[str, Any]:
        """The attributes that hold a value, in declaration order."""
        return {name: getattr(self, name) for name in self.attributes() if getattr(self, name) is not None}

    def vessels(self) -> dict[str, str]:
        """Attribute -> Hardware id, for every vessel this step touches."""
        return {n: getattr(self, n) for n, f in self.attributes().items() if f.metadata["kind"] == VESSEL and getattr(self, n)}

    def reagents(self) -> dict[str, str]:
        """Attribute -> reagent name, for every reagent this step uses."""
        return {n: getattr(self, n) for n, f in self.attributes().items() if f.metadata["kind"] == REAGENT and getattr(self, n)}

    @property
    def children(self) -> list["Step"]:
        return []

    def walk(self) -> Iterator["Step"]:
        """This step, then every step nested in it, depth first."""
        yield self
        for child in self.children:
            yield from child.walk()

    def describe(self) -> str:
        """One line: the tag and every attribute with a value, normalised (``Add vessel=dish volume=10 mL``)."""
        fields = self.attributes()
        parts = [self.name]
        for name, value in self.values().items():
            if name == "comment" or (value is False and fields[name].default is False):
                continue  # a False that is the default says nothing
            parts.append(f"{name}={format_value(value, fields[name].metadata['kind'])}")
        return " ".join(parts)


# -- liquid and solid handling --------------------------------------------------------


@dataclass(kw_only=True)
class Add(Step):
    """Add a liquid (``volume``) or a solid (``mass``) reagent to a vessel.

    ``amount`` is the newer form (mass, volume, moles or equivalents); a plain mass or
    volume given as ``amount`` is moved to ``mass`` or ``volume``, so that consumers read
    one field; ``amount`` keeps only moles, equivalents and per-equivalent amounts.
    """

    name: ClassVar[str] = "Add"
    vessel: str | None = attr(VESSEL, required=True)
    reagent: str | None = attr(REAGENT, required=True)
    volume: float | None = attr(VOLUME)
    mass: float | None = attr(MASS)
    amount: Amount | None = attr(AMOUNT)
    dropwise: bool = attr(BOOL, False)
    speed: float | None = attr(NUMBER)  # mL/min
    time: float | None = attr(TIME)
    stir: bool = attr(BOOL, False)
    stir_speed: float | None = attr(SPEED)
    viscous: bool = attr(BOOL, False)
    purpose: str | None = attr(TEXT, choices=ADD_PURPOSES)
    port: str | None = attr(TEXT)
    through: str | None = attr(TEXT)
    move_speed: float | None = attr(NUMBER)
    aspiration_speed: float | None = attr(NUMBER)
    dispense_speed: float | None = attr(NUMBER)
    anticlogging: bool = attr(BOOL, False)


@dataclass(kw_only=True)
class AddSolid(Step):
    """Add a weighed solid to a vessel: in chembt, poured from its container onto a scale."""

    name: ClassVar[str] = "AddSolid"
    vessel: str | None = attr(VESSEL, required=True)
    reagent: str | None = attr(REAGENT, required=True)
    mass: float | None = attr(MASS)
    amount: Amount | None = attr(AMOUNT)
    portions: int | None = attr(INT)
    time: float | None = attr(TIME)
    stir: bool = attr(BOOL, False)
    stir_speed: float | None = attr(SPEED)
    purpose: str | None = attr(TEXT, choices=ADD_PURPOSES)


@dataclass(kw_only=True)
class Transfer(Step):
    """Move liquid (``volume``, or "all") from one vessel to another."""

    name: ClassVar[str] = "Transfer"
    from_vessel: str | None = attr(VESSEL, required=True)
    to_vessel: str | None = attr(VESSEL, required=True)
    volume: Any = attr(VOLUME_OR_ALL)  # mL, or the string "all"
    amount: Amount | None = attr(AMOUNT)
    time: float | None = attr(TIME)
    viscous: bool = attr(BOOL, False)
    solid: bool = attr(BOOL, False)
    rinsing_solvent: str | None = attr(REAGENT)
    rinsing_volume: float | None = attr(VOLUME)
    rinsing_repeats: int | None = attr(INT)
    rinse_withdrawal_excess: float | None = attr(NUMBER)
    from_port: str | None = attr(TEXT)
    to_port: str | None = attr(TEXT)
    through: str | None = attr(TEXT)
    aspiration_speed: float | None = attr(NUMBER)
    dispense_speed: float | None = attr(NUMBER)


@dataclass(kw_only=True)
class Separate(Step):
    """Liquid-liquid separation (wash or extract) in a separation vessel."""

    name: ClassVar[str] = "Separate"
    purpose: str | None = attr(TEXT, required=True, choices=SEPARATION_PURPOSES)
    product_phase: str | None = attr(TEXT, choices=PHASES)
    product_bottom: bool | None = attr(BOOL)  # older files
    from_vessel: str | None = attr(VESSEL, required=True)
    separation_vessel: str | None = attr(VESSEL, required=True)
    to_vessel: str | None = attr(VESSEL, required=True)
    waste_phase_to_vessel: str | None = attr(VESSEL)
    solvent: str | None = attr(REAGENT)
    solvent_volume: float | None = attr(VOLUME)
    through: str | None = attr(TEXT)
    repeats: int = attr(INT, 1, aliases=("n_separations",))
    stir_time: float | None = attr(TIME)
    stir_speed: float | None = attr(SPEED)
    settling_time: float | None = attr(TIME)
    from_port: str | None = attr(TEXT)
    to_port: str | None = attr(TEXT)


# -- stirring, heating and chilling ---------------------------------------------------


@dataclass(kw_only=True)
class StartStir(Step):
    """Start stirring a vessel and leave it stirring."""

    name: ClassVar[str] = "StartStir"
    vessel: str | None = attr(VESSEL, required=True)
    stir_speed: float = attr(SPEED, 250.0)
    purpose: str | None = attr(TEXT, choices=STIR_PURPOSES)


@dataclass(kw_only=True)
class Stir(Step):
    """Stir a vessel for a time (default speed 250 rpm, as ChemputerXDL)."""

    name: ClassVar[str] = "Stir"
    vessel: str | None = attr(VESSEL, required=True)
    time: float | None = attr(TIME, required=True)
    stir_speed: float = attr(SPEED, 250.0)
    continue_stirring: bool = attr(BOOL, False)
    purpose: str | None = attr(TEXT, choices=STIR_PURPOSES)


@dataclass(kw_only=True)
class StopStir(Step):
    """Stop stirring a vessel."""

    name: ClassVar[str] = "StopStir"
    vessel: str | None = attr(VESSEL, required=True)


@dataclass(kw_only=True)
class HeatChill(Step):
    """Hold a vessel at a temperature for a time, stirring (250 rpm) unless told not to."""

    name: ClassVar[str] = "HeatChill"
    vessel: str | None = attr(VESSEL, required=True)
    temp: float | None = attr(TEMP, required=True)
    time: float | None = attr(TIME, required=True)
    stir: bool = attr(BOOL, True)
    stir_speed: float | None = attr(SPEED, 250.0)
    purpose: str | None = attr(TEXT, choices=HEATCHILL_PURPOSES)


@dataclass(kw_only=True)
class HeatChillToTemp(Step):
    """Bring a vessel to a temperature: actively, or (``active=false``) by letting it cool or warm."""

    name: ClassVar[str] = "HeatChillToTemp"
    vessel: str | None = attr(VESSEL, required=True)
    temp: float | None = attr(TEMP, required=True)
    active: bool = attr(BOOL, True)
    continue_heatchill: bool = attr(BOOL, True)
    stir: bool = attr(BOOL, True)
    stir_speed: float | None = attr(SPEED, 250.0)
    purpose: str | None = attr(TEXT, choices=HEATCHILL_PURPOSES)


@dataclass(kw_only=True)
class StartHeatChill(Step):
    """Set a vessel's heater or chiller to a temperature and go on."""

    name: ClassVar[str] = "StartHeatChill"
    vessel: str | None = attr(VESSEL, required=True)
    temp: float | None = attr(TEMP, required=True)
    purpose: str | None = attr(TEXT, choices=HEATCHILL_PURPOSES)


@dataclass(kw_only=True)
class StopHeatChill(Step):
    """Switch a vessel's heater or chiller off."""

    name: ClassVar[str] = "StopHeatChill"
    vessel: str | None = attr(VESSEL, required=True)


@dataclass(kw_only=True)
class HeatChillReturnToRT(Step):
    """Let a vessel return to room temperature."""

    name: ClassVar[str] = "HeatChillReturnToRT"
    vessel: str | None = attr(VESSEL, required=True)
    stir: bool = attr(BOOL, True)
    stir_speed: float | None = attr(SPEED, 250.0)


@dataclass(kw_only=True)
class Wait(Step):
    """Do nothing for a time."""

    name: ClassVar[str] = "Wait"
    time: float | None = attr(TIME, required=True)


# -- dissolving and crystallising -----------------------------------------------------


@dataclass(kw_only=True)
class Dissolve(Step):
    """Dissolve a vessel's contents in a solvent (defaults: 20 min at 25 °C, 400 rpm)."""

    name: ClassVar[str] = "Dissolve"
    vessel: str | None = attr(VESSEL, required=True)
    solvent: str | None = attr(REAGENT, required=True)
    volume: float | None = attr(VOLUME)
    amount: Amount | None = attr(AMOUNT)
    temp: float = attr(TEMP, 25.0)
    time: float = attr(TIME, 1200.0)
    stir_speed: float = attr(SPEED, 400.0)
    port: str | None = attr(TEXT)


@dataclass(kw_only=True)
class Crystallize(Step):
    """Crystallise by cooling a vessel to a temperature, optionally ramping."""

    name: ClassVar[str] = "Crystallize"
    vessel: str | None = attr(VESSEL, required=True)
    temp: float = attr(TEMP, 25.0)
    time: float | None = attr(TIME)
    ramp_time: float | None = attr(TIME)
    ramp_temp: float | None = attr(TEMP)
    stir: bool = attr(BOOL, False)
    stir_speed: float | None = attr(SPEED)


@dataclass(kw_only=True)
class Recrystallize(Step):
    """Dissolve hot in a solvent, then crystallise cold (defaults: 2 h, crystallise at 25 °C)."""

    name: ClassVar[str] = "Recrystallize"
    vessel: str | None = attr(VESSEL, required=True)
    solvent: str | None = attr(REAGENT)
    solvent_volume: float | None = attr(VOLUME)
    time: float = attr(TIME, 7200.0)
    dissolve_temp: float | None = attr(TEMP)
    crystallize_temp: float = attr(TEMP, 25.0)


@dataclass(kw_only=True)
class Precipitate(Step):
    """Precipitate a product by adding a reagent and/or chilling."""

    name: ClassVar[str] = "Precipitate"
    vessel: str | None = attr(VESSEL, required=True)
    reagent: str | None = attr(REAGENT)
    volume: float | None = attr(VOLUME)
    amount: Amount | None = attr(AMOUNT)
    temp: float | None = attr(TEMP)
    time: float | None = attr(TIME)
    stir_speed: float | None = attr(SPEED)
    add_time: float | None = attr(TIME)


# -- filtration, washing, drying ------------------------------------------------------


@dataclass(kw_only=True)
class Filter(Step):
    """Filter a vessel's contents."""

    name: ClassVar[str] = "Filter"
    vessel: str | None = attr(VESSEL, required=True, aliases=("filter_vessel",))
    filtrate_vessel: str | None = attr(VESSEL)
    stir: bool = attr(BOOL, True)
    stir_speed: float | None = attr(SPEED)
    temp: float | None = attr(TEMP)
    continue_heatchill: bool = attr(BOOL, False)
    volume: float | None = attr(VOLUME)
    time: float | None = attr(TIME)


@dataclass(kw_only=True)
class FilterThrough(Step):
    """Pass a vessel's contents through a solid (celite, silica) into another vessel."""

    name: ClassVar[str] = "FilterThrough"
    from_vessel: str | None = attr(VESSEL, required=True)
    to_vessel: str | None = attr(VESSEL, required=True)
    through: str | None = attr(TEXT, required=True)
    eluting_solvent: str | None = attr(REAGENT)
    eluting_volume: float | None = attr(VOLUME)
    eluting_repeats: int | None = attr(INT)
    residence_time: float | None = attr(TIME)


@dataclass(kw_only=True)
class WashSolid(Step):
    """Wash a filtered solid with a solvent."""

    name: ClassVar[str] = "WashSolid"
    vessel: str | None = attr(VESSEL, required=True)
    solvent: str | None = attr(REAGENT, required=True)
    volume: float | None = attr(VOLUME, required=True)
    temp: float | None = attr(TEMP)
    vacuum_time: float | None = attr(TIME)
    stir: Any = attr(STIR_MODE, True)
    stir_time: float | None = attr(TIME)
    stir_speed: float | None = attr(SPEED)
    time: float | None = attr(TIME)
    repeats: int = attr(INT, 1)
    filtrate_vessel: str | None = attr(VESSEL)


@dataclass(kw_only=True)
class Dry(Step):
    """Dry a solid under vacuum and/or heat."""

    name: ClassVar[str] = "Dry"
    vessel: str | None = attr(VESSEL, required=True)
    time: float | None = attr(TIME)
    pressure: float | None = attr(PRESSURE)
    temp: float | None = attr(TEMP)
    continue_heatchill: bool = attr(BOOL, False)


@dataclass(kw_only=True)
class Evaporate(Step):
    """Remove solvent (rotary evaporator)."""

    name: ClassVar[str] = "Evaporate"
    vessel: str | None = attr(VESSEL, required=True, aliases=("rotavap_name",))
    pressure: float | None = attr(PRESSURE)
    temp: float | None = attr(TEMP)
    time: float | None = attr(TIME)
    stir_speed: float | None = attr(SPEED)
    mode: str | None = attr(TEXT)


@dataclass(kw_only=True)
class CleanVessel(Step):
    """Clean a vessel with a solvent."""

    name: ClassVar[str] = "CleanVessel"
    vessel: str | None = attr(VESSEL, required=True)
    solvent: str | None = attr(REAGENT)
    volume: float | None = attr(VOLUME)
    temp: float | None = attr(TEMP)
    repeats: int = attr(INT, 1)
    stir_time: float | None = attr(TIME)


# -- atmosphere -----------------------------------------------------------------------


@dataclass(kw_only=True)
class EvacuateAndRefill(Step):
    """Evacuate a vessel and refill it with a gas, several times."""

    name: ClassVar[str] = "EvacuateAndRefill"
    vessel: str | None = attr(VESSEL, required=True)
    gas: str | None = attr(TEXT)
    repeats: int = attr(INT, 3)


@dataclass(kw_only=True)
class Purge(Step):
    """Bubble a gas through a vessel's contents for a time."""

    name: ClassVar[str] = "Purge"
    vessel: str | None = attr(VESSEL, required=True)
    gas: str | None = attr(TEXT)
    time: float | None = attr(TIME)
    pressure: float | None = attr(PRESSURE)
    flow_rate: float | None = attr(NUMBER)


@dataclass(kw_only=True)
class StartPurge(Step):
    """Start purging a vessel with a gas."""

    name: ClassVar[str] = "StartPurge"
    vessel: str | None = attr(VESSEL, required=True)
    gas: str | None = attr(TEXT)
    pressure: float | None = attr(PRESSURE)
    flow_rate: float | None = attr(NUMBER)


@dataclass(kw_only=True)
class StopPurge(Step):
    """Stop purging a vessel."""

    name: ClassVar[str] = "StopPurge"
    vessel: str | None = attr(VESSEL, required=True)


# -- other unit operations ------------------------------------------------------------


@dataclass(kw_only=True)
class Irradiate(Step):
    """Irradiate a vessel with light of a wavelength or colour."""

    name: ClassVar[str] = "Irradiate"
    vessel: str | None = attr(VESSEL, required=True)
    time: float | None = attr(TIME, required=True)
    wavelength: str | None = attr(TEXT)
    color: str | None = attr(TEXT, choices=COLORS)
    temp: float | None = attr(TEMP)
    stir: bool = attr(BOOL, False)
    stir_speed: float | None = attr(SPEED)


@dataclass(kw_only=True)
class RunColumn(Step):
    """Run a chromatography column from one vessel into another."""

    name: ClassVar[str] = "RunColumn"
    from_vessel: str | None = attr(VESSEL, required=True)
    to_vessel: str | None = attr(VESSEL, required=True)
    column: str | None = attr(TEXT)
    eluting_solvent: str | None = attr(REAGENT)


@dataclass(kw_only=True)
class ResetHandling(Step):
    """Flush the liquid-handling lines with a solvent."""

    name: ClassVar[str] = "ResetHandling"
    solvent: str | None = attr(REAGENT)
    volume: float | None = attr(VOLUME)
    repeats: int = attr(INT, 1)


@dataclass(kw_only=True)
class AdjustPH(Step):
    """Add a reagent in increments until the pH reaches a target."""

    name: ClassVar[str] = "AdjustPH"
    vessel: str | None = attr(VESSEL, required=True)
    reagent: str | None = attr(REAGENT, required=True)
    pH: float | None = attr(NUMBER, required=True)
    volume_increment: float | None = attr(VOLUME)
    stir_time: float | None = attr(TIME)
    stir_speed: float | None = attr(SPEED)


@dataclass(kw_only=True)
class Sonicate(Step):
    """Sonicate a vessel (published files write it bare: ``<Sonicate />``)."""

    name: ClassVar[str] = "Sonicate"
    vessel: str | None = attr(VESSEL)
    time: float | None = attr(TIME)
    temp: float | None = attr(TEMP)
    power: float | None = attr(NUMBER)


@dataclass(kw_only=True)
class Distill(Step):
    """Distil a vessel's contents (published files write it bare: ``<Distill />``)."""

    name: ClassVar[str] = "Distill"
    vessel: str | None = attr(VESSEL)
    distillate_vessel: str | None = attr(VESSEL)
    temp: float | None = attr(TEMP)
    pressure: float | None = attr(PRESSURE)
    time: float | None = attr(TIME)


@dataclass(kw_only=True)
class Centrifugate(Step):
    """Centrifuge a vessel."""

    name: ClassVar[str] = "Centrifugate"
    vessel: str | None = attr(VESSEL, required=True)
    rotation_speed: float | None = attr(SPEED)
    time: float | None = attr(TIME)
    temp: float | None = attr(TEMP)


@dataclass(kw_only=True)
class Decant(Step):
    """Pour off a liquid above a solid."""

    name: ClassVar[str] = "Decant"
    from_vessel: str | None = attr(VESSEL, required=True)
    to_vessel: str | None = attr(VESSEL, required=True)
    volume: Any = attr(VOLUME_OR_ALL)
    settling_time: float | None = attr(TIME)


@dataclass(kw_only=True)
class Sublimate(Step):
    """Sublime a solid under heat and vacuum."""

    name: ClassVar[str] = "Sublimate"
    vessel: str | None = attr(VESSEL, required=True)
    temp: float | None = attr(TEMP)
    pressure: float | None = attr(PRESSURE)
    time: float | None = attr(TIME)


@dataclass(kw_only=True)
class Hydrogenate(Step):
    """Hydrogenate a vessel's contents."""

    name: ClassVar[str] = "Hydrogenate"
    vessel: str | None = attr(VESSEL, required=True)
    temp: float | None = attr(TEMP)
    time: float | None = attr(TIME)
    pressure: float | None = attr(PRESSURE)


@dataclass(kw_only=True)
class Microwave(Step):
    """Heat a vessel in a microwave reactor."""

    name: ClassVar[str] = "Microwave"
    vessel: str | None = attr(VESSEL, required=True)
    power: float | None = attr(NUMBER)
    time: float | None = attr(TIME)
    temp: float | None = attr(TEMP)
    pressure: float | None = attr(PRESSURE)


@dataclass(kw_only=True)
class Confirm(Step):
    """Ask the operator to confirm something before going on."""

    name: ClassVar[str] = "Confirm"
    msg: str | None = attr(TEXT)


# -- control flow ---------------------------------------------------------------------


@dataclass(kw_only=True)
class Monitor(Step):
    """Observe a quantity of a vessel; inside a Repeat, it decides when the Repeat ends.

    Done when the reading is below ``min`` or above ``max`` (the reference's semantics),
    or, with ``threshold``, when its relative change between two successive observations
    is below ``threshold`` (the paper's "turbidity stopped changing"). ``max_repeats``
    bounds the enclosing Repeat. ``target`` is the reference's name for ``vessel``.
    """

    name: ClassVar[str] = "Monitor"
    vessel: str | None = attr(VESSEL, aliases=("target",))
    quantity: str | None = attr(TEXT, required=True)
    min: float | None = attr(NUMBER)
    max: float | None = attr(NUMBER)
    threshold: float | None = attr(FRACTION)
    max_repeats: int | None = attr(INT)


@dataclass(kw_only=True)
class Repeat(Step):
    """Repeat ``children``: ``count`` times, once per loop-variable match, or until ``monitor`` is done.

    ``loop_variables`` maps a variable (``a_solvent``) to the properties its matches must
    have (``[("role", "solvent")]``) and ``matches`` to the reagent or vessel ids that fit.
    """

    name: ClassVar[str] = "Repeat"
    count: int | None = attr(INT, aliases=("repeats",))
    loop_variables: dict[str, list[tuple[str, str]]] = field(default_factory=dict)
    matches: dict[str, list[str]] = field(default_factory=dict)
    body: list[Step] = field(default_factory=list)

    @property
    def children(self) -> list[Step]:
        return self.body

    @property
    def monitor(self) -> Monitor | None:
        """The Monitor child that ends this Repeat, if any."""
        return next((s for s in self.body if isinstance(s, (Monitor, MockMeasure))), None)

    @property
    def max_iterations(self) -> int | None:
        """The most times the body runs: the count, or the Monitor's max_repeats."""
        if self.count is not None:
            return self.count
        monitor = self.monitor
        return getattr(monitor, "max_repeats", None) or getattr(monitor, "target_repeats", None)

    def describe(self) -> str:
        if self.count is not None:
            head = f"Repeat {self.count} times"
        elif self.loop_variables:
            spec = "; ".join(
                f"{var} in {', '.join(self.matches.get(var, [])) or '(no match)'}" for var in self.loop_variables
            )
            head = f"Repeat for {spec}"
        elif self.monitor is not None:
            head = f"Repeat until {self.monitor.describe()}"
        else:
            head = "Repeat"
        return f"{head}: {len(self.body)} steps"


@dataclass(kw_only=True)
class Async(Step):
    """Run ``children`` in the background; an Await with the same ``pid`` waits for them."""

    name: ClassVar[str] = "Async"
    pid: str | None = attr(TEXT)
    on_finish: str | None = attr(TEXT)
    body: list[Step] = field(default_factory=list)

    @property
    def children(self) -> list[Step]:
        return self.body

    def describe(self) -> str:
        return f"Async pid={format_value(self.pid, TEXT)}: {len(self.body)} steps"


@dataclass(kw_only=True)
class Await(Step):
    """Wait until the Async block with this ``pid`` has finished."""

    name: ClassVar[str] = "Await"
    pid: str | None = attr(TEXT, required=True)


@dataclass(kw_only=True)
class BlueprintStep(Step):
    """A Blueprint used as a step: its procedure with the caller's vessels, reagents and values.

    ``blueprint`` is the Blueprint's id (also ``name``); ``bindings`` the attributes of the
    call as written; ``body`` the Blueprint's steps with every id and parameter resolved.
    """

    name: str = "Blueprint"  # an instance field here: each Blueprint is its own tag
    blueprint: str = ""
    bindings: dict[str, str] = field(default_factory=dict)
    body: list[Step] = field(default_factory=list)

    @property
    def children(self) -> list[Step]:
        return self.body

    def describe(self) -> str:
        args = " ".join(f"{k}={format_value(v, TEXT)}" for k, v in self.bindings.items())
        return f"{self.name} {args}: {len(self.body)} steps".replace("  ", " ")


# -- extension steps used by valid public files ---------------------------------------


@dataclass(kw_only=True)
class StartMonitoring(Step):
    """Start background analysis (ChemputerOptimizer)."""

    name: ClassVar[str] = "StartMonitoring"
    origin: ClassVar[str] = "ChemputerOptimizer"
    pid: str | None = attr(TEXT)
    method: str | None = attr(TEXT, required=True)
    vessel: str | None = attr(VESSEL)
    analysis_delay: float | None = attr(NUMBER)


@dataclass(kw_only=True)
class StopMonitoring(Step):
    """Stop the background analysis started with the same pid (ChemputerOptimizer)."""

    name: ClassVar[str] = "StopMonitoring"
    origin: ClassVar[str] = "ChemputerOptimizer"
    pid: str | None = attr(TEXT)


@dataclass(kw_only=True)
class FinalAnalysis(Step):
    """Analyse the product at the end of a run (ChemputerOptimizer)."""

    name: ClassVar[str] = "FinalAnalysis"
    origin: ClassVar[str] = "ChemputerOptimizer"
    method: str | None = attr(TEXT, required=True)
    vessel: str | None = attr(VESSEL)
    sample_volume: float | None = attr(VOLUME)
    dilution_vessel: str | None = attr(VESSEL)
    dilution_volume: float | None = attr(VOLUME)
    instrument: str | None = attr(TEXT)
    cleaning_solvent: str | None = attr(REAGENT)
    reference_step: str | None = attr(TEXT)


@dataclass(kw_only=True)
class MockMeasure(Step):
    """A stand-in measurement that says done after ``target_repeats`` iterations (xdl's tests)."""

    name: ClassVar[str] = "MockMeasure"
    origin: ClassVar[str] = "xdl (tests)"
    target_repeats: int | None = attr(INT)
    quantity: str | None = attr(TEXT)


@dataclass(kw_only=True)
class RunCV(Step):
    """Run a cyclic voltammogram (ORGANA's electrochemistry step library)."""

    name: ClassVar[str] = "RunCV"
    origin: ClassVar[str] = "ORGANA"
    vessel: str | None = attr(VESSEL)


STEP_TYPES: dict[str, type[Step]] = {
    cls.name: cls
    for cls in (
        Add, AddSolid, Transfer, Separate, StartStir, Stir, StopStir, HeatChill, HeatChillToTemp,
        StartHeatChill, StopHeatChill, HeatChillReturnToRT, Wait, Repeat, Monitor, Dissolve,
        Crystallize, Recrystallize, Precipitate, Filter, FilterThrough, WashSolid, Dry, Evaporate,
        CleanVessel, EvacuateAndRefill, Purge, StartPurge, StopPurge, Irradiate, RunColumn,
        ResetHandling, AdjustPH, Sonicate, Distill, Centrifugate, Decant, Sublimate, Hydrogenate,
        Microwave, Confirm, Async, Await,
        StartMonitoring, StopMonitoring, FinalAnalysis, MockMeasure, RunCV,
    )
}  # fmt: skip
"""XDL tag -> step class: every step chembt reads."""

CONTAINER_STEPS = ("Repeat", "Async")
"""Steps whose XML children are steps."""
