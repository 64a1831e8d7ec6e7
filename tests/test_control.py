"""The pouring controllers against a small delayed-scale pouring model of this test's own.

The model is deliberately not the simulator's: weir flow out of a tilted cylinder whose
real fill differs from what the controller was told, a scale that answers late, filtered,
quantised and noisy. The shaping controller must land close to the target; the PD
baseline must overshoot by what flows during the delay (the paper's finding).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from chembt.control import (
    PDPourController,
    ScaleProfile,
    ShapingPourController,
    TiltVolumeModel,
    make_controller,
    shaping_function,
)


class DelayedScalePour:
    """A cylinder of liquid poured by tilting it, over a late, coarse scale."""

    def __init__(
        self,
        rng,
        fill_ml=150.0,
        radius=0.035,
        height=0.095,
        delay=3.0,
        resolution=1.0,
        noise=0.3,
        tau=0.4,
        repose=0.0,
        density=1.0,
        flow_gain=1.0,
        granular_rate=None,
        wetting_head=0.0,
    ):
        self.geometry = TiltVolumeModel(radius, height, fill_ml, repose_rad=repose, density_g_per_ml=density)
        self.volume = fill_ml
        self.radius = radius
        self.density = density
        self.poured = 0.0
        self.delay = delay
        self.resolution = resolution
        self.noise = noise
        self.tau = tau
        self.rng = rng
        self.flow_gain = flow_gain
        self.granular_rate = granular_rate  # mL/s while the surface is past the repose angle (Beverloo: head-free)
        self.wetting_head = wetting_head  # m: a meniscus holds the liquid until its head is this high, then lets go
        self.flowing = False
        self.filtered = 0.0
        self.history: deque = deque()
        self.tilt = 0.0
        self.t = 0.0

    def step(self, tilt_rate: float, dt: float, shake: bool = False) -> None:
        self.tilt = max(0.0, self.tilt + tilt_rate * dt)
        self.shaking = shake
        self.outflow(dt)
        self.t += dt
        self.history.append((self.t, self.poured))
        while self.history and self.history[0][0] < self.t - self.delay:
            late = self.history.popleft()[1]
            self.filtered += (late - self.filtered) * min(dt / self.tau, 1.0)

    def outflow(self, dt: float) -> None:
        excess = self.volume - self.geometry.kept_ml(self.tilt)
        if excess > 0 and self.granular_rate is not None:
            dv = min(self.granular_rate * dt, excess)
            self.volume -= dv
            self.poured += dv * self.density
        elif excess > 0:
            area = math.pi * self.radius**2 / max(math.cos(min(self.tilt, 1.45)), 0.1)
            head = excess * 1e-6 / area
            if not self.flowing and head < self.wetting_head:
                return
            self.flowing = True
            q = self.flow_gain * 0.61 * (2 / 3) * (1.2 * self.radius) * math.sqrt(2 * 9.81) * head**1.5 * 1e6
            dv = min(q * dt, excess)
            self.volume -= dv
            self.poured += dv * self.density
        else:
            self.flowing = False

    def read(self) -> float:
        noisy = self.filtered + self.rng.normal(0.0, self.noise)
        return round(noisy / self.resolution) * self.resolution


def run_pour(controller, bench: DelayedScalePour, dt=0.01, limit=120.0, read_period=0.1, commands=None):
    """Run ``controller`` on ``bench`` until done; returns (poured, elapsed, last command). ``commands``: a list
    that gets every command."""
    t, reading, stamp = 0.0, bench.read(), 0.0
    cmd = None
    while t < limit:
        if t - stamp >= read_period - 1e-9:
            reading, stamp = bench.read(), t
        cmd = controller.update(t, reading, stamp, bench.tilt)
        if commands is not None:
            commands.append(cmd)
        if cmd.done:
            break
        assert abs(cmd.tilt_rate) <= 1.5 + 1e-6, cmd
        bench.step(cmd.tilt_rate, dt, cmd.shake)
        t += dt
    # let what is in flight land
    for _ in range(int(2.0 / dt)):
        bench.step(0.0, dt)
    return bench.poured, t, cmd


def test_shaping_function_has_a_forward_and_a_backward_lobe():
    lobe, back = 0.5, 0.3
    taus = np.linspace(0, lobe + back, 8001)
    values = np.array([shaping_function(x, lobe, back, 0.25) for x in taus])
    dtau = taus[1] - taus[0]
    assert np.sum(values[taus < lobe]) * dtau == pytest.approx(1.0, rel=1e-2)
    assert np.sum(values[taus >= lobe]) * dtau == pytest.approx(-0.25, rel=2e-2)
    assert shaping_function(-0.1, lobe, back, 0.25) == 0.0
    assert shaping_function(lobe + back + 0.1, lobe, back, 0.25) == 0.0


@pytest.mark.parametrize("target", [10.0, 30.0, 50.0])
def test_shaping_lands_within_a_few_percent_on_a_late_coarse_scale(target):
    rng = np.random.default_rng(int(target))
    errors = []
    for _trial in range(3):
        # the controller is told 150 mL; the beaker really holds 145-155 mL and flows faster or slower
        bench = DelayedScalePour(rng, fill_ml=150.0 + rng.uniform(-5, 5), flow_gain=rng.uniform(0.75, 1.25))
        model = TiltVolumeModel(0.035, 0.095, 150.0)
        ctrl = ShapingPourController(target, ScaleProfile.for_device("ika"), model)
        poured, elapsed, cmd = run_pour(ctrl, bench)
        assert cmd.done, cmd
        errors.append(poured - target)
        assert elapsed < 60.0
    # this bench is harsher than the simulator (fill off by up to 5 mL, a wide weir, no spout)
    assert np.mean(np.abs(errors)) <= max(1.5, 0.04 * target), errors


def test_a_gram_past_a_meniscus_comes_out_near_a_gram():
    """The solubility's last water steps: 1 g asked on the 1 g scale, from a beaker whose meniscus holds until its
    head is 1-2 mm and then lets go at grams a second. A burst that held its peak, or went on bursting blind after
    one that showed nothing, poured 2-3 g (the simulated sucrose runs' 2 g steps)."""
    rng = np.random.default_rng(3)
    poured = []
    for _trial in range(6):
        bench = DelayedScalePour(
            rng,
            fill_ml=130.0 + rng.uniform(-3, 3),
            flow_gain=rng.uniform(0.8, 1.2),
            wetting_head=rng.uniform(0.001, 0.002),
        )
        ctrl = ShapingPourController(1.0, ScaleProfile.for_device("ika"), TiltVolumeModel(0.035, 0.095, 130.0))
        grams, _, cmd = run_pour(ctrl, bench)
        assert cmd.done, cmd
        poured.append(grams)
    assert np.mean(poured) <= 1.6 and max(poured) <= 2.5, poured


def test_a_large_pour_goes_upright_while_the_late_scale_confirms_it():
    """Once the prediction says a large target is in, the vessel goes back upright while the scale catches up (a
    top-up comes back to the lip); a smaller target waits at the lip as before."""
    for target, large in ((40.0, True), (10.0, False)):
        rng = np.random.default_rng(int(target))
        bench = DelayedScalePour(rng, fill_ml=150.0 + rng.uniform(-4, 4), flow_gain=rng.uniform(0.8, 1.2))
        ctrl = ShapingPourController(target, ScaleProfile.for_device("ika"), TiltVolumeModel(0.035, 0.095, 150.0))
        commands = []
        poured, _, cmd = run_pour(ctrl, bench, commands=commands)
        assert cmd.done and abs(poured - target) <= 1.5, (target, poured)
        upright_waits = [c for c in commands if c.phase == "wait" and c.tilt_rate < 0.0]
        assert bool(upright_waits) == large, target
        if large:  # done once the reading confirmed it, with the vessel already upright: no return after the wait
            assert sum(c.phase == "return" for c in commands) <= 1


def test_pd_baseline_overshoots_on_a_late_scale_and_shaping_does_not():
    rng = np.random.default_rng(7)
    target = 30.0
    pd_poured, _, pd_cmd = run_pour(PDPourController(target, ScaleProfile.for_device("ika")), DelayedScalePour(rng))
    shaping = ShapingPourController(target, ScaleProfile.for_device("ika"), TiltVolumeModel(0.035, 0.095, 150.0))
    sh_poured, _, _ = run_pour(shaping, DelayedScalePour(rng))
    assert pd_cmd.done
    assert pd_poured - target > 3.0  # the delay lets it run on
    assert abs(sh_poured - target) < pd_poured - target


def test_shaping_on_the_balance_is_finer():
    rng = np.random.default_rng(3)
    target = 20.0
    bench = DelayedScalePour(rng, delay=1.0, resolution=0.01, noise=0.005, tau=0.3, fill_ml=145.0)
    ctrl = make_controller("shaping", target, "balance", TiltVolumeModel(0.035, 0.095, 150.0))
    poured, elapsed, cmd = run_pour(ctrl, bench)
    assert cmd.done
    assert abs(poured - target) < 0.3
    assert elapsed < 25.0


def test_shaping_pours_a_granular_solid_past_its_angle_of_repose():
    rng = np.random.default_rng(11)
    repose = math.radians(34)
    bench = DelayedScalePour(
        rng, fill_ml=50.0, radius=0.026, height=0.07, repose=repose + 0.03, density=1.2, granular_rate=20.0
    )
    model = TiltVolumeModel(0.026, 0.07, 50.0, repose_rad=repose, density_g_per_ml=1.2)
    poured, _, cmd = run_pour(ShapingPourController(20.0, ScaleProfile.for_device("ika"), model, law="granular"), bench)
    assert cmd.done
    # the repose angle is 0.03 rad off the model's and a solid leaves in lumps once it slides:
    # the controller lands within a quarter (the evaluation reports how close on the simulator)
    assert 17.0 <= poured <= 25.0, poured


def test_controllers_refuse_a_bad_target_and_a_bad_name():
    with pytest.raises(ValueError, match="positive mass"):
        PDPourController(-1.0, ScaleProfile())
    with pytest.raises(ValueError, match="unknown pouring controller"):
        make_controller("bang-bang", 10.0)
    with pytest.raises(ValueError, match="unknown scale"):
        ScaleProfile.for_device("kitchen")


def test_the_tare_is_the_mean_of_the_readings_before_anything_can_show():
    ctrl = PDPourController(10.0, ScaleProfile(delay_s=3.0))
    ctrl.update(0.0, 112.0, 0.0, 0.0)
    ctrl.update(0.1, 113.0, 0.1, 0.0)  # a late scale cannot show a pour yet: part of the tare
    cmd = ctrl.update(3.0, 115.5, 3.0, 0.0)
    assert ctrl.tare_g == pytest.approx(112.5)
    assert cmd.reading_g == pytest.approx(3.0)
    assert cmd.tilt_rate > 0.0


def test_tilt_volume_model_is_monotonic_and_inverts():
    model = TiltVolumeModel(0.035, 0.095, 150.0)
    tilts = np.linspace(0.0, 1.58, 300)
    poured = [model.poured_g(x) for x in tilts]
    assert all(b >= a - 1e-9 for a, b in zip(poured, poured[1:]))
    assert poured[0] == 0.0 and poured[-1] == pytest.approx(150.0, abs=1.0)
    for grams in (1.0, 10.0, 50.0, 120.0):
        assert model.poured_g(model.tilt_for_poured(grams)) == pytest.approx(grams, abs=0.05)
    # an upright cylinder keeps pi r^2 (h - r tan) while the surface stays off the bottom
    full = TiltVolumeModel(0.035, 0.095, 1000.0)  # filled to the brim
    tilt = 0.3
    expected = math.pi * 0.035**2 * (0.095 - 0.035 * math.tan(tilt)) * 1e6
    assert full.kept_ml(tilt) == pytest.approx(expected, rel=2e-3)


class LumpyBed(DelayedScalePour):
    """A granular bed of this test's own: it avalanches when still and trickles when shaken.

    Still, the surface sticks to the vessel until its slope to the horizontal passes
    ``static``; then it turns back to ``static - drop`` and what now stands above the lip
    leaves at ``rate_g_s`` (lumps of grams). Shaken (``shake=True`` in a step), the surface
    creeps to the dynamic angle with the time constant ``creep_s``, so what leaves follows
    the tilt. Its geometry is the controller's model, but the angle of repose differs from
    the one it was told. ``deaf`` ignores the shaking (a bench on which it does nothing).
    """

    def __init__(
        self,
        rng,
        static,
        drop,
        fill_g=90.0,
        radius=0.024,
        height=0.066,
        density=1.2,
        rate_g_s=40.0,
        creep_s=0.15,
        deaf=False,
        **scale,
    ):
        super().__init__(rng, fill_ml=fill_g / density, radius=radius, height=height, density=density, **scale)
        self.static, self.drop, self.rate, self.creep_s, self.deaf = static, drop, rate_g_s, creep_s, deaf
        self.surface = 0.0  # the bed surface's angle to the vessel's cross-section
        self.avalanches = 0
        self.shaken_steps = 0

    def outflow(self, dt: float) -> None:
        dynamic = self.static - self.drop
        if self.shaking and not self.deaf:
            self.shaken_steps += 1
            if self.tilt - self.surface > dynamic:
                self.surface += (self.tilt - self.surface - dynamic) * (1.0 - math.exp(-dt / self.creep_s))
        elif self.tilt - self.surface > self.static:
            self.surface = self.tilt - dynamic
            self.avalanches += 1
        excess = self.volume - self.geometry.kept_ml(self.surface)
        if excess > 0:
            dv = min(self.rate / self.density * dt, excess)
            self.volume -= dv
            self.poured += dv * self.density


TOLD_REPOSE_RAD = math.radians(29.0)


def granular_model(told_repose=TOLD_REPOSE_RAD, fill_g=90.0):
    return TiltVolumeModel(0.024, 0.066, fill_g / 1.2, repose_rad=told_repose, density_g_per_ml=1.2)


IKA = {"delay": 3.0, "resolution": 1.0, "noise": 0.3, "tau": 0.4}
BALANCE = {"delay": 0.3, "resolution": 0.01, "noise": 0.003, "tau": 0.2}


@pytest.mark.parametrize("drop_deg", [2.5, 4.0])
@pytest.mark.parametrize("scale", ["ika", "balance"])
def test_granular_mode_shakes_the_powder_into_a_trickle_and_lands_on_the_target(drop_deg, scale):
    """Shaken, the bed follows the tilt: within a digit on the IKA, a percent on the balance, with no avalanche."""
    rng = np.random.default_rng(int(drop_deg * 10) + len(scale))
    for target, static_deg in ((12.0, 33.0), (40.0, 26.0)):  # the bed is 4 deg stiffer / 3 deg looser than told
        bed = LumpyBed(rng, math.radians(static_deg), math.radians(drop_deg), **(IKA if scale == "ika" else BALANCE))
        ctrl = make_controller("shaping", target, scale, granular_model(), law="granular")
        poured, elapsed, cmd = run_pour(ctrl, bed)
        assert cmd.done and cmd.phase == "done"
        assert bed.shaken_steps > 0
        bound = 1.0 if scale == "ika" else 0.015 * target
        assert abs(poured - target) <= bound, (target, poured)
        assert ctrl.reading_g == pytest.approx(poured, abs=1.0 if scale == "ika" else 0.05)  # it weighed what it poured
        assert elapsed < 45.0


def test_granular_mode_shakes_only_while_it_bursts():
    """Every burst is shaken; the waits for the late reading and the approach are not."""
    rng = np.random.default_rng(3)
    bed = LumpyBed(rng, math.radians(31.0), math.radians(3.5), **IKA)
    ctrl = make_controller("shaping", 25.0, "ika", granular_model(), law="granular")
    t, shaken_phases, before_bursts = 0.0, set(), None
    while t < 120.0:
        cmd = ctrl.update(t, bed.read(), t, bed.tilt)
        if cmd.done:
            break
        if cmd.shake:
            shaken_phases.add(cmd.phase)
            before_bursts = bed.avalanches if before_bursts is None else before_bursts
        bed.step(cmd.tilt_rate, 0.01, cmd.shake)
        t += 0.01
    assert shaken_phases == {"burst"}
    # the approach slides the bed inside the vessel (unshaken, nothing reaches the lip); after it, no avalanche
    assert len(ctrl.bursts) >= 2 and bed.avalanches == before_bursts


def test_without_the_shaking_the_same_pour_lands_a_lump_away():
    """On a bench where the shaking does nothing the bed avalanches: the error is a lump, not a digit."""
    errors = {}
    for deaf in (False, True):
        bed = LumpyBed(np.random.default_rng(4), math.radians(31.0), math.radians(4.0), deaf=deaf, **BALANCE)
        poured, _, _ = run_pour(make_controller("shaping", 12.0, "balance", granular_model(), law="granular"), bed)
        errors[deaf] = abs(poured - 12.0)
    assert errors[False] < 0.2 and errors[True] > 1.0, errors


def test_granular_mode_pours_a_small_target_on_the_coarse_scale():
    rng = np.random.default_rng(9)
    bed = LumpyBed(rng, math.radians(31.0), math.radians(3.5), **IKA)
    ctrl = make_controller("shaping", 3.0, "ika", granular_model(), law="granular")
    poured, _, cmd = run_pour(ctrl, bed)
    assert cmd.done and abs(poured - 3.0) <= 1.0 and cmd.reading_g >= 2.0


def test_pd_runs_through_lumps_the_granular_mode_meters():
    rng = np.random.default_rng(2)
    target = 20.0
    static, drop = math.radians(31.0), math.radians(3.0)
    model = granular_model()
    pd = make_controller("pd", target, "ika", model)
    pd_poured, _, _ = run_pour(pd, LumpyBed(rng, static, drop))
    sh_poured, _, _ = run_pour(
        make_controller("shaping", target, "ika", model, law="granular"), LumpyBed(rng, static, drop)
    )
    assert pd_poured - target > 5.0  # it tilts on for the 3 s the scale is late
    assert abs(sh_poured - target) <= 1.0


@pytest.mark.parametrize("delay", [2.0, 5.0])
def test_the_shaping_controller_measures_a_scale_delay_it_was_not_told(delay):
    """Told only the IKA's datasheet (about 3 s), on a scale 2 s or 5 s late: it measures the delay from the
    readings (the filter's lag adds to it) and lands within the scale's digit."""
    for target in (10.0, 40.0):
        # a draw of each pour's own (shared, the 40 g bench was whatever the 10 g pour's readings left of the stream)
        rng = np.random.default_rng(int(delay * 10) + int(target))
        bench = DelayedScalePour(rng, fill_ml=150.0 + rng.uniform(-4, 4), delay=delay, tau=0.4)
        ctrl = make_controller("shaping", target, "ika", TiltVolumeModel(0.035, 0.095, 150.0))
        assert ctrl.delay.value == 3.0 and not ctrl.delay.known
        poured, elapsed, cmd = run_pour(ctrl, bench)
        assert cmd.done and abs(poured - target) <= 1.0, (target, poured)
        assert ctrl.delay.known and delay - 0.2 <= ctrl.delay.value <= delay + 0.9, ctrl.delay.value
        assert elapsed < 75.0


@pytest.mark.parametrize("delay", [2.0, 5.0])
def test_the_granular_mode_waits_out_a_delay_it_was_not_told(delay):
    """The granular mode has no flow law to fit: it judges each burst once its rise has had the time the first
    rise bounds the delay by; on a 5 s scale it must not take a reading that is still rising for settled."""
    rng = np.random.default_rng(int(delay))
    bed = LumpyBed(rng, math.radians(31.0), math.radians(3.5), delay=delay, resolution=1.0, noise=0.3, tau=0.4)
    ctrl = make_controller("shaping", 25.0, "ika", granular_model(), law="granular")
    poured, _, cmd = run_pour(ctrl, bed, limit=150.0)
    assert cmd.done and abs(poured - 25.0) <= 1.0, poured
    assert ctrl.delay.known and delay <= ctrl.delay.value <= delay + 2.0, ctrl.delay.value


def test_a_stored_calibration_is_the_starting_point_and_the_pour_still_measures():
    profile = ScaleProfile.for_device("ika", {"delay_s": 4.5})
    assert profile.calibrated and profile.delay_s == 4.5 and profile.delay_max_s >= 6.0
    rng = np.random.default_rng(7)
    bench = DelayedScalePour(rng, delay=4.5, tau=0.4)
    ctrl = make_controller("shaping", 20.0, profile, TiltVolumeModel(0.035, 0.095, 150.0))
    assert ctrl.delay.known and ctrl.delay.value == 4.5
    poured, _, cmd = run_pour(ctrl, bench)
    assert cmd.done and abs(poured - 20.0) <= 1.0
    with pytest.raises(ValueError, match="not a delay"):
        ScaleProfile.for_device("ika", {"delay_s": -1.0})


def test_nothing_in_the_controllers_comes_from_the_simulator():
    """chembt.control imports nothing of chembt.sim (the flow law and the scale's delay are its own)."""
    import ast

    import chembt.control

    folder = Path(chembt.control.__file__).parent
    for path in folder.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n == "chembt.sim" or n.startswith("chembt.sim.") for n in names), (path.name, names)


