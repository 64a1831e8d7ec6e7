"""Pouring controllers: from scale readings and the vessel's tilt to a wrist angular velocity.

Two controllers share one interface, so the pour skill and the evaluation can swap them:

* :class:`ShapingPourController`, the paper's: a PD signal on the scale error, convolved
  with a shaping function s(t). Each burst k starts at t_k with the amplitude a_k of the
  PD signal sampled then, and the wrist follows ``omega(t) = sum_k a_k s(t - t_k)``: a
  smooth forward lobe that tilts the vessel a little past the lip, a short backward lobe
  that stops the flow, then stillness while the late reading catches up. That is what a
  chemist does with a scale that answers seconds late: pour a little, wait, look, pour a
  little more. The PD acts on the *predicted* error: what the scale shows plus what has
  left the vessel and not yet been read (estimated from the tilt through
  :class:`~chembt.control.geometry.TiltVolumeModel`, calibrated online from the readings
  by an angle offset). The stop rule uses the same prediction: stop pouring when the
  reading plus what is still in flight reaches the target, then wait for the reading
  to settle and top up only when it says so.
  A dose of a few digits on a coarse, late scale (the solubility's last water steps on the
  IKA's 1 g scale) cannot tell the flow law before it is poured: its first visible gram
  is already a good part of it, and a meniscus that breaks lets go at grams a second. It
  is probed: short bursts with no hold, each a little past the lip, each read only once
  the scale has settled, no further past the lip than the probe that showed unless more
  is wanted than it poured, and aimed at what is left if the truth stood half a digit
  above the reading. It stops short rather than over (a solubility search adds water).
  A large dose of a liquid on a late scale (35 digits or more on the IKA) is poured as a
  stream instead of burst after waited-out burst (each round cost the delay and the
  settling, 5-7 s: 50 g took 31-37 s): the first burst holds its peak until its flow has
  shown six digits on the scale, its rise tells the lip, the delay and the flow gain, and
  the tilt ramps on from there at a steady sweep, read as it goes (a Smith predictor),
  until the prediction is a digit short; the settled reading and the top-ups finish it.
  A powder leaves in avalanches, not as a stream: for ``law="granular"`` the shaping
  controller runs :class:`~chembt.control.granular.GranularPourController` (shaken bursts:
  a shaken powder trickles with the tilt).
* :class:`PDPourController`, the paper's baseline: angular velocity proportional to the
  error on the raw (late) reading, and back upright once the reading reaches the target.
  It overshoots by whatever flows during the scale's delay.

Both are pure: they are fed the clock, the latest reading and the measured tilt, and
return a :class:`PourCommand`; they never sleep and never see the simulator's truth.
Angles are the vessel's tilt from upright (rad); the skill maps the tilt rate onto the
wrist joint.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, replace

from chembt.control.geometry import TiltVolumeModel
from chembt.control.predictor import FlowPredictor

CONTROLLERS = ("shaping", "pd")
RISE_DIGITS = 1.5  # a cycle of bursts has shown once the reading is this many digits above where it stood ...
RISE_G = 0.03  # ... and this much (a balance's noise dithers its last digits)
DELAY_FITS = 2  # the delay is measured from the first cycles' rises (later ones add little) ...
DELAY_FIT_DIGITS = 3.0  # ... of at least this many digits
RISE_POINTS = 12  # readings of the rises a fit of the flow law takes in
GAIN_DIGITS = 4.0  # ... those this many digits up (a reading of a digit or two says little of a rate)
DONE_FRACTION = 0.01  # a pour is done within this share of its target below it ...
DONE_DIGITS = 0.3  # ... or this many of the scale's digits, whichever is more (and at most the tolerance)
LATE_ROUND_S = 3.0  # a scale whose delay and settling take this long makes every extra round costly


@dataclass(frozen=True)
class PourCommand:
    """What the controller wants now: tilt rate (rad/s, + pours more), whether to shake, whether it is done."""

    tilt_rate: float
    done: bool
    phase: str
    predicted_g: float  # what the controller believes has been poured
    reading_g: float  # the latest reading, relative to the pour's start
    shake: bool = False  # shake the vessel (a powder then trickles with the tilt instead of avalanching)


@dataclass(frozen=True)
class ScaleProfile:
    """What the controller knows of the scale before it pours: how late (a prior), how coarse.

    The delay is a prior only: the device's datasheet value, or the bench's own calibration
    (``calibrated``: measured once per bench and stored per device in the layout). The
    controllers measure it again from the scale's response during the pour
    (:class:`ScaleDelay`) and use what they measured.
    """

    delay_s: float = 3.0  # a change of mass shows (mostly) about this long after it happened
    resolution_g: float = 1.0
    settle_s: float = 1.4  # extra wait after the flow stops, until the scale's filter has settled
    delay_max_s: float = 6.0  # the longest delay believed possible: a burst that showed nothing is judged after it
    delay_min_s: float = 1.0  # the shortest: what is read before it is the tare
    calibrated: bool = False  # delay_s was measured on this bench: start from it

    @classmethod
    def for_device(cls, kind: str, calibration: dict | None = None) -> ScaleProfile:
        """The IKA's built-in scale ("ika") or the precision balance ("balance"), from their datasheets.

        IKA RET control-visc (facts.md): resolves 1 g and answers about 3 s late (the paper);
        a unit's filter setting or firmware may make that anywhere up to twice as long.
        Sartorius Entris: 0.01 g, settles in about a second (its datasheet's measuring time;
        not checked here), so a fraction of a second late. ``calibration`` (the layout's
        ``calibration: {delay: 2.7 s}`` of the device) replaces the datasheet's delay.
        """
        if kind == "ika":
            profile = cls(delay_s=3.0, resolution_g=1.0, settle_s=1.4, delay_max_s=6.0, delay_min_s=1.0)
        elif kind == "balance":
            profile = cls(delay_s=0.4, resolution_g=0.01, settle_s=0.8, delay_max_s=1.5, delay_min_s=0.05)
        else:
            raise ValueError(f"unknown scale kind {kind!r} (expected ika or balance)")
        delay = (calibration or {}).get("delay_s")
        if delay is not None:
            if not (math.isfinite(delay) and 0.0 <= delay <= 60.0):
                raise ValueError(f"scale calibration: delay {delay!r} s is not a delay (0-60 s)")
            profile = replace(
                profile, delay_s=float(delay), delay_max_s=max(profile.delay_max_s, 1.5 * float(delay)), calibrated=True
            )
        return profile


class ScaleDelay:
    """The scale's delay as the pour measures it: from the prior until the readings tell.

    Nothing poured can show before a burst starts, so a burst that starts at ``t0`` and first
    shows at ``s1`` bounds the delay by ``s1 - t0``; once the flow has stopped, the readings
    stop rising that long after it. So a burst has shown all it poured by its end plus that
    bound (the bound, not the prior, is what a delay never seen before needs), or by its end
    plus the least bound an earlier burst's rise gave (``delay_max_s`` before any rise) when it showed nothing.
    After a settled burst the controller
    measures the delay itself (:meth:`measured`); from then on it is known.
    """

    def __init__(self, profile: ScaleProfile):
        self.value = profile.delay_s
        self.known = profile.calibrated
        self.max_s = profile.delay_max_s
        self.min_s = profile.delay_min_s
        self.bound_s = profile.delay_max_s  # the least upper bound the rises seen so far give
        self.estimates: list[float] = []

    def shown_by(self, start: float, end: float, rise_stamp: float | None) -> float:
        """The time by which a burst from ``start`` to ``end`` that first showed at ``rise_stamp`` has shown all."""
        if self.known:
            return end + self.value
        if rise_stamp is not None:
            return end + min(max(rise_stamp - start, 0.0), self.max_s)
        return end + self.bound_s  # no later than the least bound an earlier rise gave (at first the longest delay)

    def rose(self, start: float, rise_stamp: float) -> None:
        """A burst from ``start`` first showed at ``rise_stamp``: the delay is at most the difference."""
        self.bound_s = min(self.bound_s, max(rise_stamp - start, self.min_s))

    def bounded(self) -> None:
        """Take the tightest bound the rises gave as the delay (a controller without a flow law to fit)."""
        if self.bound_s < self.max_s:
            self.value = self.bound_s
            self.known = True

    def measured(self, delay_s: float) -> None:
        """A delay the readings told (the mean of those measured so far is used)."""
        self.estimates.append(min(max(delay_s, self.min_s), self.bound_s))
        self.value = sum(self.estimates) / len(self.estimates)
        self.known = True


@dataclass(frozen=True)
class ShapingParams:
    """Tuning of the shaping controller (documented defaults, tuned in simulation)."""

    kp: float = 0.85  # fraction of the predicted error a burst aims to pour
    kd: float = 0.2  # s: damping on the reading's rate of change (g/s)
    kp_first: float = 0.6  # before any flow was seen the lip and the flow gain are guesses
    kp_first_large: float = 0.85  # ... a large target's first burst may aim higher (the static cap still bounds it)
    lobe_s: float = 0.4  # forward lobe of s(t)
    hold_s: float = 0.6  # at the peak, for the big bursts only
    max_hold_s: float = 4.0  # a burst that must pour much holds its peak up to this long
    first_hold_s: float = (
        3.0  # ... and before any flow was seen, for a large target (the static cap bounds what it can pour)
    )
    hold_above_fraction: float = 0.3  # a burst that pours more than this fraction of the target holds ...
    small_digits: float = 6.0  # ... unless fewer scale digits than this are left and the flow gain is untold: then
    # it never holds and probes (a meniscus lets go at grams a second once it breaks, where the law said a trickle:
    # held, 1 g poured 2-3 g; with 3 digits the limit, 3-5 g asked poured 3.9-5.4 g; 10 digits would probe a 10 g
    # pour for 70 s where held bursts take 30 s)
    back_s: float = 0.15  # backward lobe of s(t)
    back_off_rad: float = 0.05  # the backward lobe returns this far below the lip: the flow stops
    back_fraction: float = 1.0  # ... plus this fraction of how far past the lip the burst went
    approach_margin_rad: float = 0.08  # approach fast to this far before the modelled lip
    lip_offset_rad: float = 0.0  # a priori correction of the modelled lip
    max_rate: float = 1.5  # rad/s: the wrist's limit (a conservative servo limit)
    max_accel: float = 8.0  # rad/s^2, for the approach
    max_tilt: float = 2.3  # rad
    max_step_rad: float = 0.3  # the largest advance past the lip of one burst
    static_cap: float = 1.5  # once calibrated: the peak never passes where a still vessel pours this many wants ...
    first_static_cap: float = 1.15  # ... this many while one burst only has told the law (its exponent is a guess)
    lip_uncertainty_rad: float = 0.04  # how much earlier than modelled the lip may be (fill +-3 %, spout depth)
    probe_step_rad: float = 0.03  # before any flow was seen: the largest advance past the previous peak
    small_probe_step_rad: float = (
        0.015  # ... for a burst of a few digits (past a meniscus' break a few mrad pour grams)
    )
    min_step_rad: float = 0.002
    min_burst_g: float = 0.05
    tolerance_g: float = 0.3  # done when the settled reading is within this of the target
    average_s: float = 0.6  # average the settled readings this long (a 1 g scale dithers with its noise)
    pipeline_fraction: float = 0.6  # burst again without waiting while the predicted error is above this fraction
    early_fit_digits: float = 3.0  # the first flow shows on the late scale this many digits up: fit the lip to it ...
    early_fraction: float = 0.3  # ... while the predicted error is above this fraction of the target
    early_wait_s: float = 0.5  # ... once the scale's delay and this much of its filter have passed since the burst
    early_min_digits: float = 20.0  # (only for targets of at least this many digits and ``early_min_g``:
    early_min_g: float = 20.0  # a small one is poured in careful probes)
    kp_early: float = 0.9  # ... and pour this fraction of the predicted error at once, without waiting for it to settle
    stream_min_digits: float = 35.0  # a target of this many digits, on a late scale, is poured as a stream:
    stream_first_hold_s: float = 9.0  # its first burst holds its peak up to this long (its flow shows while it
    # pours: the longest delay and the filter) ...
    stream_fit_digits: float = 6.0  # ... until the reading has risen this many digits; its rise tells the law and
    # the delay, and the pour goes on in a stream without going back for the scale to settle
    stream_rate_g_s: float = 9.0  # the stream's tilt sweeps this much out per second (by the vessel's geometry) ...
    stream_span: float = 1.0  # ... or slower: what is left over this many delays (plus the least rate), so that
    stream_min_rate_g_s: float = 2.0  # the readings show the stream before it stops
    stream_refit_s: float = 1.0  # the lip is refitted to the latest reading this often while it streams
    stream_short_digits: float = 1.0  # the stream stops when the prediction is this many digits short of the target
    stream_hold_s: float = 10.0  # ... or after this long (a settled reading and top-ups take it from there)
    stall_digits: float = 2.0  # a top-up that moved the settled reading less than this many digits stalled ...
    stall_growth: float = 0.5  # ... and the next one aims this much more per stall (surface tension holds small ones)
    max_bursts: int = 40
    max_time_s: float = 120.0


@dataclass(frozen=True)
class PDParams:
    """Tuning of the PD baseline."""

    kp: float = 0.004  # (rad/s) per g of error
    kd: float = 0.0  # (rad/s) per (g/s)
    max_rate: float = 0.6
    max_tilt: float = 2.3
    return_rate: float = 1.5


class PourController(abc.ABC):
    """Common state: target, tare, last reading, the return to upright."""

    name: str = ""

    def __init__(self, target_g: float, scale: ScaleProfile):
        if not (target_g > 0 and math.isfinite(target_g)):
            raise ValueError(f"pour target must be a positive mass, got {target_g!r}")
        self.target_g = float(target_g)
        self.scale = scale
        self.tare_g: float | None = None
        self.reading_g = 0.0
        self.reading_stamp = -math.inf
        self.raw_readings: list[tuple[float, float]] = []
        self._tare_samples: list[float] = []
        self._tare_until: float | None = None
        self.prev_reading: tuple[float, float] | None = None  # (stamp, value) of the one before
        self.phase = "start"
        self.start_time: float | None = None
        self.finish_time: float | None = None
        self.delay = ScaleDelay(scale)
        # a cycle: the bursts from one settled reading to the next; when it began and first showed
        self._cycle_start: float | None = None
        self._cycle_rise: float | None = None
        self._level_g = 0.0  # the highest reading before the cycle: a rise is RISE_DIGITS above it

    def observe(self, value: float | None, stamp: float | None) -> bool:
        """Feed a scale reading (absolute). True when it is a new one.

        The tare is the mean of the readings of the scale's shortest delay: nothing poured can
        show on a late scale before then, and averaging beats the scale's last digit.
        """
        if value is None or stamp is None or not math.isfinite(value):
            return False
        if stamp <= self.reading_stamp:
            return False
        if self._tare_until is None:
            self._tare_until = stamp + self.scale.delay_min_s * 0.8
        if stamp <= self._tare_until:
            self._tare_samples.append(float(value))
            self.tare_g = sum(self._tare_samples) / len(self._tare_samples)
        if math.isfinite(self.reading_stamp):
            self.prev_reading = (self.reading_stamp, self.reading_g)
        self.raw_readings.append((float(stamp), float(value)))
        self.reading_g = float(value) - self.tare_g
        self.reading_stamp = float(stamp)
        if self._cycle_start is None:
            self._level_g = max(self._level_g, self.reading_g)
        elif (
            self._cycle_rise is None
            and stamp > self._cycle_start
            and self.reading_g >= self._level_g + RISE_DIGITS * self.scale.resolution_g + RISE_G
        ):
            self._cycle_rise = float(stamp)
            self.delay.rose(self._cycle_start, self._cycle_rise)
        return True

    def _begin_cycle(self, t: float) -> None:
        """A burst starts: the first after a settled reading starts a cycle (its rise bounds the delay)."""
        if self._cycle_start is None:
            self._cycle_start, self._cycle_rise = t, None

    def _end_cycle(self, settled_g: float) -> None:
        """The cycle's bursts have all shown: the next rise is measured from this level."""
        self._cycle_start, self._cycle_rise = None, None
        self._level_g = max(settled_g, self.reading_g)

    def _shown_by(self, end: float) -> float:
        """When what was poured up to ``end`` has all reached the (late) reading."""
        start = end if self._cycle_start is None else self._cycle_start
        return self.delay.shown_by(start, end, self._cycle_rise)

    def readings_since_tare(self) -> list[tuple[float, float]]:
        return [(s, v - self.tare_g) for s, v in self.raw_readings]

    def _begin_step(self, t: float, reading_value: float | None, reading_stamp: float | None) -> None:
        """What every controller's step starts with: take the reading, start the pour's clock."""
        self.observe(reading_value, reading_stamp)
        if self.start_time is None:
            self.start_time = t

    def reading_rate(self) -> float:
        """g/s between the last two readings (0 when unknown)."""
        if self.prev_reading is None:
            return 0.0
        t0, v0 = self.prev_reading
        dt = self.reading_stamp - t0
        return 0.0 if dt <= 1e-6 else (self.reading_g - v0) / dt

    def _returning(self, tilt: float, rate: float) -> PourCommand:
        self.phase = "return"
        if tilt <= 0.01:
            self.phase = "done"
            return self._command(0.0, tilt, done=True)
        return self._command(-min(rate, max(tilt * 4.0, 0.05)), tilt)

    def _command(self, rate: float, tilt: float, done: bool = False, shake: bool = False) -> PourCommand:
        return PourCommand(rate, done, self.phase, self.predicted_g(tilt), self.reading_g, shake)

    def predicted_g(self, tilt: float) -> float:
        return self.reading_g

    @abc.abstractmethod
    def update(self, t: float, reading_value: float | None, reading_stamp: float | None, tilt: float) -> PourCommand:
        """One control step at run time ``t`` with the latest reading and the measured tilt."""


