"""The robot-independent TAMP library on a 1-D blocks world: PDDL model, Fast Downward, focused algorithm."""

from __future__ import annotations

import random
from pathlib import Path

import pytest

from chembt.errors import InputError, NoPlanError
from chembt.tamp import fd
from chembt.tamp.focused import FocusedOptions, FocusedPlanner
from chembt.tamp.pddl import And, Atom, Not, Or, State, holds, load_domain, parse_domain, replay
from chembt.tamp.streams import StreamFailure, load_streams, parse_stream_declarations

DATA = Path(__file__).parent / "data" / "tamp_blocks"


def blocks_world(fail_rate=0.3, seed=0, goal_region=(10.0, 12.5), blocker_at=10.8):
    """Block a (length 1) must go into a goal region that block b (0.9) leaves too little room in."""
    rng = random.Random(seed)
    calls = {"sample-pose": 0}

    def sample_pose(block, region):
        lo, hi = region
        while True:
            calls["sample-pose"] += 1
            if rng.random() < fail_rate:
                yield StreamFailure("unlucky draw")
            elif hi - lo < block[1]:
                return
            else:
                yield (rng.uniform(lo, hi - block[1]),)

    def test_cfree(block, p, other, p2):
        if block[0] == other[0] or p + block[1] <= p2 or p2 + other[1] <= p:
            yield ()

    streams = load_streams(DATA / "streams.pddl", {"sample-pose": sample_pose, "test-cfree": test_cfree})
    objects = {"a": ("a", 1.0), "b": ("b", 0.9), "table": (0.0, 10.0), "goal": goal_region, "pa": 0.0, "pb": blocker_at}
    init = {
        Atom("block", ("a",)),
        Atom("block", ("b",)),
        Atom("region", ("table",)),
        Atom("region", ("goal",)),
        Atom("pose", ("a", "pa")),
        Atom("pose", ("b", "pb")),
        Atom("atpose", ("a", "pa")),
        Atom("atpose", ("b", "pb")),
        Atom("handempty"),
    }
    return load_domain(DATA / "domain.pddl"), streams, objects, init, calls


def final_layout(planner, state):
    return {a.args[0]: planner.value(a.args[1]) for a in state if a.predicate == "atpose"}


def assert_no_overlap(planner, objects, state):
    layout = final_layout(planner, state)
    spans = sorted((pos, pos + objects[b][1]) for b, pos in layout.items())
    for (_, e1), (s2, _) in zip(spans, spans[1:]):
        assert e1 <= s2 + 1e-12, f"blocks overlap: {spans}"


def test_parse_domain_and_replay():
    domain = load_domain(DATA / "domain.pddl")
    assert set(domain.actions) == {"pick", "place"}
    assert domain.fluents() == {"atpose", "holding", "handempty", "in"}
    state = State({Atom("block", ("a",)), Atom("atpose", ("a", "p")), Atom("handempty")})
    steps, final = replay(domain, state, [("pick", ("a", "p"))], ["a", "p"])
    assert Atom("holding", ("a",)) in final and Atom("handempty") not in final
    assert Atom("atpose", ("a", "p")) in steps[0].support
    with pytest.raises(ValueError, match="precondition"):
        replay(domain, final, [("pick", ("a", "p"))], ["a", "p"])


def test_holds_reports_support_of_forall():
    state = State({Atom("atpose", ("b", "pb")), Atom("cfree", ("a", "p", "b", "pb"))})
    formula = (
        parse_domain(DATA.joinpath("domain.pddl").read_text()).actions["place"].ground(("a", "p", "r")).precondition
    )
    ok, support = holds(formula.parts[2], state, ["a", "b", "p", "pb", "r"])
    assert ok and support == {Atom("cfree", ("a", "p", "b", "pb"))}
    ok, _ = holds(And((Atom("atpose", ("b", "pb")), Not(Atom("atpose", ("b", "pb"))))), state, [])
    assert not ok


def test_domain_errors_name_the_line():
    with pytest.raises(
        InputError, match=r"x.pddl:3: action go: expected logical operator or predicate name \(got nope\)"
    ):
        parse_domain(
            "(define (domain d)\n (:predicates (at ?x))\n (:action go :parameters (?x) :precondition (nope ?x) :effect (at ?x)))",
            "x.pddl",
        )
    with pytest.raises(InputError, match=r"x.pddl:2: '\(' is never closed"):
        parse_domain("(define (domain d)\n (:predicates (at ?x)", "x.pddl")
    with pytest.raises(InputError, match="s.pddl:2: stream s: certified facts use"):
        parse_stream_declarations(
            "(define (stream x)\n (:stream s :inputs (?a) :domain (p ?a) :outputs (?b) :certified (q ?c)))", "s.pddl"
        )


def test_fast_downwards_parser_reads_the_domain_in_negation_normal_form():
    """imply becomes or(not ...): the forall's guard (atpose) still picks the values worth trying."""
    place = load_domain(DATA / "domain.pddl").actions["place"]
    forall = place.precondition.parts[2]
    assert forall.kind == "forall" and forall.variables == ("?b2", "?p2")
    assert forall.body == Or((Not(Atom("atpose", ("?b2", "?p2"))), Atom("cfree", ("?b", "?p", "?b2", "?p2"))))
    state = State({Atom("atpose", ("b", "pb")), Atom("atpose", ("c", "pc")), Atom("cfree", ("a", "p", "b", "pb"))})
    ok, _ = holds(place.ground(("a", "p", "r")).precondition.parts[2], state, ["a", "b", "c", "p", "pb", "pc", "r"])
    assert not ok  # c at pc is not known to be clear


