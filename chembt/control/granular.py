"""The shaping controller's mode for granular solids: avalanche-sized pulses past a learnt onset.

A powder does not pour like a liquid. Its bed sticks to the vessel until its surface slope
passes the static angle of repose; then it avalanches down to the dynamic angle and
whatever now stands above the lip leaves at once (Beverloo: tens of grams a second). So it
leaves in *lumps*: each avalanche turns the surface a few degrees (static minus dynamic
angle) and releases the wedge between the two planes through the lip, about
``grams_per_rad x drop``, 4 to 12 g from a 50 mm beaker. Tilting back a little does not
stop a lump and does not set off another: the bed only moves again once the tilt passes
its largest value so far by about one drop. A scale that answers 3 s late cannot see a
lump start, so a PD on the reading (or a liquid's Smith predictor) tilts on through several.

What a chemist does instead, and what this controller does with the joint states, the late
scale and the layout's material and vessel geometry:

1. approach fast to just before the earliest onset the angle of repose's spread allows;
2. far from the target, one shaped *bulk* burst to where the geometry (with the onset
   offset learnt from the readings so far; before any, the earliest plausible onset) says
   all but about one lump has left, then wait for the late reading and learn the onset
   offset from it;
3. near the target, *pulses*: advance the largest tilt by less than the smallest avalanche
   step (so one pulse sets off at most one lump), hold still, wait until the late reading
   has settled; the released masses teach the lump size (drop = lump / grams_per_rad), and
   after a lump the next pulse goes about one drop further;
4. stop when what is left is less than half the next lump: one more would land further from
   the target than stopping does. Never stop before the scale has shown flow and half the
   target, so a pour whose lumps dwarf it still pours (and is weighed, not assumed).

The controller reads only the scale and the measured tilt; it never sees the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from chembt.control.geometry import TiltVolumeModel
from chembt.control.pouring import PourCommand, PourController, ScaleProfile, _Burst, done_tolerance


@dataclass(frozen=True)
class GranularParams:
    """Tuning of the granular mode (documented defaults, tuned in simulation)."""

    kp: float = 0.85  # share of (error - lumps kept for the pulses) a bulk burst aims to pour
    kp_first: float = 0.7  # before any flow was weighed: share of the target the first burst may pour at the earliest onset
    onset_spread_rad: float = 0.11  # how much earlier than modelled the bed may flow (repose +-5 deg, fill)
    calibrated_margin_rad: float = 0.01  # once flow was weighed, the onset offset is known to about this
    approach_margin_rad: float = 0.04  # approach fast to this far before the earliest plausible onset
    drop_prior_rad: float = math.radians(3.5)  # static minus dynamic angle of repose, until a lump is weighed
    drop_min_rad: float = math.radians(2.0)
    drop_max_rad: float = math.radians(5.0)
    pulse_rad: float = 0.03  # a pulse's advance while the lattice of avalanches is unknown (< the smallest drop)
    bulk_lumps: float = 1.0  # a bulk burst leaves this many lumps to the pulses
    bulk_above_lumps: float = 1.8  # bulk bursts only while the error is above this many lumps
    lobe_s: float = 0.35  # forward lobe of a pulse (the shaping function's raised cosine)
    max_rate: float = 1.5  # rad/s
    max_accel: float = 8.0  # rad/s^2, for the approach
    max_tilt: float = 2.3
    tolerance_g: float = 0.3  # done when the settled reading is this close below the target
    min_fraction: float = 0.5  # never stop below this share of the target (the pour skill fails such a pour)
    average_s: float = 0.6  # average the settled readings this long
    landing_s: float = 0.6  # the last lump is still falling and draining this long after the wrist stops
    quiet_s: float = 0.3  # ... and a burst that released nothing is known as such this long after it would show
    steady_s: float = 0.8  # settled early once the readings have stood within ``steady_digits`` for this long
    steady_digits: float = 1.0
    quiet_band: float = 1.0  # "nothing": every reading within this many digits (+ quiet_g) of the last settled one
    quiet_g: float = 0.05
    lump_min_share: float = 0.5  # a weighed release below this share of the smallest possible lump is no avalanche
    max_pulses: int = 40
    max_time_s: float = 120.0


class GranularPourController(PourController):
    """Bulk bursts, then avalanche-sized pulses; stops where one more lump would overshoot by more."""

    name = "shaping"

    def __init__(self, target_g: float, scale: ScaleProfile, model: TiltVolumeModel,
                 params: GranularParams | None = None):
        super().__init__(target_g, scale)
        self.params = params or GranularParams()
        self.model = model
        self.offset_rad = 0.0  # poured ~ model.poured_g(peak + offset): the onset learnt from the readings
        self.calibrated = False
        self.drop_rad: float | None = None  # learnt from weighed lumps
        self.lumps: list[float] = []  # grams released by single pulses (after the first release)
        self.bursts: list[_Burst] = []
        self.kinds: list[str] = []  # "bulk" or "pulse", per burst
        self.peak_tilt = 0.0
        self.weighed_g = 0.0  # the settled reading after the last burst
        self.weighed: list[tuple[float, float]] = []  # (peak tilt, settled reading) after each burst
        self.lump_in_last = False

    # -- what the geometry says -----------------------------------------------------------
    def drop(self) -> float:
        return self.drop_rad if self.drop_rad is not None else self.params.drop_prior_rad

    def lump_g(self, tilt: float | None = None) -> float:
        """The mass the next avalanche past ``tilt`` (default: the peak so far) releases."""
        tilt = self.peak_tilt if tilt is None else tilt
        return max(self.model.grams_per_rad(tilt + self.offset_rad), 1e-3) * self.drop()

    def predicted_g(self, tilt: float) -> float:
        geometric = self.model.poured_g(self.peak_tilt + self.offset_rad) if self.calibrated else 0.0
        return max(self.reading_g, geometric)

    def _tilt_for(self, mass_g: float, margin: float) -> float:
        """The tilt at which the geometry, with the onset ``margin`` earlier than learnt, has poured ``mass_g``."""
        return self.model.tilt_for_poured(mass_g) - self.offset_rad - margin

    # -- motion ---------------------------------------------------------------------------
    def _start_burst(self, t: float, tilt: float, to_tilt: float, kind: str) -> PourCommand:
        p = self.params
        amplitude = max(min(to_tilt, p.max_tilt) - tilt, 1e-3)
        lobe = max(p.lobe_s, 2.0 * amplitude / p.max_rate)  # the raised cosine peaks at 2 a / T
        burst = _Burst(t, amplitude, 0.0, lobe, 0.0, 0.0, tilt)
        self.bursts.append(burst)
        self.kinds.append(kind)
        self.phase = kind
        return self._command(burst.velocity(t), tilt)

    def _settled(self, t: float) -> float | None:
        """The settled reading after the last burst (None: not yet).

        The last lump lands a little after the wrist stops (the stream falls, the wedge
        drains), so the wait is the scale's delay, its settling and ``landing_s``; then the
        readings are averaged over ``average_s``. Sooner when the burst released nothing: once
        the readings a lump would have moved by now have stayed where they were.
        """
        p = self.params
        end = self.bursts[-1].end
        quiet_since = end + self.scale.delay_s + p.landing_s
        if t >= quiet_since + p.quiet_s and self.weighed:
            later = [v - self.tare_g for s, v in self.raw_readings if s > end]
            if later and all(abs(v - self.weighed_g) <= p.quiet_band * self.scale.resolution_g + p.quiet_g for v in later):
                return self.weighed_g
        if t >= quiet_since + p.steady_s:
            # a lump lands at once: the reading has settled when it has stood still for ``steady_s``
            recent = [v - self.tare_g for s, v in self.raw_readings if s >= t - p.steady_s]
            if len(recent) >= 3 and max(recent) - min(recent) <= p.steady_digits * self.scale.resolution_g + p.quiet_g:
                tail = recent[len(recent) // 2:]
                return sum(tail) / len(tail)
        since = quiet_since + self.scale.settle_s
        values = [v - self.tare_g for s, v in self.raw_readings if s >= since]
        if not values or t - since < p.average_s:
            return None
        return sum(values) / len(values)

    # -- learning -------------------------------------------------------------------------
    def _learn(self, measured: float) -> None:
        p = self.params
        before = self.weighed_g
        self.weighed.append((self.peak_tilt, measured))
        released = measured - before
        seen = max(self.scale.resolution_g, 0.05)
        flowed_before = before > seen
        smallest = self.model.grams_per_rad(self.peak_tilt + self.offset_rad) * p.drop_min_rad
        self.lump_in_last = released > max(seen, p.lump_min_share * smallest if flowed_before else 0.0)
        if measured > seen:
            # the geometry through the weighed point: the onset offset (lumps make it good to about one)
            self.offset_rad = self.model.tilt_for_poured(measured) - self.peak_tilt
            self.calibrated = True
        elif not self.calibrated:
            # nothing yet: the onset lies beyond the peak so far
            self.offset_rad = min(self.offset_rad, self.model.onset_tilt() - self.peak_tilt)
        if self.kinds[-1] == "pulse" and flowed_before and self.lump_in_last:
            # a whole avalanche (the first release may be a partial one): its size says the drop
            self.lumps.append(released)
            gpr = max(self.model.grams_per_rad(self.peak_tilt + self.offset_rad), 1e-3)
            drops = [g / gpr for g in self.lumps]
            self.drop_rad = min(max(sum(drops) / len(drops), p.drop_min_rad), p.drop_max_rad)

    def _next(self, t: float, tilt: float, measured: float) -> PourCommand:
        p = self.params
        remaining = self.target_g - measured
        lump = self.lump_g()
        flowed = measured > max(self.scale.resolution_g, 0.05)
        close = remaining <= done_tolerance(p.tolerance_g, self.target_g, self.scale)
        one_lump_too_many = flowed and measured >= p.min_fraction * self.target_g and remaining <= 0.5 * lump
        if close or one_lump_too_many:
            return self._returning(tilt, p.max_rate)
        want = None
        if remaining > p.bulk_above_lumps * lump:
            want = p.kp * (remaining - p.bulk_lumps * lump)
        if not self.calibrated:  # no flow weighed yet: as far as the earliest plausible onset allows
            want = max(want or 0.0, p.kp_first * remaining)
        if want is not None:
            margin = p.calibrated_margin_rad if self.calibrated else p.onset_spread_rad
            to = self._tilt_for(measured + want, margin)
            if to > self.peak_tilt + p.pulse_rad:
                return self._start_burst(t, tilt, to, "bulk")
        advance = p.pulse_rad
        if self.lump_in_last and self.kinds[-1] == "pulse" and self.drop_rad is not None:
            # the next avalanche is about one drop past where the last one set off (within the last pulse)
            last = self.bursts[-1].amplitude
            advance = max(self.drop_rad - 0.5 * last, p.pulse_rad)
        return self._start_burst(t, tilt, self.peak_tilt + advance, "pulse")

    # -- the control step -------------------------------------------------------------------
    def update(self, t, reading_value, reading_stamp, tilt):
        p = self.params
        self._begin_step(t, reading_value, reading_stamp)
        if self.phase in ("return", "done"):
            return self._returning(tilt, p.max_rate)
        if self.phase not in ("start", "approach"):
            self.peak_tilt = max(self.peak_tilt, tilt)
        if len(self.bursts) >= p.max_pulses or t - self.start_time > p.max_time_s:
            return self._returning(tilt, p.max_rate)
        if self.phase in ("start", "approach"):
            self.phase = "approach"
            ready = max(self.model.onset_tilt() - p.onset_spread_rad - p.approach_margin_rad, 0.0)
            if tilt < ready - 1e-3:
                rate = min(p.max_rate, max(math.sqrt(2.0 * p.max_accel * (ready - tilt)), 0.05))
                return self._command(rate, tilt)
            self.peak_tilt = max(self.peak_tilt, tilt)
            return self._next(t, tilt, 0.0)
        last = self.bursts[-1]
        if t < last.end:
            return self._command(last.velocity(t), tilt)
        measured = self._settled(t)
        if measured is None:
            self.phase = "wait"
            return self._command(0.0, tilt)
        self._learn(measured)
        self.weighed_g = measured
        return self._next(t, tilt, measured)
