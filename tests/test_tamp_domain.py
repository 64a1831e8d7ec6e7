"""The chemlab PDDL domain and stream declarations, with symbolic samplers (no robot).

The samplers here only make fresh tokens (and say which trajectories hit a blocker), so
these tests check the domain's logic: what a pour needs, that a blocker is moved first,
that stirring needs no arm. The real samplers are tested in test_tamp_chemlab.py.
"""

from __future__ import annotations

import itertools

import pytest

from chembt.errors import NoPlanError
from chembt.resources import domain_file
from chembt.tamp.focused import FocusedPlanner
from chembt.tamp.pddl import And, Atom, load_domain
from chembt.tamp.streams import StreamFailure, load_streams


class Token:
    _ids = itertools.count(1)

    def __init__(self, kind, **info):
        self.kind, self.info, self.id = kind, info, next(self._ids)

    def __repr__(self):
        return f"{self.kind}{self.id}{self.info}"


def symbolic_samplers(blocked_by=None, placements_fail=False):
    """Every stream succeeds with a token; trajectories to ``blocked_by[0]`` hit ``blocked_by[1]`` at its start pose."""

    def one(kind, **info):
        def sampler(*args):
            yield tuple(Token(kind, **info, args=args) for kind in kind.split(","))

        return sampler

    def placement(v, s):
        if placements_fail:
            yield StreamFailure("no room")
            return
        for _ in range(3):
            yield (Token("pose", vessel=v, start=False),)

    def kin(v, p, g):
        yield (Token("conf"), Token("conf"), Token("path", vessel=v, pose=p))

    def cfree_traj(t, v2, p2):
        if (
            blocked_by
            and getattr(t, "info", {}).get("vessel") == blocked_by[0]
            and v2 == blocked_by[1]
            and p2.info.get("start")
        ):
            return
        yield ()

    def cfree_pose(v, p, v2, p2):
        if p is not p2 or v == v2:
            yield ()

    return {
        "sample-grasp": lambda v: iter([(Token("grasp", vessel=v),)]),
        "sample-placement": placement,
        "sample-placement-on": placement,
        "inverse-kinematics": kin,
        "sample-pour": one("conf"),
        "sample-view": one("conf"),
        "plan-free-motion": one("traj"),
        "plan-holding-motion": one("traj"),
        "test-cfree-traj": cfree_traj,
        "test-cfree-pose": cfree_pose,
    }


def bench(samplers, blocker=False, balance=False):
    domain = load_domain(domain_file("chemlab/domain.pddl"))
    streams = load_streams(domain_file("chemlab/streams.pddl"), samplers)
    objects = {
        "dish": "dish",
        "salt": "salt",
        "hotplate": "hotplate",
        "table": "table",
        "r_salt": "salt",
        "q0": Token("conf"),
        "p_dish": Token("pose", start=True),
        "p_salt": Token("pose", start=True),
    }
    facts = {
        Atom("handempty"),
        Atom("canmove"),
        Atom("atconf", ("q0",)),
        Atom("conf", ("q0",)),
        Atom("freeconf", ("q0",)),
        Atom("surface", ("table",)),
        Atom("device", ("hotplate",)),
        Atom("scale", ("hotplate",)),
        Atom("stirrer", ("hotplate",)),
        Atom("reagent", ("r_salt",)),
        Atom("contains", ("salt", "r_salt")),
    }
    vessels = {"dish": ("p_dish", "hotplate", False), "salt": ("p_salt", "table", True)}
    if blocker:
        objects["jar"], objects["p_jar"] = "jar", Token("pose", start=True)
        vessels["jar"] = ("p_jar", "table", True)
    if balance:
        objects["balance"] = "balance"
        facts |= {Atom("device", ("balance",)), Atom("scale", ("balance",)), Atom("balance", ("balance",))}
    for v, (p, support, movable) in vessels.items():
        facts |= {
            Atom("vessel", (v,)),
            Atom("pose", (v, p)),
            Atom("atpose", (v, p)),
            Atom("supported", (v, p, support)),
        }
        if movable:
            facts.add(Atom("movable", (v,)))
    return domain, streams, objects, facts


POUR_GOAL = And((Atom("added", ("r_salt", "dish")), Atom("handempty")))
POUR_FOCUS = {Atom("active", ("salt",)), Atom("pourable", ("salt", "dish"))}