@pytest.mark.parametrize(
    "body, message",
    [
        (
            "(:action go :parameters (?x) :precondition (at ?x ?x) :effect (at ?x))",
            r"x.pddl:3: action go: predicate 'at' of arity 1 used with 2",
        ),
        (
            "(:action go :parameters (?x) :precondition (at ?y) :effect (at ?x))",
            r"x.pddl:3: action go: undefined variable \(got \?y\)",
        ),
        (
            "(:action go :parameters (?x - thing) :precondition (at ?x) :effect (at ?x))",
            r"x.pddl:3: action go: typed \?x - thing is not supported",
        ),
        (
            "(:action go :parameters (?x) :precondition (at ?x) :effect (when (at ?x) (not (at ?x))))",
            r"x.pddl:3: action go: effects must be atoms",
        ),
        (
            "(:action go :parameters (?x) :precondition (at ?x) :effect (and (at ?x) (increase (total-cost) 1)))",
            r"x.pddl:3: action go: action costs",
        ),
        ("(:derived (at ?x) (at ?x))", r"x.pddl:3: :derived is not supported"),
    ],
)
def test_what_the_model_cannot_replay_is_refused_at_its_line(body, message):
    text = f"(define (domain d)\n (:predicates (at ?x))\n {body})"
    with pytest.raises(InputError, match=message):
        parse_domain(text, "x.pddl")


def test_unbound_sampler_is_an_error():
    with pytest.raises(InputError, match="stream test-cfree has no sampler"):
        load_streams(DATA / "streams.pddl", {"sample-pose": lambda b, r: iter(())})


def test_fast_downward_solves_and_reports_unsolvable():
    domain = (DATA / "domain.pddl").read_text()
    problem = (
        "(define (problem p) (:domain blocks1d) (:objects a p q r) (:init (block a) (atpose a p) (handempty)"
        " (contained a q r) (pose a q)) (:goal (in a r)))"
    )
    result = fd.solve(domain, problem)
    assert result.plan == [("pick", ("a", "p")), ("place", ("a", "q", "r"))]
    impossible = problem.replace("(contained a q r)", "")
    assert fd.solve(domain, impossible).plan is None


def test_focused_moves_the_blocker_first():
    domain, streams, objects, init, _ = blocks_world()
    planner = FocusedPlanner(domain, streams, objects)
    solution = planner.solve(init, Atom("in", ("a", "goal")))
    names = [name for name, _ in solution.plan]
    assert names == ["pick", "place", "pick", "place"]
    assert solution.plan[0][1][0] == "b"  # the blocker goes first
    lo, hi = objects["goal"]
    position = final_layout(planner, solution.final_state)["a"]
    assert lo <= position <= hi - 1.0
    assert_no_overlap(planner, objects, solution.final_state)
    assert solution.stats["stream_calls"] >= 3


def test_focused_without_blocker_needs_one_pose():
    domain, streams, objects, init, calls = blocks_world(fail_rate=0.0, goal_region=(20.0, 25.0))
    planner = FocusedPlanner(domain, streams, objects)
    solution = planner.solve(init, Atom("in", ("a", "goal")))
    assert [n for n, _ in solution.plan] == ["pick", "place"]
    assert calls["sample-pose"] == 1  # optimistic: only the pose the plan uses is sampled


def test_incremental_baseline_finds_a_valid_plan_with_more_samples():
    domain, streams, objects, init, calls = blocks_world(seed=1)
    planner = FocusedPlanner(domain, streams, objects, FocusedOptions(algorithm="incremental"))
    solution = planner.solve(init, Atom("in", ("a", "goal")))
    assert solution.plan[-1][0] == "place"
    assert_no_overlap(planner, objects, solution.final_state)
    assert calls["sample-pose"] > 2


def test_no_plan_names_goal_and_reasons():
    domain, streams, objects, init, _ = blocks_world(fail_rate=0.0, goal_region=(10.0, 10.5))
    planner = FocusedPlanner(domain, streams, objects, FocusedOptions(time_budget_s=10))
    with pytest.raises(NoPlanError) as info:
        planner.solve(init, Atom("in", ("a", "goal")), description="step 1 (a in goal)")
    message = str(info.value)
    assert "no plan for step 1 (a in goal)" in message
    assert "sample-pose: no sample found" in message
    assert info.value.exit_code == 3


def test_goals_in_sequence_reuse_facts():
    domain, streams, objects, init, calls = blocks_world(fail_rate=0.0, goal_region=(20.0, 25.0))
    planner = FocusedPlanner(domain, streams, objects)
    first = planner.solve(init, Atom("in", ("a", "goal")))
    state = {a for a in first.final_state if a.predicate != "in"}
    second = planner.solve(state, Atom("in", ("a", "table")))
    assert second.plan[0] == ("pick", ("a", first.plan[-1][1][1]))
    assert_no_overlap(planner, objects, second.final_state)
