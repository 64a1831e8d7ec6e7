"""A user's mistake is an InputError found at compile time (exit 2, naming the step and the skill), not a
DeviceError half-way through a run: a pour onto no scale, beyond a vessel's capacity, more than the source
holds, an observation of a dish whose solute nobody can know."""

from __future__ import annotations

import json

import pytest

from chembt.bt.clock import SimClock
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord, read_events
from chembt.bt.skill import SkillContext
from chembt.cli import main
from chembt.errors import DeviceError, InputError
from chembt.robots import load_robot
from chembt.testing.fakes import FakeBackend
from skills.pour import Pour


def write_plan(path, *items):
    plan = {
        "experiment": "checks",
        "lab": "paper_lab",
        "robot": "panda8",
        "seed": 0,
        "goals": [
            {
                "step": 0,
                "description": "the step",
                "items": [{"type": "action", "name": n, "args": a} for n, a in items],
            }
        ],
    }
    path.write_text(json.dumps(plan))
    return str(path)


POUR = {"vessel": "water_beaker", "target": "dish", "scale": "hotplate"}


@pytest.mark.parametrize(
    "items, expected",
    [
        (
            [("pour", POUR | {"target_g": 100.0})],
            "skill pour: 100 g of water (100.2 mL) into dish (holding 0.0 mL) is beyond its capacity of 70 mL",
        ),
        (
            [("pour", {"vessel": "water_beaker", "target": "nacl_beaker", "target_g": 5.0})],
            "skill pour: nacl_beaker stands on table, which is not a scale, so nothing can weigh what is poured (scales: hotplate, balance)",
        ),
        ([("pour", POUR | {"scale": "balance", "target_g": 5.0})], None),  # the balance is a scale: fine
        (
            [("pour", {"vessel": "nacl_beaker", "target": "dish", "target_g": 80.0})],
            "asks for 80 g of nacl but nacl_beaker holds 60 g",
        ),
        ([("pour", POUR)], "give target_g or target_ml"),
        (
            [("observe_turbidity", {"vessel": "dish"})],
            "which solute is in dish? (none poured, none in the layout: give solute)",
        ),
    ],
)
def test_a_users_mistake_exits_2_before_anything_moves(tmp_path, capsys, items, expected):
    plan = write_plan(tmp_path / "plan.json", *items)
    code = main(["tree", plan])
    err = capsys.readouterr().err
    if expected is None:
        assert code == 0, err
        return
    assert code == 2 and "Traceback" not in err
    assert "plan.json: step 0 (the step), item 1" in err and expected in err
    assert main(["run", plan, "--record", str(tmp_path / "rec"), "--no-perception"]) == 2
    err = capsys.readouterr().err
    assert expected in err and not (tmp_path / "rec" / "summary.json").exists()  # refused before the run


def test_the_plans_earlier_pours_count(tmp_path, capsys):
    """Two pours of 40 g of water each into the 70 mL dish: the second is beyond its capacity; four of 40 g from
    the 150 mL water beaker: the fourth asks for more than is left."""
    plan = write_plan(
        tmp_path / "plan.json", ("pour", POUR | {"target_g": 40.0}), ("pour", POUR | {"target_g": "40 g"})
    )
    assert main(["tree", plan]) == 2
    err = capsys.readouterr().err
    assert (
        "item 2: skill pour: 40 g of water (40.1 mL) into dish (holding 40.1 mL) is beyond its capacity of 70 mL" in err
    )
    assert "item 1" not in err
    into_beaker = {"vessel": "water_beaker", "target": "sucrose_beaker", "scale": "balance", "target_g": 40.0}
    plan = write_plan(tmp_path / "plan.json", *[("pour", into_beaker)] * 4)
    assert main(["tree", plan]) == 2
    assert "item 4: skill pour: asks for 40 g of water but water_beaker holds 29.73 g" in capsys.readouterr().err


def test_a_target_the_plan_set_down_elsewhere_is_not_judged_by_where_the_layout_puts_it(tmp_path, capsys):
    place = {"vessel": "nacl_beaker", "pose": [0.5, 0.3, 0.08]}  # onto the balance
    plan = write_plan(
        tmp_path / "plan.json",
        ("place", place),
        ("pour", {"vessel": "water_beaker", "target": "nacl_beaker", "target_g": 5.0}),
    )
    assert main(["tree", plan]) == 0, capsys.readouterr().err


def test_a_solute_poured_in_earlier_in_the_plan_is_known(tmp_path, capsys):
    plan = write_plan(
        tmp_path / "plan.json",
        ("pour", {"vessel": "nacl_beaker", "target": "dish", "target_g": 5.0}),
        ("observe_turbidity", {"vessel": "dish"}),
    )
    assert main(["tree", plan]) == 0, capsys.readouterr().err


def test_a_tree_built_by_hand_is_checked_in_setup_before_the_first_tick(chembt_lab, tmp_path):
    """Without the compiler, the executive's tree.setup() runs the same checks: no tick, no device command."""
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=chembt_lab, robot=load_robot("panda8"))
    root = Pour("pour", POUR | {"target_g": 100.0}, context)
    with pytest.raises(InputError, match=r"skill pour: pour.*beyond its capacity"):
        Executive(root, context, SimClock(backend), RunRecord(tmp_path / "rec")).run()
    kinds = [e["kind"] for e in read_events(tmp_path / "rec")]
    assert "setup_failed" in kinds and "run_start" not in kinds and "command" not in kinds


def test_a_pour_without_the_robot_model_is_refused_in_setup(chembt_lab, tmp_path):
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=chembt_lab)
    with pytest.raises(DeviceError, match="needs the lab layout and the robot model"):
        Executive(
            Pour("pour", POUR | {"target_g": 5.0}, context), context, SimClock(backend), RunRecord(tmp_path / "rec")
        ).run()
    (failed,) = [e for e in read_events(tmp_path / "rec") if e["kind"] == "setup_failed"]
    assert "robot model" in failed["problems"][0]
