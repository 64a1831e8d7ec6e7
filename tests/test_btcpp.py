"""BT.CPP trees you can run: hand-written trees under trees/, errors at file:line, ports remapped, round trips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import py_trees
import pytest

from chembt.bt.btcpp import is_btcpp, load_tree, loads_tree
from chembt.bt.clock import SimClock
from chembt.bt.compiler import compile_plan, to_btcpp_xml
from chembt.bt.decorators import RefineBeforeGrasp, RepeatUntil, Retry, Timeout
from chembt.bt.executive import Executive
from chembt.bt.record import RunRecord, read_events
from chembt.bt.skill import SkillContext, clear_blackboard
from chembt.cli import main
from chembt.errors import InputError
from chembt.plan import Action, Goal, Loop, Plan
from chembt.resources import tree_file
from chembt.testing.fakes import FakeBackend
from chembt.world.layout import load_lab

LAB = load_lab(tree_file("labs/paper_lab.yaml"))
ESTIMATED = Path(__file__).parent / "data" / "solubility_nacl_estimated.xdl"


def tree(body: str, main_tree: str = "t") -> str:
    return f'<root BTCPP_format="4" main_tree_to_execute="{main_tree}">\n  <BehaviorTree ID="t">\n{body}\n  </BehaviorTree>\n</root>\n'


def problems(text: str, name: str = "t.xml") -> list[str]:
    with pytest.raises(InputError) as caught:
        loads_tree(text, SkillContext(lab=LAB), name=name)
    return [str(d) for d in caught.value.diagnostics]


def test_the_hotplate_check_runs_in_simulation(tmp_path, capsys):
    """trees/hotplate_check.xml on the simulated lab: the bar spins at 300 rpm, the plate reaches 40 °C and holds."""
    assert is_btcpp(tree_file("hotplate_check.xml")) and not is_btcpp(tree_file("solubility_nacl.xdl"))
    assert main(["run", str(tree_file("hotplate_check.xml")), "--record", str(tmp_path / "rec")]) == 0
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["outcome"] == "done" and summary["experiment"] == "hotplate_check"
    events = read_events(tmp_path / "rec")
    commands = [e.get("command") for e in events if e["kind"] == "command"]
    assert "start_stirrer" in commands and "start_heater" in commands and "stop_heater" in commands
    done = {e["node"] for e in events if e["kind"] == "status" and e["status"] == "SUCCESS"}
    assert {"stir at 300 rpm", "heat the plate to 40 °C and hold", "heat-up within 30 min"} <= done
    assert "heat the plate to 40 °C and hold: done" in capsys.readouterr().out


def test_nodes_map_onto_py_trees_and_chembts_decorators():
    text = tree("""    <ReactiveSequence name="all">
      <Fallback name="either">
        <Inverter><wait duration_s="1 s"/></Inverter>
        <ForceSuccess><wait duration_s="2 min"/></ForceSuccess>
      </Fallback>
      <Parallel success_count="1"><wait duration_s="1"/><Action ID="wait" duration_s="1 h"/></Parallel>
      <Repeat num_cycles="3"><stir vessel="dish" speed_rpm="300 rpm" duration_s="1 s"/></Repeat>
      <RetryUntilSuccessful num_attempts="4"><Timeout msec="2500"><heat temperature_c="40 °C" active="false"/></Timeout></RetryUntilSuccessful>
      <RefineBeforeGrasp vessel="nacl_beaker"><pick vessel="nacl_beaker"/></RefineBeforeGrasp>
      <SubTree ID="other"/>
    </ReactiveSequence>""").replace(
        "</root>", '  <BehaviorTree ID="other"><wait duration_s="3 s"/></BehaviorTree>\n</root>'
    )
    root = loads_tree(text, SkillContext(lab=LAB)).root
    assert isinstance(root, py_trees.composites.Sequence) and not root.memory
    fallback, parallel, repeat, retry, refine, other = root.children
    assert isinstance(fallback, py_trees.composites.Selector) and fallback.memory
    assert isinstance(fallback.children[0], py_trees.decorators.Inverter)
    assert fallback.children[1].decorated.args["duration_s"] == 120.0
    assert isinstance(parallel.policy, py_trees.common.ParallelPolicy.SuccessOnOne)
    assert parallel.children[1].args["duration_s"] == 3600.0
    assert isinstance(repeat, py_trees.decorators.Repeat) and repeat.decorated.args["speed_rpm"] == 300.0
    assert isinstance(retry, Retry) and retry.attempts == 4 and isinstance(retry.decorated, Timeout)
    assert retry.decorated.duration_s == 2.5 and retry.decorated.decorated.args["temperature_c"] == 40.0
    assert isinstance(refine, RefineBeforeGrasp) and refine.vessel == "nacl_beaker"
    assert refine.decorated.plans_own_motion  # no planned motion given: the pick plans its own when it runs
    assert other.args["duration_s"] == 3.0


def test_every_problem_is_reported_at_its_file_line_and_column():
    text = tree("""    <Sequence>
      <levitate height="2 m"/>
      <stir vessel="dish" speed_rpm="fast"/>
      <stir vessel="dish" speed_rpm="300 °C"/>
      <stir vessel="bucket" colour="red"/>
      <heat temperature_c="{setpoint}"/>
      <RetryUntilSuccessful num_attempts="0"><wait duration_s="1"/></RetryUntilSuccessful>
      <Timeout><wait duration_s="1"/></Timeout>
      <SubTree ID="nowhere"/>
    </Sequence>""")
    found = problems(text)
    assert any(p.startswith("t.xml:4:7: unknown node ID 'levitate'") and "stir" in p for p in found)
    assert any(p.startswith("t.xml:5:27: ") and "'speed_rpm'" in p and "'fast'" in p for p in found)
    assert any(
        p.startswith("t.xml:6:27: ") and "speed_rpm" in p and "not a speed unit" in p for p in found
    )  # a bad unit
    assert any(p.startswith("t.xml:7:13: ") and "no vessel 'bucket'" in p for p in found)
    assert any(p.startswith("t.xml:7:29: ") and "no parameter 'colour'" in p for p in found)
    assert any(p.startswith("t.xml:8:13: ") and "{key} remaps a port" in p for p in found)
    assert any(p.startswith("t.xml:9:29: ") and "num_attempts: at least 1" in p for p in found)
    assert any(p.startswith("t.xml:10:7: ") and "needs msec=" in p for p in found)
    assert any(p.startswith("t.xml:11:16: ") and "'nowhere'" in p for p in found)
    assert len(found) == 9
    assert (
        "which tree runs"
        in problems(
            '<root BTCPP_format="4"><BehaviorTree ID="a"><wait duration_s="1"/></BehaviorTree>'
            '<BehaviorTree ID="b"><wait duration_s="1"/></BehaviorTree></root>'
        )[0]
    )
    assert "expected <root>" in problems("<Synthesis/>")[0]


def test_a_bad_tree_exits_2_from_the_command_line_before_anything_starts(tmp_path, capsys):
    path = tmp_path / "bad.xml"
    path.write_text(tree('    <stir vessel="dish" speed_rpm="3000 rpm"/>'))
    assert main(["run", str(path), "--record", str(tmp_path / "rec")]) == 2
    err = capsys.readouterr().err
    assert f"{path}:3:25: " in err and "above the maximum 1700 rpm" in err and "Traceback" not in err
    assert not (tmp_path / "rec").exists()


def test_a_port_is_remapped_with_braces():
    text = tree('    <observe_turbidity vessel="dish" procedure="none" history="{dish/history}"/>')
    node = loads_tree(text, SkillContext(lab=LAB)).root
    assert node.key("history") == "/dish/history" and node.key("weights") == "/procedure/weights"
    assert (
        "a port is bound to a blackboard key" in problems(tree('    <observe_turbidity vessel="dish" history="x"/>'))[0]
    )


def quick_plan() -> Plan:
    return Plan(
        "round trip",
        "paper_lab",
        "panda8",
        0,
        [
            Goal(
                0,
                "stir and heat",
                [
                    Action("stir", {"vessel": "dish", "speed_rpm": 250, "duration_s": 5}),
                    Action("heat", {"temperature_c": 30, "active": False}),
                    Action("wait", {"duration_s": 20}),
                ],
            ),
            Goal(1, "off", [Action("heat", {"off": True}), Action("stir", {"stop": True})]),
        ],
    )


def test_a_compiled_plan_exported_as_btcpp_loads_back_and_runs():
    clear_blackboard()
    backend = FakeBackend()
    context = SkillContext(backend=backend, lab=LAB)
    root = compile_plan(quick_plan(), context)
    text = to_btcpp_xml(root, tree_id="round_trip")
    loaded = loads_tree(text, context).root
    shape = [(type(n).__name__, n.name) for n in root.iterate()]
    assert [(type(n).__name__, n.name) for n in loaded.iterate()] == shape
    for a, b in zip(root.iterate(), loaded.iterate()):
        assert getattr(a, "args", None) == getattr(b, "args", None)
    outcome = Executive(loaded, context, SimClock(backend), RunRecord(None), experiment="round trip").run()
    assert outcome.outcome == "done", outcome.reason
    assert not backend.devices["hotplate"].stirring and outcome.sim_time_s >= 25.0


def test_a_loop_and_phased_skills_round_trip_as_subtrees():
    plan = Plan(
        "loop",
        "paper_lab",
        "panda8",
        0,
        [
            Goal(
                0,
                "until clear",
                [
                    Loop(
                        [Action("stir", {"vessel": "dish", "speed_rpm": 300, "duration_s": 30})],
                        Action("observe_turbidity", {"vessel": "dish", "procedure": "none", "frames": 2}),
                        max_iterations=5,
                    )
                ],
            )
        ],
    )
    root = compile_plan(plan, SkillContext(lab=LAB))
    text = to_btcpp_xml(root, tree_id="loop")
    assert '<SubTree ID="observe_turbidity.none"' in text and '<BehaviorTree ID="observe_turbidity.none">' in text
    assert "<Settle " in text and "<Capture " in text and "<JudgeChange " in text  # the phases, for Groot
    loaded = loads_tree(text, SkillContext(lab=LAB)).root
    (loop,) = loaded.children[0].children
    assert isinstance(loop, RepeatUntil) and loop.max_iterations == 5
    assert loop.until.args["frames"] == 2 and [c.name for c in loop.until.children] == [
        c.name for c in root.children[0].children[0].until.children
    ]


@pytest.mark.slow
def test_the_look_around_tree_finds_every_tagged_vessel(tmp_path):
    assert main(["run", str(tree_file("look_around.xml")), "--record", str(tmp_path / "rec")]) == 0
    events = read_events(tmp_path / "rec")
    (look,) = [e for e in events if e["kind"] == "look_around"]
    assert set(look["seen"]) == {vid for vid, v in LAB.vessels.items() if v.tag_id is not None} and not look["missing"]
    phases = [e["node"] for e in events if e["kind"] == "status" and e["status"] == "SUCCESS"]
    assert phases[:3] == ["look for 5 tags", "believe what was seen", "return to the start"]


@pytest.mark.slow
@pytest.mark.chembt_seed(0)
def test_the_beaker_is_moved_with_motions_planned_at_run_time(skill_context, sim_backend, tmp_path):
    from chembt.cli.run import make_perception, make_planner

    skill_context.planner = make_planner(skill_context.robot, LAB, seed=0)
    skill_context.perception = make_perception(sim_backend, LAB, skill_context.robot, skill_context.planner)
    loaded = load_tree(tree_file("move_beaker.xml"), skill_context)
    outcome = Executive(loaded.root, skill_context, SimClock(sim_backend), RunRecord(tmp_path / "rec")).run()
    assert outcome.outcome == "done", outcome.reason
    truth = sim_backend.truth
    assert truth.held_vessel() is None
    assert np.linalg.norm(truth.vessel_pose("nacl_beaker")[:2, 3] - [0.45, 0.05]) < 0.02  # set down at the spot
    events = read_events(tmp_path / "rec")
    planned = [e for e in events if e["kind"] == "motion_planned"]
    assert {e["skill"] for e in planned} == {"pick", "place"} and all(e["ok"] for e in planned)
    phases = {e["node"] for e in events if e["kind"] == "status" and e["status"] == "SUCCESS"}
    assert {"open the hand", "approach", "close and check the grasp", "lift", "descend", "release", "retreat"} <= phases


@pytest.mark.slow
def test_a_planned_experiment_exported_as_btcpp_runs_with_its_motions_planned_again(tmp_path, capsys):
    """chembt tree --format btcpp-xml of the NaCl experiment, then chembt run of that file: the trajectories
    are not in the file, so every pick, place and move plans its motion when it runs; the solubility comes out."""
    xml = tmp_path / "nacl.xml"
    # the experiment with the chemist's estimate: a few rounds (this test is about the export, not the blind search)
    assert main(["tree", str(ESTIMATED), "--format", "btcpp-xml", "--out", str(xml)]) == 0
    assert main(["run", str(xml), "--record", str(tmp_path / "rec"), "--max-sim-time", "7200"]) == 0
    summary = json.loads((tmp_path / "rec" / "summary.json").read_text())
    assert summary["outcome"] == "done"
    results = summary["results"]
    truth = summary["simulation"]["truth"]["solubility_g_per_100g"]  # the seed's sample, not the handbook
    assert results["solubility_g_per_100g"] == pytest.approx(truth, rel=0.10)
    planned = [e for e in read_events(tmp_path / "rec") if e["kind"] == "motion_planned"]
    assert {e["skill"] for e in planned} >= {"pick", "place", "constrained_move"} and all(e["ok"] for e in planned)


def test_a_move_given_only_its_goal_plans_its_motion_when_it_runs(tmp_path):
    """constrained_move with ``to`` and no trajectory: OMPL plans it from wherever the arm is when the node starts."""
    from chembt.cli.run import make_planner
    from chembt.robots import load_robot

    clear_blackboard()
    robot = load_robot("panda7")
    backend = FakeBackend()
    q0 = np.array([0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.8])
    backend.arm.q = q0.copy()
    goal = q0 + np.array([0.4, 0.1, 0.0, 0.2, 0.0, -0.1, 0.0])
    context = SkillContext(backend=backend, robot=robot, planner=make_planner(robot, LAB, seed=0), lab=LAB)
    text = tree(f'    <constrained_move name="swing" to="{";".join(f"{v:.6f}" for v in goal)}"/>')
    node = loads_tree(text, context).root
    assert node.plans_own_motion
    outcome = Executive(node, context, SimClock(backend), RunRecord(tmp_path / "rec")).run()
    assert outcome.outcome == "done", outcome.reason
    assert np.allclose(backend.arm.q, goal, atol=1e-3)
    (planned,) = [e for e in read_events(tmp_path / "rec") if e["kind"] == "motion_planned"]
    assert planned["ok"] and planned["skill"] == "constrained_move"
    assert (
        "give to=" in problems(tree('    <constrained_move name="nowhere"/>'))[0]
    )  # no goal, no plan: refused at load
