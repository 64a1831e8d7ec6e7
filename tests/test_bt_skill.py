"""The skill contract: manifests validate arguments with units and ranges, and name the culprit."""

import numpy as np
import py_trees
import pytest

from chembt.bt.skill import Param, Skill, SkillContext, SkillManifest, clear_blackboard, result_port, results
from chembt.errors import InputError
from chembt.resources import tree_file
from chembt.world.layout import load_lab


class Dose(Skill):
    manifest = SkillManifest(
        name="dose",
        description="test skill",
        parameters={
            "mass": Param("mass", minimum=0.0, maximum=100.0),
            "time": Param("time", default=5.0),
            "vessel": Param("vessel", default=None),
            "mode": Param("text", default="fast", choices=("fast", "slow")),
            "count": Param("integer", default=1, minimum=1),
        },
        outputs={"dosed_g": result_port("dosed_g", float)},
    )

    def update(self):
        if self.runs == 1:  # only the first run says anything
            self.progress = (1.0, 2.0, "g")
            self.feedback_message = "first run"
        self.result("dosed_g", self.args["mass"])
        return py_trees.common.Status.SUCCESS


def test_a_new_run_starts_without_the_last_runs_progress_and_message():
    skill = Dose("dose", {"mass": 1.0})
    skill.tick_once()
    assert skill.progress == (1.0, 2.0, "g") and skill.feedback_message == "first run"
    skill.tick_once()  # the node runs again (a loop round, a retry)
    assert skill.runs == 2 and skill.progress is None and skill.feedback_message == ""


@pytest.fixture(autouse=True)
def _clean():
    clear_blackboard()
    yield
    clear_blackboard()


def test_units_are_normalised_and_defaults_filled():
    skill = Dose("dose", {"mass": "250 mg"})
    assert skill.args == {"mass": pytest.approx(0.25), "time": 5.0, "vessel": None, "mode": "fast", "count": 1}
    assert Dose("d", {"mass": 3, "time": "2 min"}).args["time"] == 120.0


@pytest.mark.parametrize(
    "args, words",
    [
        ({"mass": "5 mL"}, ["skill dose", "'mass'", "not a mass unit"]),
        ({"mass": "150 g"}, ["'mass'", "above the maximum 100 g"]),
        ({"mass": "-1 g"}, ["'mass'", "below the minimum 0 g"]),
        ({}, ["'mass' is required", "mass [g]"]),
        ({"mass": 1, "colour": "red"}, ["unknown parameter 'colour'", "parameters: mass, time"]),
        ({"mass": 1, "mode": "medium"}, ["'mode'", "one of fast, slow"]),
        ({"mass": 1, "count": 1.5}, ["'count'", "integer"]),
    ],
)
def test_bad_arguments_name_the_skill_and_parameter(args, words):
    with pytest.raises(InputError) as info:
        Dose("dose", args)
    text = str(info.value)
    for word in words:
        assert word in text


def test_every_problem_is_reported_at_once():
    with pytest.raises(InputError) as info:
        Dose.manifest.validate({"mass": "1 L", "count": 0, "bogus": 1}, where="step 3")
    assert len(info.value.diagnostics) == 3
    assert all("skill dose (step 3)" in str(d) for d in info.value.diagnostics)


def test_vessels_are_checked_against_the_lab():
    lab = load_lab(tree_file("labs/paper_lab.yaml"))
    assert Dose("d", {"mass": 1, "vessel": "dish"}, SkillContext(lab=lab)).args["vessel"] == "dish"
    with pytest.raises(InputError, match="no vessel 'flask9' in lab"):
        Dose("d", {"mass": 1, "vessel": "flask9"}, SkillContext(lab=lab))


def test_results_go_to_the_blackboard_under_results():
    skill = Dose("dose", {"mass": 7})
    skill.tick_once()
    assert skill.status == py_trees.common.Status.SUCCESS
    assert results() == {"dosed_g": 7.0}


def test_manifest_rejects_unknown_capabilities_and_kinds():
    with pytest.raises(ValueError, match="unknown capabilities"):
        SkillManifest("x", "x", requires=("teleporter",))
    with pytest.raises(ValueError, match="unknown parameter kind"):
        Param("colour")


def test_pose_parameters_accept_matrices_and_reject_garbage():
    class Go(Skill):
        manifest = SkillManifest("go", "go", {"pose": Param("pose")})

        def update(self):
            return py_trees.common.Status.SUCCESS

    assert Go("g", {"pose": np.eye(4).tolist()}).args["pose"].shape == (4, 4)
    with pytest.raises(InputError, match="'pose'"):
        Go("g", {"pose": [1, 2]})
