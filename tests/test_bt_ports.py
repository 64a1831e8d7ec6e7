"""Ports are the one contract: typed inputs and outputs with default keys, remapped per node by the compiler."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from chembt.bt.belief import SCENE_PORT, SceneBelief, current
from chembt.bt.clock import SimClock
from chembt.bt.compiler import Compiler, to_btcpp_xml
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord
from chembt.bt.registry import discover
from chembt.bt.skill import Param, Port, Skill, SkillContext, SkillManifest, clear_blackboard, result_port
from chembt.errors import InputError
from chembt.plan import Action, Goal, Plan
from chembt.resources import tree_file
from chembt.sim import SimBackend
from chembt.testing.fakes import FakeBackend
from chembt.world.layout import load_lab

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from tools.eval_pouring import hold_over  # noqa: E402


class Count(Skill):
    """Adds one to its ``count`` port and reports the total."""

    manifest = SkillManifest(
        name="count",
        description="count",
        parameters={"by": Param("integer", "step", default=1)},
        inputs={"count": Port("/count", int, "the count so far")},
        outputs={"count": Port("/count", int), "total": result_port("total", int)},
    )

    def update(self) -> Status:
        total = (self.get("count") or 0) + self.args["by"]
        self.set("count", total)
        self.result("total", total)
        return Status.SUCCESS


def test_ports_bind_to_their_default_keys_and_remap_per_node():
    clear_blackboard()
    a = Count("a")
    b = Count("b", remap={"count": "{b_count}"})
    assert a.ports == {"count": "/count", "total": "/results/total"}
    assert b.key("count") == "/b_count"  # BT.CPP's {key}, made absolute
    for node in (a, b, b):
        node.tick_once()
    storage = py_trees.blackboard.Blackboard.storage
    assert storage["/count"] == 1 and storage["/b_count"] == 2


def test_a_remap_of_an_unknown_port_and_a_value_of_the_wrong_type_name_the_port():
    with pytest.raises(InputError, match="skill count.*remaps unknown port 'cuont'.*ports: count, total"):
        Count("a", remap={"cuont": "/x"})
    clear_blackboard()
    node = Count("a")
    with pytest.raises(TypeError, match="port 'count' takes int, got str"):
        node.set("count", "three")
    with pytest.raises(KeyError, match="no input port 'total'"):
        node.get("total")


def test_reads_and_writes_tuples_still_work_with_a_warning_that_says_what_to_change():
    with pytest.warns(DeprecationWarning, match=r"reads=\.\.\., writes=\.\.\.\) is deprecated.*inputs=.*Port"):
        manifest = SkillManifest(name="old", description="old", reads=("/a/b",), writes=("/results/x",))
    assert manifest.inputs == {"a_b": Port("/a/b")} and manifest.outputs == {"results_x": Port("/results/x")}


def test_a_port_may_not_share_its_name_with_a_parameter():
    """In BT.CPP both are attributes of the node: port="{key}" would read as the parameter's value."""
    with pytest.raises(ValueError, match=r"skill clash: ports and parameters share the names \['vessel'\]"):
        SkillManifest(
            name="clash", description="", parameters={"vessel": Param("vessel")}, inputs={"vessel": Port("/v")}
        )
    for entry in discover().entries.values():  # the built-in skills keep them apart
        assert not set(entry.cls.manifest.ports) & set(entry.cls.manifest.parameters), entry.name


def test_the_btcpp_export_declares_ports_and_shows_a_remap():
    registry = discover()
    registry.add(Count, package="test")
    compiler = Compiler(SkillContext(), registry)
    node = compiler.action_node(Action("count", {}, remap={"count": "step1/count"}))
    xml = to_btcpp_xml(node)
    assert 'count="{step1/count}"' in xml
    assert '<output_port name="total" default="{results/total}" type="int"' in xml


LAB = tree_file("labs/paper_lab.yaml")