def test_pour_picks_carries_tares_pours_and_puts_back():
    domain, streams, objects, facts = bench(symbolic_samplers())
    planner = FocusedPlanner(domain, streams, objects)
    solution = planner.solve(facts | POUR_FOCUS, POUR_GOAL)
    names = [n for n, _ in solution.plan]
    assert names.count("pick") == 1 and names.count("place") == 1 and names.count("pour") == 1
    assert names.index("pick") < names.index("pour") < names.index("place")
    assert names.index("pick") < names.index("tare") < names.index("pour")  # tared with the source in hand
    assert names[0] == "move"  # the arm first goes to the pre-grasp


def test_pour_needs_focus_facts():
    domain, streams, objects, facts = bench(symbolic_samplers())
    planner = FocusedPlanner(domain, streams, objects)
    with pytest.raises(NoPlanError):
        planner.solve(facts, POUR_GOAL)  # no (active salt): no grasp, no pour


def test_blocker_is_moved_out_of_the_way_first():
    domain, streams, objects, facts = bench(symbolic_samplers(blocked_by=("salt", "jar")), blocker=True)
    focus = POUR_FOCUS | {Atom("active", ("jar",)), Atom("blocker", ("jar",))}
    planner = FocusedPlanner(domain, streams, objects)
    solution = planner.solve(facts | focus, POUR_GOAL)
    picks = [args[0] for n, args in solution.plan if n == "pick"]
    assert picks[:2] == ["jar", "salt"]
    placed = next(args for n, args in solution.plan if n == "place" and args[0] == "jar")
    assert placed[1] != "p_jar"  # the jar went somewhere else


def test_blocker_with_nowhere_to_go_gives_no_plan_with_reasons():
    domain, streams, objects, facts = bench(
        symbolic_samplers(blocked_by=("salt", "jar"), placements_fail=True), blocker=True
    )
    focus = POUR_FOCUS | {Atom("active", ("jar",)), Atom("blocker", ("jar",))}
    planner = FocusedPlanner(domain, streams, objects)
    planner.options.time_budget_s = 20
    with pytest.raises(NoPlanError, match="sample-placement: no room"):
        planner.solve(facts | focus, POUR_GOAL, "pour salt")


def test_stir_needs_no_arm():
    domain, streams, objects, facts = bench(symbolic_samplers())
    planner = FocusedPlanner(domain, streams, objects)
    solution = planner.solve(facts, Atom("stirred", ("dish",)))
    assert solution.plan == [("stir", ("dish", "p_dish", "hotplate"))]
    assert "stream_calls" not in solution.stats


WEIGH_GOAL = And((Atom("weighed", ("salt",)), Atom("handempty")))


def test_weighing_sets_the_stock_on_the_balance_and_reads_it_hand_empty():
    domain, streams, objects, facts = bench(symbolic_samplers(), balance=True)
    planner = FocusedPlanner(domain, streams, objects)
    focus = {Atom("active", ("salt",)), Atom("puton", ("salt", "balance"))}
    solution = planner.solve(facts | focus, WEIGH_GOAL)
    names = [n for n, _ in solution.plan]
    assert names[-3:] == ["move", "place", "weigh"] and "pick" in names
    spot = next(args[1] for n, args in solution.plan if n == "place")
    assert Atom("supported", ("salt", spot, "balance")) in planner.evaluated
    assert solution.plan[-1] == ("weigh", ("balance", "salt", spot))
    # read again where it stands: one action, no stream
    again = planner.solve(solution.final_state - {Atom("weighed", ("salt",))}, WEIGH_GOAL)
    assert again.plan == [("weigh", ("balance", "salt", spot))]


def test_weighing_needs_a_balance_and_the_focus_to_put_the_stock_on_it():
    domain, streams, objects, facts = bench(symbolic_samplers(), balance=True)
    planner = FocusedPlanner(domain, streams, objects)
    planner.options.time_budget_s = 10
    with pytest.raises(NoPlanError):  # the table is no balance, and nothing allows a spot on the balance
        planner.solve(facts | {Atom("active", ("salt",))}, WEIGH_GOAL)
    domain, streams, objects, facts = bench(symbolic_samplers())
    planner = FocusedPlanner(domain, streams, objects)
    planner.options.time_budget_s = 10
    with pytest.raises(NoPlanError):  # a scale under the dish is not a balance to weigh the stock on
        planner.solve(facts | {Atom("active", ("salt",)), Atom("puton", ("salt", "hotplate"))}, WEIGH_GOAL)