class ClingingRemnant(LumpyBed):
    """A bed whose last grams cling to the glass: past the tilt at which the geometry has let all but
    ``clinging_g`` go, those leave only while the vessel is shaken, a share ``knock`` of them a second."""

    def __init__(self, rng, static, drop, clinging_g, knock=0.15, **kw):
        super().__init__(rng, static, drop, **kw)
        self.clinging_g, self.knock = clinging_g, knock

    def outflow(self, dt: float) -> None:
        free = self.volume * self.density - self.clinging_g
        if free > 1e-9:
            super().outflow(dt)
            if self.volume * self.density >= self.clinging_g:
                return
        if self.shaking and self.tilt > 1.2:
            dv = self.clinging_g * self.knock * dt
            self.clinging_g -= dv
            self.volume -= dv / self.density
            self.poured += dv


def test_a_nearly_emptied_stock_is_tapped_at_the_tilt_limit_until_the_target():
    """50 g from a 56 g stock whose last grams cling: at the tilt limit the controller shakes in place (taps)
    instead of giving up, until the reading is at the target; a stock that gives nothing more is left."""
    rng = np.random.default_rng(5)
    model = granular_model(fill_g=56.0)
    bed = ClingingRemnant(rng, math.radians(31.0), math.radians(3.5), clinging_g=12.0, fill_g=56.0, **BALANCE)
    ctrl = make_controller("shaping", 50.0, "balance", model, law="granular", max_tilt=1.9)
    poured, _, cmd = run_pour(ctrl, bed, limit=150.0)
    assert ctrl.taps >= 1 and cmd.done
    assert abs(poured - 50.0) <= 0.75, poured
    # all of it clinging and nothing knocked loose: it taps a few times, then stops short, upright
    deaf = ClingingRemnant(
        rng, math.radians(31.0), math.radians(3.5), clinging_g=12.0, knock=0.0, fill_g=56.0, **BALANCE
    )
    ctrl = make_controller("shaping", 50.0, "balance", model, law="granular", max_tilt=1.9)
    poured, _, cmd = run_pour(ctrl, deaf, limit=150.0)
    assert cmd.done and ctrl.empty_taps >= ctrl.params.max_empty_taps and poured < 46.0