class PDPourController(PourController):
    """The baseline: tilt rate proportional to the error on the late reading."""

    name = "pd"

    def __init__(
        self, target_g: float, scale: ScaleProfile, params: PDParams | None = None, approach_tilt: float = 0.0
    ):
        super().__init__(target_g, scale)
        self.params = params or PDParams()
        self.approach_tilt = (
            approach_tilt  # tilt to reach fast first (just before the lip), as the shaping controller does
        )

    def update(self, t, reading_value, reading_stamp, tilt):
        p = self.params
        self._begin_step(t, reading_value, reading_stamp)
        if self.phase in ("return", "done"):
            return self._returning(tilt, p.return_rate)
        error = self.target_g - self.reading_g
        if error <= 0.0:
            return self._returning(tilt, p.return_rate)
        if self.phase in ("start", "approach") and tilt < self.approach_tilt - 1e-3:
            self.phase = "approach"
            return self._command(min(p.return_rate, max(4.0 * (self.approach_tilt - tilt), 0.05)), tilt)
        self.phase = "pour"
        rate = p.kp * error - p.kd * self.reading_rate()
        rate = min(max(rate, 0.0), p.max_rate)
        if tilt >= p.max_tilt:  # the vessel is as far over as it goes: nothing more to gain
            return self._returning(tilt, p.return_rate)
        return self._command(rate, tilt)