def test_two_pours_in_one_tree_share_no_key_when_the_compiler_remaps_them():
    """Each pour writes its own record under its own key; what they share on purpose (the fill, the totals) is shared."""
    clear_blackboard()
    with SimBackend(LAB, seed=1) as b:
        direction = hold_over(b, "water_beaker", "dish")
        b.devices["hotplate"].tare()
        b.step(4.0)
        context = SkillContext(backend=b, robot=b.robot, lab=b.lab)
        pour = {"vessel": "water_beaker", "target": "dish", "pour_direction": direction, "scale": "hotplate"}
        plan = Plan(
            "two pours",
            "paper_lab",
            "panda8",
            0,
            [
                Goal(
                    0,
                    "pour twice",
                    [
                        Action("pour", pour | {"target_g": 4.0}, remap={"pours_last": "/step1/pour"}),
                        Action("pour", pour | {"target_g": 6.0}, remap={"pours_last": "/step2/pour"}),
                    ],
                )
            ],
        )
        root = Compiler(context).compile(plan)
        outcome = Executive(root, context, SimClock(b), RunRecord(None), experiment=plan.experiment).run()
        storage = py_trees.blackboard.Blackboard.storage
        first, second = storage["/step1/pour"], storage["/step2/pour"]
    assert outcome.outcome == "done", outcome.reason
    assert "/pours/last" not in storage
    assert (first["target_g"], second["target_g"]) == (4.0, 6.0)
    assert storage["/pours/total"][("dish", "water")] == pytest.approx(first["reading_g"] + second["reading_g"])
    assert storage["/fill"]["water_beaker"] == pytest.approx(
        150.0 - (first["reading_g"] + second["reading_g"]) / 0.9982, abs=1e-6
    )


class Look(Skill):
    """Believes the vessel seen where ``x`` says (a stand-in for perception writing the belief)."""

    manifest = SkillManifest(
        name="look",
        description="look",
        parameters={"vessel": Param("vessel"), "x": Param("length")},
        inputs={"scene": SCENE_PORT},
        outputs={"scene": SCENE_PORT},
    )

    def update(self) -> Status:
        scene = self.get("scene")
        pose = scene.pose(self.args["vessel"])
        pose[0, 3] = self.args["x"]
        scene.believe(self.args["vessel"], pose, self.now(), "perception")
        return Status.SUCCESS


def test_the_executive_installs_the_layout_belief_and_skills_update_it_through_their_port(tmp_path):
    clear_blackboard()
    lab = load_lab(LAB)
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=lab)
    root = Look("look", {"vessel": "dish", "x": "0.5 m"}, context)
    Executive(root, context, SimClock(backend), RunRecord(None)).run()
    belief = current()
    assert isinstance(belief, SceneBelief)
    assert belief.source("dish") == "perception" and belief.pose("dish")[0, 3] == 0.5
    assert belief.source("water_beaker") == "layout" and np.allclose(
        belief.pose("water_beaker"), lab.vessels["water_beaker"].pose
    )
    assert belief.to_json()["vessels"]["dish"]["source"] == "perception"
    seen = SceneBelief.from_lab(lab)
    seen.believe("water_beaker", lab.vessels["water_beaker"].pose, 0.0, "perception")  # a look-around's, say
    root = Look("look", {"vessel": "dish", "x": "0.45 m"}, context)
    Executive(root, context, SimClock(backend), RunRecord(None), belief=seen).run()
    assert current() is seen and seen.source("water_beaker") == "perception" and seen.pose("dish")[0, 3] == 0.45


def test_a_belief_says_when_and_whence_and_refuses_what_is_not_a_pose():
    belief = SceneBelief()
    seen = belief.believe("dish", np.eye(4), 12.5, "perception")
    assert (seen.time_s, seen.source) == (12.5, "perception") and belief.pose("dish") is not seen.pose  # a copy
    with pytest.raises(ValueError, match="unknown belief source 'guess'"):
        belief.believe("dish", np.eye(4), 13.0, "guess")
    with pytest.raises(ValueError, match="finite 4x4"):
        belief.believe("dish", [0.1, 0.2, 0.3], 13.0, "placed")
    belief.hold("dish", np.eye(4), 14.0)
    assert belief.holding("water_beaker") is None and belief.holding().vessel == "dish"
    assert belief.release("water_beaker") is None and belief.release().source == "grasp" and belief.held is None
