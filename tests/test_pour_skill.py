"""The pour skill on the simulated lab: it reads only the scale, lands near the target, returns the wrist."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import py_trees
import pytest

from chembt.bt.decorators import Retry
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.control.pouring import PourCommand
from chembt.errors import DeviceError, InputError
from chembt.resources import tree_file
from chembt.sim import SimBackend
from skills.pour import Pour

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tools.eval_pouring import hold_over  # noqa: E402

LAB = tree_file("labs/paper_lab.yaml")


def tick(backend, skill, limit=160.0):
    skill.setup()
    start = backend.clock.now()
    while True:
        skill.tick_once()
        if skill.status != py_trees.common.Status.RUNNING:
            return skill.status
        backend.step(0.01)
        assert backend.clock.now() - start < limit


def held_over_the_tared_dish(backend, source: str) -> float:
    """The source held over the dish, the hotplate's scale tared and settled; the pour direction."""
    direction = hold_over(backend, source, "dish")
    backend.devices["hotplate"].tare()
    backend.step(4.0)
    return direction


@pytest.mark.parametrize("controller", ["shaping", "pd"])
def test_pour_water_into_the_dish_on_the_late_ika_scale(controller):
    clear_blackboard()
    target = 15.0
    with SimBackend(LAB, seed=1) as b:
        direction = held_over_the_tared_dish(b, "water_beaker")
        q_start = b.arm.joint_state().positions.copy()
        before = b.truth.contents("dish")["mass_g"]
        skill = Pour(
            "pour",
            {
                "vessel": "water_beaker",
                "target": "dish",
                "target_g": target,
                "controller": controller,
                "pour_direction": direction,
            },
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        assert tick(b, skill) == py_trees.common.Status.SUCCESS
        b.step(3.0)
        poured = b.truth.contents("dish")["mass_g"] - before
        assert np.allclose(b.arm.joint_state().positions, q_start, atol=3e-3)  # the wrist is back
        spilled = b.truth.spilled_total_g()
        storage = py_trees.blackboard.Blackboard.storage
        last = storage["/pours/last"]
        assert last["target"] == "dish" and last["reagent"] == "water"
        assert storage["/fill"]["water_beaker"] == pytest.approx(150.0 - last["reading_g"] / 0.9982, abs=1e-6)
    if controller == "shaping":
        assert abs(poured - target) < 1.0, poured
        assert spilled < 0.2
    else:
        assert poured + spilled - target > 2.0, poured  # the late scale lets the baseline run on (and overflow)


def test_pour_arguments_and_context_errors_name_the_skill_and_parameter():
    clear_blackboard()
    with pytest.raises(InputError, match="skill pour.*controller"):
        Pour("pour", {"vessel": "water_beaker", "target": "dish", "target_g": 5.0, "controller": "bang"})
    with pytest.raises(InputError, match="target_g"):
        Pour("pour", {"vessel": "water_beaker", "target": "dish", "target_g": -3.0})
    skill = Pour("pour", {"vessel": "water_beaker", "target": "dish", "target_g": 5.0}, SkillContext())
    with pytest.raises(DeviceError, match="lab layout and the robot"):
        skill.setup()  # before the first tick, not at its start


def test_a_pour_that_runs_out_of_time_fails_naming_what_was_read():
    """2 g of alum with 3 s to do it: the 1 g scale, 3 s late, has shown nothing; the pour fails, it does not pass with 0 g."""
    clear_blackboard()
    with SimBackend(LAB, seed=0) as b:
        direction = held_over_the_tared_dish(b, "alum_beaker")
        skill = Pour(
            "pour",
            {
                "vessel": "alum_beaker",
                "target": "dish",
                "target_g": 2.0,
                "pour_direction": direction,
                "time_limit_s": 3.0,
            },
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        status = tick(b, skill)
        read = py_trees.blackboard.Blackboard.storage["/pours/last"]["reading_g"]
    assert read < 2.0 - 0.3 and status == py_trees.common.Status.FAILURE
    assert "gave up after 3 s at 0.00 g" in skill.feedback_message


def test_salt_is_poured_shaken_and_lands_within_a_digit():
    """Salt avalanches in lumps of grams when still; the skill shakes the hand during each burst, so it trickles
    instead, lands within the IKA's digit and reports what it weighed; the arm ends where it started."""
    clear_blackboard()
    target = 15.0
    with SimBackend(LAB, seed=1) as b:
        direction = held_over_the_tared_dish(b, "nacl_beaker")
        before = b.truth.contents("dish")["mass_g"]
        skill = Pour(
            "pour",
            {"vessel": "nacl_beaker", "target": "dish", "target_g": target, "pour_direction": direction},
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        q0 = np.array(b.arm.joint_state().positions)
        assert tick(b, skill) == py_trees.common.Status.SUCCESS
        b.step(3.0)
        poured = b.truth.contents("dish")["mass_g"] - before
        q1 = np.array(b.arm.joint_state().positions)
    ctrl = skill.controller
    assert ctrl.params.__class__.__name__ == "GranularParams" and len(ctrl.bursts) >= 2
    assert abs(poured - target) <= 1.0, poured
    assert np.abs(q1 - q0).max() <= 0.003  # the shaking's leftovers were taken back too
    read = py_trees.blackboard.Blackboard.storage["/pours/last"]["reading_g"]
    assert read == pytest.approx(poured, abs=1.0)  # the 1 g scale's reading is what the procedure goes on with


class _StopsAtOnce:
    """A controller double that declares itself done at once, having read nothing."""

    def update(self, t, value, stamp, tilt):
        return PourCommand(0.0, True, "done", 0.0, 0.0)


@pytest.mark.parametrize("increment", [False, True])
def test_a_pour_the_controller_stops_short_fails_unless_it_is_a_procedures_increment(increment, monkeypatch):
    """A step's own mass not poured is a failed step; an increment that poured too little is not (the next look
    weighs the water by difference and asks again): one short 1 g increment used to abort a whole run."""
    import skills.pour as pour_module

    clear_blackboard()
    monkeypatch.setattr(pour_module, "make_controller", lambda *a, **k: _StopsAtOnce())
    with SimBackend(LAB, seed=0) as b:
        direction = held_over_the_tared_dish(b, "water_beaker")
        if increment:
            py_trees.blackboard.Blackboard.storage["/procedure/next_increment"] = {
                "vessel": "dish",
                "reagent": "water",
                "g": 1.0,
            }
        skill = Pour(
            "pour",
            {"vessel": "water_beaker", "target": "dish", "target_g": 4.0, "pour_direction": direction},
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        status = tick(b, skill)
    if increment:
        assert status == py_trees.common.Status.SUCCESS and "the controller stopped short" in skill.feedback_message
        assert skill.mass_g == 1.0
    else:
        assert status == py_trees.common.Status.FAILURE
        assert "the controller stopped at 0.00 of 4.00 g read" in skill.feedback_message


class _NeverDone:
    """A controller double that holds the vessel still and never declares itself done (the pour times out)."""

    def update(self, t, value, stamp, tilt):
        return PourCommand(0.0, False, "waiting", 0.0, 0.0)


def test_a_timed_out_pour_does_not_fail_the_next_run_of_the_same_node(monkeypatch):
    """Per-run state is reset at every start: a pour node that gave up once (a loop round, an attempt) pours
    again the next time it runs; the time-out of its first run used to fail every later run of that node."""
    import skills.pour as pour_module

    clear_blackboard()
    controllers = iter([_NeverDone(), _StopsAtOnce()])
    monkeypatch.setattr(pour_module, "make_controller", lambda *a, **k: next(controllers))
    with SimBackend(LAB, seed=0) as b:
        direction = held_over_the_tared_dish(b, "water_beaker")
        py_trees.blackboard.Blackboard.storage["/procedure/next_increment"] = {
            "vessel": "dish",
            "reagent": "water",
            "g": 1.0,
        }
        context = SkillContext(backend=b, robot=b.robot, lab=b.lab)
        skill = Pour(
            "pour",
            {
                "vessel": "water_beaker",
                "target": "dish",
                "target_g": 4.0,
                "pour_direction": direction,
                "time_limit_s": 2.0,
            },
            context,
        )
        node = Retry("retry", skill, context, attempts=2)
        status = tick(b, node)
    assert skill.runs == 2, "the first run should have timed out, the second poured"
    assert status == py_trees.common.Status.SUCCESS, skill.feedback_message


class _TiltsOn:
    """A controller double that tilts on and is never done, its reading already at the target (a late scale
    caught up while the wrist met its limit)."""

    def __init__(self, reading_g: float):
        self.reading_g = reading_g

    def update(self, t, value, stamp, tilt):
        return PourCommand(0.6, False, "burst", self.reading_g, self.reading_g)


def test_a_pour_that_has_reached_its_target_at_the_wrists_limit_is_done(monkeypatch):
    """The wrist at its limit with the target read is a finished pour, not a fault (it used to abort the run:
    'the wrist (servo_joint) is at its limit at 1.95 rad of tilt with 50.00 of 50.00 g read')."""
    import skills.pour as pour_module

    clear_blackboard()
    monkeypatch.setattr(pour_module, "make_controller", lambda *a, **k: _TiltsOn(5.0))
    with SimBackend(LAB, seed=0) as b:
        direction = held_over_the_tared_dish(b, "nacl_beaker")
        skill = Pour(
            "pour",
            {"vessel": "nacl_beaker", "target": "dish", "target_g": 5.0, "pour_direction": direction},
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        q0 = np.array(b.arm.joint_state().positions)
        status = tick(b, skill)
        q1 = np.array(b.arm.joint_state().positions)
    assert status == py_trees.common.Status.SUCCESS, skill.feedback_message
    assert "poured 5.00 g" in skill.feedback_message
    assert np.abs(q1 - q0).max() <= 0.003  # and the wrist is back


def test_most_of_a_sucrose_stock_is_poured():
    """50 g of sucrose from its 60 g stock (the layout's, 59-61 g drawn), as a new user would ask: the pour
    follows the stock down to the tilt it takes and lands on the target (the controller is told the wrist's
    limit and taps there)."""
    clear_blackboard()
    with SimBackend(LAB, seed=3) as b:
        direction = held_over_the_tared_dish(b, "sucrose_beaker")
        before = b.truth.contents("dish")["mass_g"]
        skill = Pour(
            "pour",
            {"vessel": "sucrose_beaker", "target": "dish", "target_g": 50.0, "pour_direction": direction},
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        status = tick(b, skill, limit=200.0)
        b.step(3.0)
        poured = b.truth.contents("dish")["mass_g"] - before
    assert status == py_trees.common.Status.SUCCESS, skill.feedback_message
    assert abs(poured - 50.0) <= 1.5, poured
    assert skill.controller.params.max_tilt <= 2.3


def test_the_layouts_scale_calibration_is_the_controllers_starting_point(tmp_path, monkeypatch):
    """``devices: - id: hotplate ... calibration: {delay: 4.2 s}`` (measured once on this bench) reaches the
    controller as its starting delay; without it the controller starts from the IKA's datasheet."""
    import yaml

    import skills.pour as pour_module

    data = yaml.safe_load(LAB.read_text(encoding="utf-8"))
    next(d for d in data["devices"] if d["id"] == "hotplate")["calibration"] = {"delay": "4.2 s"}
    lab = tmp_path / "lab.yaml"
    lab.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    profiles = []

    def recording(kind, target_g, scale, model=None, **params):
        profiles.append(scale)
        return _StopsAtOnce()

    monkeypatch.setattr(pour_module, "make_controller", recording)
    for path in (lab, LAB):
        clear_blackboard()
        with SimBackend(path, seed=0) as b:
            skill = Pour(
                "pour",
                {"vessel": "water_beaker", "target": "dish", "target_g": 4.0, "pour_direction": -1},
                SkillContext(backend=b, robot=b.robot, lab=b.lab),
            )
            skill.setup()
            skill.initialise()
    assert profiles[0].calibrated and profiles[0].delay_s == 4.2
    assert not profiles[1].calibrated and profiles[1].delay_s == 3.0


def test_the_next_pour_onto_a_scale_starts_from_the_delay_the_last_one_measured(monkeypatch):
    """A pour that finds the scale's delay leaves it on /scales/delay_s; the next pour onto that scale starts
    from it (calibrated) instead of probing dry and waiting out the longest delay after each probe."""
    import skills.pour as pour_module

    clear_blackboard()
    with SimBackend(LAB, seed=1) as b:
        direction = held_over_the_tared_dish(b, "water_beaker")
        args = {"vessel": "water_beaker", "target": "dish", "target_g": 15.0, "pour_direction": direction}
        first = Pour("pour", args, SkillContext(backend=b, robot=b.robot, lab=b.lab))
        assert tick(b, first) == py_trees.common.Status.SUCCESS
        assert first.controller.delay.estimates  # measured from its readings
        measured = py_trees.blackboard.Blackboard.storage["/scales/delay_s"]["hotplate"]
        assert measured == pytest.approx(first.controller.delay.value) and 1.0 <= measured <= 6.0
        profiles = []

        def recording(kind, target_g, scale, model=None, **params):
            profiles.append(scale)
            return _StopsAtOnce()

        monkeypatch.setattr(pour_module, "make_controller", recording)
        second = Pour("pour", args | {"target_g": 3.0}, SkillContext(backend=b, robot=b.robot, lab=b.lab))
        second.setup()
        second.initialise()
    assert profiles[0].calibrated and profiles[0].delay_s == pytest.approx(measured)


def test_a_powders_pour_follows_its_offsets_and_comes_back_to_where_it_started():
    """The planner's offsets (PourSampler.landing_offsets) move the hand with the tilt so that a powder falls a short
    way onto the target; here 12 mm lower from the first tilt on. The wrist waits while the hand gets
    there, the hand is back at the pour pose before the vessel turns upright, and the arm ends where it started."""
    clear_blackboard()
    with SimBackend(LAB, seed=1) as b:
        direction = held_over_the_tared_dish(b, "nacl_beaker")
        skill = Pour(
            "pour",
            {
                "vessel": "nacl_beaker",
                "target": "dish",
                "target_g": 5.0,
                "pour_direction": direction,
                "offsets": [[0.0, 0.0, 0.0, -0.012], [2.3, 0.0, 0.0, -0.012]],
            },
            SkillContext(backend=b, robot=b.robot, lab=b.lab),
        )
        q0 = np.array(b.arm.joint_state().positions)
        z0 = b.robot.fk(q0, "tcp")[2, 3]
        skill.setup()
        lowest, flowing_at = 0.0, []
        while True:
            skill.tick_once()
            if skill.status != py_trees.common.Status.RUNNING:
                break
            b.step(0.01)
            q = np.array(b.arm.joint_state().positions)
            dz = b.robot.fk(q, "tcp")[2, 3] - z0
            lowest = min(lowest, dz)
            if skill.tilt(q) > 1.2:
                flowing_at.append(dz)
            assert b.clock.now() < 160.0
        q1 = np.array(b.arm.joint_state().positions)
    assert skill.status == py_trees.common.Status.SUCCESS
    assert lowest == pytest.approx(-0.012, abs=0.002)
    assert flowing_at and max(abs(dz + 0.012) for dz in flowing_at[len(flowing_at) // 4 :]) < 0.003
    assert np.abs(q1 - q0).max() <= 0.003