@dataclass
class _Burst:
    start: float
    amplitude: float  # forward tilt of the lobe (rad)
    back: float  # backward tilt (rad)
    lobe_s: float
    hold_s: float
    back_s: float
    from_tilt: float
    fitted: bool = False
    excursion: float = 0.0  # the peak past the geometric lip for what had poured when it started (no fitted offset)
    stream: bool = False  # a stream: its tilt ramps on until the readings (through the predictor) say stop

    @property
    def end(self) -> float:
        return self.start + self.lobe_s + self.hold_s + self.back_s

    def velocity(self, t: float) -> float:
        """omega(t) = a s(t - t_k): the burst's share of the convolution."""
        tau = t - self.start
        if tau < self.lobe_s + self.hold_s:
            return self.amplitude * shaping_function(tau, self.lobe_s, 0.0, 0.0)
        tau -= self.lobe_s + self.hold_s
        return -self.back * shaping_function(tau, self.back_s, 0.0, 0.0)

    def tilt_at(self, tau: float) -> float:
        """The tilt the burst leads to ``tau`` after its start (the integral of ``velocity``)."""
        if tau <= 0.0:
            return self.from_tilt
        if tau < self.lobe_s:
            return self.from_tilt + self.amplitude * _lobe_integral(tau / self.lobe_s)
        peak = self.from_tilt + self.amplitude
        tau -= self.lobe_s + self.hold_s
        if tau <= 0.0:
            return peak
        if tau < self.back_s:
            return peak - self.back * _lobe_integral(tau / self.back_s)
        return peak - self.back


