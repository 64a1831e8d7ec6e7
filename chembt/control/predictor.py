"""What has left the vessel but not reached the scale yet: a Smith predictor for pouring.

The scale shows, late, what had been poured ``delay`` seconds ago. The predictor takes
that reading as the truth for that moment, and integrates a flow law over the tilt the
wrist has actually followed since then, to estimate what has been poured by now.
The law is generic, with coefficients the readings tell: a liquid leaves over the lip at
Q = gain q_ref (r / r_ref) (h / h_ref)^k, h the head of the excess (what the tilted vessel
holds above the plane through its lip, spread over its free surface); k is 1.5 for a
square notch (the textbook weir) and grows towards 2.5 for a V-shaped spout or once the
rim beside the spout wets. A granular solid leaves at a roughly constant rate once its
surface passes the angle of repose. Fitted from the settled readings after each burst,
by re-running the law over the whole tilt history: an angle offset for the lip (the
real fill and spout differ from the nominal ones), the flow gain and the exponent k; and
the scale's delay, as the shift that best lays the law's poured mass over the rising
readings (:meth:`FlowPredictor.fit_delay`).

The same integration, run forward over a planned burst, tells the controller how large
a burst pours a given mass. Nothing here comes from the simulator: ``q_ref`` is a first
guess (a beaker's lip lets a few mL/s go at a 2 mm head) that the first bursts correct.
"""

from __future__ import annotations

import math
from collections import deque

from chembt.control.geometry import TiltVolumeModel

LAWS = ("liquid", "granular")
REFERENCE_FLOW_ML_S = 4.0  # first guess: mL/s over a beaker's lip at REFERENCE_HEAD_M ...
REFERENCE_RADIUS_M = 0.035  # ... of a beaker of this inner radius (the lip's width scales with it)
REFERENCE_HEAD_M = 0.002
EXPONENT_PRIOR = 2.0  # Q ~ h^k: between a square notch (1.5) and a V or a wetted rim (2.5)
EXPONENTS = (1.5, 2.0, 2.5)  # tried once two bursts have told the gain
NOTHING_SEEN_MARGIN_RAD = 0.01
GAIN_GRID = (0.33, 0.5, 0.7, 1.0, 1.4, 2.0, 3.0, 4.5)  # flow gains tried against the prior
GAIN_FIT_DIGITS = 4.0  # an observation tells the flow gain once it is this many scale digits
DELAY_STEP_S = 0.05  # the delay is fitted on this grid