def _lobe_integral(x: float) -> float:
    """Integral of the unit raised-cosine lobe from 0 to x (in lobe durations)."""
    return x - math.sin(2.0 * math.pi * x) / (2.0 * math.pi)


def shaping_function(tau: float, lobe_s: float, back_s: float, back_ratio: float) -> float:
    """s(tau): the unit burst the wrist follows, per radian of forward amplitude.

    A raised-cosine forward lobe of unit area over ``lobe_s``, then a backward lobe of area
    ``-back_ratio`` over ``back_s``, then zero: smooth (no steps in the wrist's
    acceleration) and short, so each burst pours a little and stops the flow itself.
    """
    if tau < 0.0:
        return 0.0
    if tau < lobe_s:
        return (1.0 - math.cos(2.0 * math.pi * tau / lobe_s)) / lobe_s
    tau -= lobe_s
    if tau < back_s:
        return -back_ratio * (1.0 - math.cos(2.0 * math.pi * tau / back_s)) / back_s
    return 0.0


class ShapingPourController(PourController):
    """The paper's controller: shaped bursts whose amplitudes come from a PD on the predicted error.

    The burst amplitude a_k is the PD signal turned into an angle: the forward integration
    of the flow law over the burst's own shape says how far past the lip the wrist must
    go to pour ``kp e + kd de/dt``, with e the error on the *predicted* mass (reading plus
    in flight, :class:`~chembt.control.predictor.FlowPredictor`).
    """

    name = "shaping"

    def __init__(
        self,
        target_g: float,
        scale: ScaleProfile,
        model: TiltVolumeModel,
        params: ShapingParams | None = None,
        law: str = "liquid",
    ):
        super().__init__(target_g, scale)
        self.params = params or ShapingParams()
        self.model = model
        self.predictor = FlowPredictor(model, law, self.delay.value, scale.resolution_g)
        self.predictor.offset_rad = self.params.lip_offset_rad
        self.bursts: list[_Burst] = []
        self.top_ups = 0
        self.stalls = 0  # top-ups in a row that poured nothing
        self.calibrated = False  # flow has been seen and the law fitted to it
        self.peak_tilt = 0.0
        self.observations: list[tuple[float, float]] = []
        self._told: list[tuple[float, float]] = []  # the observations the law was fitted to
        self._told_bursts = 0  # how many bursts had been made by the last of them
        # the last probes that showed: their excursion, their dose and how many bursts had been made by then
        self._seen: tuple[float, float, int] | None = None
        self._top_up_g = 0.0  # the top-up a re-approach (from upright) is for, and the reading's rate then
        self._top_up_rate = 0.0
        self._upright = False  # it went back upright while the scale settled ...
        self._upright_from = 0.0  # ... from this tilt (a top-up comes back there: it bursts from where it would have)
        self._stream_fit_at = -math.inf  # when the lip was last refitted to a stream's latest reading
        self._stream_rate: float | None = None  # g/s the stream's tilt sweeps out (chosen as it starts)

    def predicted_g(self, tilt: float) -> float:
        return self.predictor.estimate_g()

    def observe(self, value, stamp):
        new = super().observe(value, stamp)
        if new:
            self.predictor.anchor(self.reading_g, stamp)
        return new

    def _settled_since(self) -> float:
        last = self.bursts[-1] if self.bursts else None
        return -math.inf if last is None else self._shown_by(last.end) + self.scale.settle_s

    def _tells(self, observation: tuple[float, float]) -> bool:
        """Whether a settled reading says anything the law should be fitted to.

        Once flow has been seen, in a small dose's probes, a top-up of less than a digit, as the law predicted it,
        need not move a coarse scale's reading at all (3.86 g and 4.37 g both read 4). A reading that did not move
        then tells nothing: refitted to it, the law took the top-up for one that poured nothing and made the next
        one larger (a 5 g dose came out 5.6 g). It tells once the law's doses since the last telling reading add up
        to a digit.
        """
        when, grams = observation
        if not self.calibrated or not self._told or not self._small(self.target_g - grams):
            return True  # (a large pour refits to every settled reading: its top-ups are told by their size)
        since, told_g = self._told[-1]
        digit = self.scale.resolution_g
        if abs(grams - told_g) >= 0.5 * digit:
            return True
        return self.predictor.poured_between(since, when) >= digit

    def _measure_delay(self, settled_g: float) -> None:
        """After a settled cycle: the delay that lays the fitted law over the readings so far.

        Only a rise of a few digits tells it: over a rise of a digit or two every delay fits about as well, and
        the fit took 1.0 s for a scale 2.6 s late (then each reading was taken as settled before the burst had
        shown: a 5 g dose came out 5.7 g). Until then a burst has shown all by its end plus its own rise's bound.
        """
        if len(self.delay.estimates) >= DELAY_FITS or self._cycle_rise is None:
            return
        if settled_g - self._level_g < DELAY_FIT_DIGITS * self.scale.resolution_g:
            return
        hi = min(self.delay.bound_s, self.delay.max_s)
        self.delay.measured(self.predictor.fit_delay(self.readings_since_tare(), self.delay.min_s, hi))
        self.predictor.delay_s = self.delay.value

    def _early_fit(self) -> None:
        """Fit the lip to a reading taken while the first burst still shows: at the delay, or its bound."""
        delay = self.delay.value if self.delay.known else self.delay.bound_s
        self.predictor.delay_s = delay
        self.predictor.fit([(self.reading_stamp - delay, self.reading_g)])
        if not self.delay.known:
            # the rise so far tells the delay better than its bound: fit it, then the lip again at it
            delay = self.predictor.fit_delay(self.readings_since_tare(), self.delay.min_s, delay)
        # the rise's readings, each showing what had poured ``delay`` before it, tell the flow gain too
        self.predictor.fit(self._rise_observations(delay, [(self.reading_stamp - delay, self.reading_g)]))
        self.predictor.anchor(self.reading_g, self.reading_stamp)

    def _rise_observations(self, delay: float, settled: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """``settled`` observations, with the readings of the rises between them, each at its stamp less ``delay``.

        A reading while the scale still moves is what had poured a delay earlier (its filter
        adds a lag the fitted delay takes in); at most RISE_POINTS of them, spread evenly, and
        none within a digit of the settled levels (their last digit says little of a rate).
        """
        latest = settled[-1][0]
        levels = [g for _, g in settled]
        rising = [
            (s - delay, g)
            for s, g in self.readings_since_tare()
            if s - delay < latest - 0.2
            and g >= GAIN_DIGITS * self.scale.resolution_g
            and all(abs(g - level) > self.scale.resolution_g for level in levels)
        ]
        step = max(1, len(rising) // RISE_POINTS)
        return sorted(rising[::step] + list(settled))

    def settled_reading(self, t: float) -> float | None:
        """The mean of the readings since the scale settled after the last burst (None: not yet)."""
        since = self._settled_since()
        values = [v - self.tare_g for s, v in self.raw_readings if s >= since]
        if not values or (t - since) < self.params.average_s:
            return None
        return sum(values) / len(values)

    def _costly_rounds(self) -> bool:
        """A large target on a late scale: there every round of burst and settled reading costs the delay and the
        settling (5-7 s on the IKA), so it goes upright while the last reading settles and comes back for a top-up
        only if that reading asks for one. On the balance (a round of about a second) and for a few grams (the
        solubility's water steps) nothing changes."""
        return self._large() and self.scale.delay_s + self.scale.settle_s >= LATE_ROUND_S

    def _small(self, left_g: float) -> bool:
        """A dose of a few digits with the flow gain untold: it is probed (no hold, a little past the last peak at a
        time, each probe read once the scale has settled), aiming short."""
        return left_g < self.params.small_digits * self.scale.resolution_g and not self._gain_told()

    def _gain_told(self) -> bool:
        """The flow gain is told by two settled readings the law was fitted to, above a small dose and apart, or by
        one of twice that (the law is fitted to its rise's readings too). A reading of a few digits says little of
        how fast the grams came, and one reading told twice says nothing new; but the last grams of a large pour
        probed as a small dose came out 2 g over (50 g, seed 1: a no-hold probe planned on the fitted law)."""
        digit = self.scale.resolution_g
        small = max(GAIN_DIGITS, self.params.small_digits) * digit
        told = [g for _, g in self._told if g >= small]
        return bool(told) and (max(told) >= 2.0 * small or (len(told) >= 2 and max(told) - min(told) >= digit))

    def _large(self) -> bool:
        """A target large enough for a bold first burst and a main burst before the scale settles."""
        p = self.params
        return self.target_g >= max(p.early_min_digits * self.scale.resolution_g, p.early_min_g)

    def _plan_burst(self, t: float, tilt: float, want_g: float) -> _Burst:
        """The smallest shaped burst the flow law says pours ``want_g``."""
        p = self.params
        lip = self.predictor.lip_tilt()
        # the lip for what has poured, without the fitted offset: a fit moves the offset, not where the liquid is
        geometric = self.model.tilt_for_poured(self.predictor.estimate_g())

        def make(amplitude: float, hold: float | None = None) -> _Burst:
            if hold is None:
                hold = p.hold_s if want_g > p.hold_above_fraction * self.target_g and not small else 0.0
            return self._shaped(t, tilt, amplitude, hold, lip, geometric)

        pours = self._pours

        # what is still to pour, not the want (a stall grows the want; a meniscus is no smaller for it)
        left = self.target_g - self.predictor.estimate_g()
        small = self._small(left)
        if small:
            # a settled reading on a coarse scale is its digit +- half a digit: aim at what is left if the truth
            # stood half a digit above it (short of the target rather than over it; the next top-up finds out)
            want_g = max(min(want_g, left - 0.5 * self.scale.resolution_g), p.min_burst_g)
        lo = max(lip - tilt, 0.0)
        hi = max(p.max_tilt - tilt, lo)
        if small and self._seen is not None:
            # a few digits once a probe has shown: no further past the lip than the probe that showed, unless
            # more is wanted than it poured (the lip moves on with what has poured: past the last peak, that
            # probe's 2.2 g became 2.7 g) or probes to there have shown nothing since
            excursion, dose, count = self._seen
            quiet = len(self.bursts) - count  # probes since the one that showed
            steps = max(quiet - 1, 0) + (1 if want_g > dose else 0)
            hi = min(hi, geometric + excursion + steps * p.small_probe_step_rad - tilt)
        elif small:  # a few digits: to the modelled lip first, then ``probe`` past the last peak at a time
            probe = p.small_probe_step_rad
            hi = min(hi, max(self.peak_tilt, lip - probe) + probe - tilt)
        elif not self.calibrated:
            # the lip is a guess until flow has been seen: even if it is as early as the fill and
            # the spout allow, a still vessel at the peak must not pour more than the want
            # (what is left, not a want a stall grew)
            early = self.model.tilt_for_poured(min(want_g, left)) - self.predictor.offset_rad - p.lip_uncertainty_rad
            hi = min(hi, max(early - tilt, max(self.peak_tilt - tilt, lo) + p.probe_step_rad))
        else:
            # a wrong flow gain must not pour much in one burst: a still vessel at the peak
            # would not pour more than ``static_cap`` wants
            cap = p.static_cap if len(self.observations) >= 2 else p.first_static_cap
            static = self.model.tilt_for_poured(self.predictor.estimate_g() + cap * want_g) - self.predictor.offset_rad
            hi = min(hi, max(static - tilt, max(self.peak_tilt - tilt, lo) + p.probe_step_rad))
        if pours(make(hi)) < want_g:
            if small:
                return make(hi)  # to the cap and straight back; the next top-up goes further if it poured nothing
            # the largest allowed tilt is not enough in one short burst: hold it longer
            large = self._large()
            long_ = p.max_hold_s if self.calibrated else (p.first_hold_s if large else p.hold_s)
            if self._streams() and not self.calibrated and pours(make(hi, long_)) >= self._stream_fit_g():
                # a first burst whose flow will show on a late scale holds on until it does (it then streams on)
                long_ = p.stream_first_hold_s
            short = 0.0
            if pours(make(hi, long_)) < want_g:
                return make(hi, long_)
            for _ in range(10):
                mid = 0.5 * (short + long_)
                if pours(make(hi, mid)) < want_g:
                    short = mid
                else:
                    long_ = mid
            return make(hi, long_)
        for _ in range(14):
            mid = 0.5 * (lo + hi)
            if pours(make(mid)) < want_g:
                lo = mid
            else:
                hi = mid
        return make(max(lo, p.min_step_rad))

    def _shaped(self, t: float, tilt: float, amplitude: float, hold: float, lip: float, geometric: float) -> _Burst:
        """A shaped burst from ``tilt`` at ``t``: forward by ``amplitude``, held, back below the ``lip``."""
        p = self.params
        amplitude = min(amplitude, p.max_tilt - tilt)
        lobe = max(p.lobe_s, 2.0 * amplitude / p.max_rate)  # the raised cosine peaks at 2 a / T
        peak = tilt + amplitude
        back = min(max(peak - lip, 0.0) * p.back_fraction + p.back_off_rad, peak)
        back_s = max(p.back_s, 2.0 * back / p.max_rate)
        return _Burst(t, amplitude, back, lobe, hold, back_s, tilt, excursion=peak - geometric)

    def _pours(self, burst: _Burst) -> float:
        """What the law says ``burst`` pours, and drains after it."""
        dt = 0.02
        n = (burst.end - burst.start) / dt
        return self.predictor.simulate([burst.tilt_at(i * dt) for i in range(int(n) + 1)], dt)

    def _new_burst(
        self, t: float, tilt: float, error_g: float, calibrated: bool, rate_g_s: float | None = None
    ) -> PourCommand:
        """A burst for ``error_g`` (PD on the reading's rate, or on ``rate_g_s``: the rate when it was asked for)."""
        p = self.params
        large = self._large()
        gain = p.kp if calibrated else (p.kp_first_large if large else p.kp_first)
        rate = self.reading_rate() if rate_g_s is None else rate_g_s
        want = max(gain * error_g - p.kd * rate, p.min_burst_g)
        burst = self._plan_burst(t, tilt, want)
        self._begin_cycle(t)
        self.bursts.append(burst)
        self.phase = "burst"
        return self._command(burst.velocity(t), tilt)

    def update(self, t, reading_value, reading_stamp, tilt):
        p = self.params
        self._begin_step(t, reading_value, reading_stamp)
        self.predictor.record(t, tilt)
        self.peak_tilt = (
            max(self.peak_tilt, tilt) if self.phase not in ("start", "approach", "reapproach") else self.peak_tilt
        )
        if self.phase in ("return", "done"):
            return self._returning(tilt, p.max_rate)
        if len(self.bursts) >= p.max_bursts or t - self.start_time > p.max_time_s:
            return self._returning(tilt, p.max_rate)

        if self.phase in ("start", "approach", "reapproach"):
            self.phase = "reapproach" if self.phase == "reapproach" else "approach"
            rate = self._approach_rate(tilt, self._upright_from if self.phase == "reapproach" else None)
            if rate is not None:
                return self._command(rate, tilt)
            if self.phase == "reapproach":  # back at the lip for the top-up the settled reading asked for
                return self._new_burst(t, tilt, self._top_up_g, self.calibrated, self._top_up_rate)
            return self._new_burst(t, tilt, self.target_g, calibrated=False)

        last = self.bursts[-1]
        if t < last.end and self._stream_fit_due(t, last):
            return self._stream_on(t, tilt, last)
        if t < last.end and last.stream:
            return self._streaming(t, tilt, last)
        if t < last.end:
            self.phase = "burst"
            return self._command(last.velocity(t), tilt)

        error = self.target_g - self.predictor.estimate_g()
        if (
            self.calibrated
            and len(self.observations) >= 2
            and error > p.pipeline_fraction * self.target_g
            and not self._small(error)
        ):
            # (only once flow has been seen: blind bursts after a stall would pass a meniscus' break unseen; and
            # not for a few digits, where the error is the last reading's dither and each probe must be read)
            return self._new_burst(t, tilt, error, self.calibrated)
        if (
            not self.observations
            and len(self.bursts) == 1
            and error > p.early_fraction * self.target_g
            and self._large()
            and self.reading_g >= p.early_fit_digits * self.scale.resolution_g
            and self._cycle_rise is not None
            # (not sooner: on a rise only partly shown a late lip and a short delay fit alike, and the burst
            # after the fit overshoots on a scale 5 s late)
            and t >= self._shown_by(last.end) + p.early_wait_s
        ):
            # the first burst's flow has (mostly) shown, late, before the scale has settled: what it shows
            # had poured ``delay`` ago; fit the lip to that (the gain keeps its prior) and pour on
            self._early_fit()
            self.calibrated = True
            want = p.kp_early * error
            burst = self._plan_burst(t, tilt, want)
            self.bursts.append(burst)
            self.phase = "burst"
            return self._command(burst.velocity(t), tilt)
        measured = self.settled_reading(t)
        if measured is None:
            self.phase = "wait"
            tolerance = done_tolerance(p.tolerance_g, self.target_g, self.scale)
            if self._costly_rounds() and error <= tolerance and tilt > 0.01:
                # the prediction says done: go upright while the late scale confirms (a top-up comes back)
                if not self._upright:
                    self._upright, self._upright_from = True, tilt
                return self._command(-min(p.max_rate, max(tilt * 4.0, 0.05)), tilt)
            return self._command(0.0, tilt)
        if last.fitted is False:
            last.fitted = True
            self.observations.append((last.end + self.scale.settle_s, measured))
            if self._tells(self.observations[-1]):
                dose = measured - (self._told[-1][1] if self._told else 0.0)
                if dose >= self.scale.resolution_g:  # the probes since the last telling reading showed
                    shown = self.bursts[self._told_bursts :]
                    self._seen = (max(b.excursion for b in shown), dose, len(self.bursts))
                self._told.append(self.observations[-1])
                self._told_bursts = len(self.bursts)
                self.predictor.fit(self.observations)
                self._measure_delay(measured)
                if self.delay.known:
                    self.predictor.fit(self._rise_observations(self.delay.value, self.observations))
            self._end_cycle(measured)
            self.predictor.anchor(self.reading_g, self.reading_stamp)
            self.calibrated = self.calibrated or measured > 1.5 * self.scale.resolution_g
        remaining = self.target_g - measured
        if remaining <= done_tolerance(p.tolerance_g, self.target_g, self.scale):
            return self._returning(tilt, p.max_rate)
        if (
            len(self.observations) >= 2
            and measured - self.observations[-2][1] < p.stall_digits * self.scale.resolution_g
        ):
            self.stalls += 1  # the last top-up poured nothing the scale could tell (a meniscus holds a small one)
        else:
            self.stalls = 0
        self.top_ups += 1
        want = remaining * (1.0 + p.stall_growth * self.stalls)
        rate = self._approach_rate(tilt, self._upright_from) if self._upright else None
        if rate is not None:  # it went upright while the scale settled: back to where it was first
            # the top-up is the one asked for now (the reading's rate on a 1 g scale is its dither: +-10 g/s)
            self.phase, self._top_up_g, self._top_up_rate, self._upright = (
                "reapproach",
                want,
                self.reading_rate(),
                False,
            )
            return self._command(rate, tilt)
        return self._new_burst(t, tilt, want, self.calibrated)

    def _streams(self) -> bool:
        """A large target of a liquid on a late scale: its main pour is a stream read as it goes (each round of
        burst and settled reading there costs the delay and the settling: 50 g took four or five, 31-37 s)."""
        return (
            self.predictor.law == "liquid"
            and self._costly_rounds()
            and self.target_g >= self.params.stream_min_digits * self.scale.resolution_g
        )

    def _stream_fit_g(self) -> float:
        """How far the reading must rise before the first burst's rise tells the law a stream needs."""
        return self.params.stream_fit_digits * self.scale.resolution_g

    def _stream_fit_due(self, t: float, burst: _Burst) -> bool:
        """A large target's first burst on a late scale, still at its peak, whose flow has shown for a while: its
        rise tells the lip, the delay (bounded by the rise less the burst's start) and the flow gain, and the pour
        goes on from there without going back and waiting for the scale to settle (that wait cost 4-6 s)."""
        return (
            not self.observations
            and len(self.bursts) == 1
            and not self.calibrated
            and self._streams()
            and self._cycle_rise is not None
            and burst.start + burst.lobe_s <= t < burst.start + burst.lobe_s + burst.hold_s
            and self.reading_g >= self._level_g + self._stream_fit_g()
        )

    def _stream_on(self, t: float, tilt: float, burst: _Burst) -> PourCommand:
        """Cut the first burst at its peak, fit the law and the delay to its rise, and pour on in a stream."""
        p = self.params
        burst.hold_s, burst.back, burst.back_s = t - burst.start - burst.lobe_s, 0.0, 0.0  # it ends here, at its peak
        self._early_fit()
        self.calibrated = True
        # on from here in a stream: the tilt ramps so that the lip's line sweeps the liquid out at a steady rate
        # (what leaves is then what the geometry says, to the small head above the lip that the flow gain sets)
        nxt = self._shaped(t, tilt, 0.0, p.stream_hold_s, self.predictor.lip_tilt(), tilt)
        nxt.stream = True
        self._stream_fit_at = t
        self.bursts.append(nxt)
        return self._streaming(t, tilt, nxt)

    def _streaming(self, t: float, tilt: float, burst: _Burst) -> PourCommand:
        """A stream, read as it goes (a Smith predictor: what is in = the latest reading + what left the vessel in
        the delay since what it shows had poured). The tilt ramps at a steady rate that sweeps out at most
        ``stream_rate_g_s``, slow enough that what is left takes ``stream_span`` delays (a stream shorter than the
        delay is blind); the lip is refitted to the latest reading every ``stream_refit_s``; the stream stops once
        what is in and what drains on the way back reach the target less ``stream_short_digits``.

        What left during the stream is what the lip's line swept: in a steady stream the head above the lip stays
        as it was, so what leaves is what the line sweeps, whatever the flow gain; before the stream (the first
        burst's hold) it is what the law says. The law alone, fitted to the first burst's rise at another tilt,
        was 2-6 g off by the stream's end (4.5 times the prior gain on the tests' bench: the stream stopped at
        26 g of 40 and the top-ups after it came out 2 g over; on the simulator it lagged: 1-3 g over).
        """
        p = self.params
        self.phase = "burst"
        delay = self.predictor.delay_s
        if t - self._stream_fit_at >= p.stream_refit_s and self.reading_g >= GAIN_DIGITS * self.scale.resolution_g:
            self._stream_fit_at = t
            self.predictor.fit_offset((self.reading_stamp - delay, self.reading_g))
            self.predictor.anchor(self.reading_g, self.reading_stamp)
        offset = self.predictor.offset_rad
        shown = self.reading_stamp - delay  # the latest reading shows what had poured by then
        since = max(shown, burst.start)
        swept = self.model.poured_g(tilt + offset) - self.model.poured_g(self.predictor.tilt_at(since) + offset)
        before = self.predictor.poured_between(shown, burst.start) if shown < burst.start else 0.0
        estimate = self.reading_g + before + max(swept, 0.0)
        back = self._shaped(t, tilt, 0.0, 0.0, self.predictor.lip_tilt(), self.model.tilt_for_poured(estimate))
        back.lobe_s = 0.0  # straight back
        goal = self.target_g - p.stream_short_digits * self.scale.resolution_g
        if estimate + self._pours(back) >= goal or t - burst.start >= p.stream_hold_s or tilt >= p.max_tilt:
            # the stream ends here, at its peak; the way back is a burst of its own (no forward lobe)
            burst.amplitude, burst.hold_s, burst.back, burst.back_s = tilt - burst.from_tilt, 0.0, 0.0, 0.0
            burst.lobe_s, burst.stream = t - burst.start, False
            self.bursts.append(back)
            return self._command(back.velocity(t), tilt)
        if self._stream_rate is None:
            # slow enough that the readings show the stream before it ends (a stream shorter than the delay is
            # blind), and steady (a stream that slows lets its head go: more leaves than the line sweeps)
            left = max(goal - estimate, 0.0)
            self._stream_rate = min(p.stream_rate_g_s, left / (p.stream_span * delay) + p.stream_min_rate_g_s)
        per_rad = max(self.model.grams_per_rad(tilt + offset), 1e-3)
        return self._command(min(self._stream_rate / per_rad, p.max_rate), tilt)

    def _approach_rate(self, tilt: float, ready: float | None = None) -> float | None:
        """The tilt rate towards ``ready`` (default: just before the modelled lip), as fast as the wrist may and
        braking in time (accel-limited); None once there."""
        p = self.params
        if ready is None:
            ready = max(self.predictor.lip_tilt() - p.approach_margin_rad, 0.0)
        if tilt >= ready - 1e-3:
            return None
        return min(p.max_rate, max(math.sqrt(2.0 * p.max_accel * (ready - tilt)), 0.05))


def done_tolerance(tolerance_g: float, target_g: float, scale: ScaleProfile) -> float:
    """How far below the target a settled reading may stop: ``tolerance_g``, tighter where the scale can tell.

    A fine balance is held to a percent of the target (but never to less than a third of
    its digit); a 1 g scale to half its digit.
    """
    tolerance = min(tolerance_g, max(DONE_FRACTION * target_g, DONE_DIGITS * scale.resolution_g))
    # a coarse scale cannot tell better than half its digit: a top-up on a reading that may be right
    # pours at least what a meniscus lets go once the flow starts (a gram or more)
    return min(max(tolerance, 0.5 * scale.resolution_g), 0.3 * target_g)