class FlowPredictor:
    """Estimates the mass poured by now from late readings and the tilt history."""

    def __init__(
        self,
        model: TiltVolumeModel,
        law: str = "liquid",
        delay_s: float = 3.0,
        resolution_g: float = 1.0,
        gain: float = 1.0,
        exponent: float = EXPONENT_PRIOR,
    ):
        if law not in LAWS:
            raise ValueError(f"unknown flow law {law!r} (expected one of {', '.join(LAWS)})")
        self.model = model
        self.law = law
        self.delay_s = float(delay_s)
        self.resolution_g = float(resolution_g)
        self.gain = float(gain)
        self.prior_gain = float(gain)
        self.exponent = float(exponent)
        self._q_ref = REFERENCE_FLOW_ML_S * model.radius_m / REFERENCE_RADIUS_M
        self.offset_rad = 0.0
        self.history: deque[tuple[float, float]] = deque()  # (time, tilt) of every control step
        self.full_history: list[tuple[float, float]] = []  # decimated, for fitting
        self.fit_step_s = 0.05
        self.fits = 0
        self.anchor_time = -math.inf  # the moment the last reading shows
        self.anchor_g = 0.0
        # the estimate integrated from the anchor up to ``now_time``
        self.now_time = -math.inf
        self.now_volume = model.fill_ml
        self.now_g = 0.0
        self._k0 = 15.0  # granular: mL/s while the surface is past the angle of repose

    # -- the flow law -------------------------------------------------------------
    def flow_ml_per_s(self, volume_ml: float, tilt: float) -> float:
        return self._flow(volume_ml - self.model.kept_ml(tilt + self.offset_rad), tilt)

    def _flow(self, excess: float, tilt: float) -> float:
        if excess <= 0.0:
            return 0.0
        if self.law == "liquid":
            c = min(max(math.cos(tilt), 0.05), 1.0)
            head = excess * 1e-6 * c / (math.pi * self.model.radius_m**2)  # spread over the tilted surface
            return self.gain * self._q_ref * (head / REFERENCE_HEAD_M) ** self.exponent
        return min(self.gain * self._k0, excess / 0.15)

    def _drain(self, volume: float, tilt: float, dt: float) -> float:
        """Volume (mL) the law lets out in ``dt`` from ``volume`` at ``tilt``."""
        excess = volume - self.model.kept_ml(tilt + self.offset_rad)
        if excess <= 0.0:
            return 0.0
        return min(self._flow(excess, tilt) * dt, excess)

    def _integrate(self, volume: float, poured: float, samples, start: float):
        """Integrate the law over (time, tilt) samples after ``start``; returns (volume, poured)."""
        prev = start
        rho = self.model.density
        for t, tilt in samples:
            if t <= prev:
                continue
            dv = self._drain(volume, tilt, t - prev)
            volume -= dv
            poured += dv * rho
            prev = t
        return volume, poured

    # -- feeding it -----------------------------------------------------------------
    def record(self, t: float, tilt: float) -> None:
        """The tilt the wrist measured at ``t`` (call every control step)."""
        self.history.append((t, tilt))
        if not self.full_history or t - self.full_history[-1][0] >= self.fit_step_s - 1e-9:
            self.full_history.append((t, tilt))
        horizon = min(self.anchor_time, t - self.delay_s) - 1.0
        while self.history and self.history[0][0] < horizon:
            self.history.popleft()
        # continue the estimate incrementally
        if self.now_time > -math.inf:
            self.now_volume, self.now_g = self._integrate(self.now_volume, self.now_g, [(t, tilt)], self.now_time)
            self.now_time = t

    def anchor(self, reading_g: float, stamp: float) -> None:
        """A new reading: it shows what had poured at ``stamp - delay``; re-integrate from there."""
        t0 = stamp - self.delay_s
        observed = max(reading_g, 0.0)
        self.anchor_time, self.anchor_g = t0, observed
        volume = self.model.fill_ml - observed / self.model.density
        samples = [s for i, s in enumerate(self.history) if s[0] > t0 and i % 2 == 0]  # 20 ms steps are plenty
        self.now_volume, self.now_g = self._integrate(volume, observed, samples, t0)
        self.now_time = samples[-1][0] if samples else t0

    def _simulate_history(self, until: list[float]) -> list[float]:
        """Poured mass the law predicts, from the pour's start, at each time in ``until`` (sorted)."""
        volume, poured, prev = self.model.fill_ml, 0.0, None
        out, i = [], 0
        rho = self.model.density
        for t, tilt in self.full_history:
            while i < len(until) and t > until[i]:
                out.append(poured)
                i += 1
            if i >= len(until):
                break
            if prev is not None:
                dv = self._drain(volume, tilt, t - prev)
                volume -= dv
                poured += dv * rho
            prev = t
        out.extend([poured] * (len(until) - len(out)))
        return out

    def poured_between(self, t0: float, t1: float) -> float:
        """What the law says left the vessel between ``t0`` and ``t1`` (on the tilt history followed)."""
        a, b = self._simulate_history(sorted((t0, t1)))
        return b - a

    def tilt_at(self, when: float) -> float:
        """The tilt the wrist had at ``when`` (the latest recorded at or before it; the first one before them)."""
        found = self.history[0][1] if self.history else 0.0
        for t, tilt in self.history:
            if t > when:
                break
            found = tilt
        return found

    def fit_offset(self, observation: tuple[float, float]) -> None:
        """Fit the lip offset alone (gain and exponent kept) so that the law has poured ``observation``'s grams by
        its time (a stream's latest reading; each gain tried in :meth:`fit`)."""
        when, grams = observation
        lo, hi = -0.4, 0.4
        for _ in range(11):
            self.offset_rad = 0.5 * (lo + hi)
            if self._simulate_history([when])[0] < grams:
                lo = self.offset_rad
            else:
                hi = self.offset_rad
        self.offset_rad = 0.5 * (lo + hi)

    def fit(self, observations: list[tuple[float, float]]) -> None:
        """Fit the lip offset and the flow gain to settled readings [(when it had poured, grams)].

        With one observation only the offset is fitted (the gain keeps its prior); with more,
        the gain that best explains the earlier ones is chosen, each with the offset that
        matches the latest one exactly.
        """
        if not observations:
            return
        times = [t for t, _ in observations]
        latest_t, latest_g = observations[-1]
        if latest_g <= 0.5 * self.resolution_g:
            # nothing has reached the scale: the lip lies beyond the largest tilt so far (a meniscus
            # holds the liquid a little past the geometric lip): put it just past there
            peak = max((tilt for t, tilt in self.full_history if t <= latest_t), default=0.0)
            self.offset_rad = min(self.offset_rad, self.model.onset_tilt() - peak - NOTHING_SEEN_MARGIN_RAD)
            self.fits += 1
            return
        # the gain is only told by observations well above the last digit (a 1 g scale reading
        # 1 g or 3 g says little about how fast 0.6 g or 3.1 g came)
        telling = [o for o in observations[:-1] if o[1] >= GAIN_FIT_DIGITS * self.resolution_g]
        gains = [self.prior_gain] if not telling else [self.prior_gain * f for f in GAIN_GRID]
        exponents = [self.exponent] if len(telling) < 2 or self.law != "liquid" else list(EXPONENTS)
        best = None
        for gain, exponent in [(g, k) for k in exponents for g in gains]:
            self.gain, self.exponent = gain, exponent
            # nothing seen yet: put the lip where the law would just have started to pour
            goal = max(latest_g, self.resolution_g * 0.5 if latest_g <= self.resolution_g else latest_g)
            self.fit_offset((latest_t, goal))
            predicted = self._simulate_history(times)
            cost = sum(
                (p - g) ** 2 for p, (_, g) in zip(predicted, observations) if g >= GAIN_FIT_DIGITS * self.resolution_g
            )
            if best is None or cost < best[0]:
                best = (cost, gain, exponent, self.offset_rad)
        _, self.gain, self.exponent, self.offset_rad = best
        self.fits += 1

    def fit_delay(self, readings: list[tuple[float, float]], lo_s: float, hi_s: float) -> float:
        """The scale's delay (s, in [lo_s, hi_s]) that best lays the law's poured mass over ``readings``.

        ``readings`` are (stamp, grams poured as read); a reading at ``stamp`` shows what had
        poured at ``stamp - delay`` (the display's filter adds its lag to that). Sets and
        returns the delay.
        """
        if not readings or hi_s <= lo_s:
            self.delay_s = min(max(self.delay_s, lo_s), max(hi_s, lo_s))
            return self.delay_s
        stamps = [s for s, _ in readings]
        best = None
        n = int((hi_s - lo_s) / DELAY_STEP_S) + 1
        for i in range(n):
            delay = lo_s + i * DELAY_STEP_S
            predicted = self._simulate_history([s - delay for s in stamps])
            cost = sum((p - g) ** 2 for p, (_, g) in zip(predicted, readings))
            if best is None or cost < best[0] - 1e-12:
                best = (cost, delay)
        self.delay_s = best[1]
        return self.delay_s

    # -- what the controller asks -----------------------------------------------------
    def estimate_g(self) -> float:
        """The mass poured by now (the last reading plus what is in flight)."""
        return max(self.now_g, self.anchor_g)

    def in_flight_g(self) -> float:
        return max(self.now_g - self.anchor_g, 0.0)

    def lip_tilt(self) -> float:
        """The tilt at which the vessel, holding what it holds now, starts to pour."""
        poured = self.estimate_g()
        return self.model.tilt_for_poured(poured) - self.offset_rad

    def simulate(self, tilts, dt: float, extra_s: float = 1.5) -> float:
        """Mass the law predicts a planned tilt sequence (every ``dt``) pours, counting the drain after it."""
        volume, poured = self.now_volume, 0.0
        rho = self.model.density
        seq = list(tilts)
        if seq:
            seq.extend([seq[-1]] * int(extra_s / dt))
        for tilt in seq:
            dv = self._drain(volume, tilt, dt)
            volume -= dv
            poured += dv * rho
        return poured
