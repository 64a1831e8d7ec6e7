"""look_around: find the tagged vessels with the hand's camera, believe where they stand, go back.

The first subtree of every run that plans from what the camera saw (``chembt run``
prepends it; ``trees/look_around.xml`` runs it alone). Its phases, each a status change
in the live view, the record and the BT.CPP export:

* ``look`` moves the camera from view to view (IK for the camera's link, a free motion
  from the motion planner) until every vessel's AprilTag was seen ``min_views`` times or
  the views run out (:class:`chembt.perception.views.Look`);
* ``believe`` writes each pose seen into the scene belief (source "perception") and the
  planner's collision world, and records the ``look_around`` event (unseen vessels keep
  their layout poses, and the record says which);
* ``return`` plans a free motion back to where the arm started and follows it.

The phases pass ``q_start`` and ``seen`` on through the skill's ports.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from chembt.bt.belief import SCENE_PORT
from chembt.bt.following import Follower, TrackingError, set_vessel_pose
from chembt.bt.phases import Phase, PhasedSkill
from chembt.bt.skill import Param, SkillManifest
from chembt.perception.service import Perception


class LookAround(PhasedSkill):
    manifest = SkillManifest(
        name="look_around",
        description="find every tagged vessel with the camera and believe where it stands, then go back",
        parameters={
            "vessels": Param("text", "the vessels to find, comma-separated (default: every tagged one)", default=None),
            "min_views": Param(
                "integer", "sightings of each tag before it counts as seen", default=3, minimum=1, maximum=20
            ),
            "max_s": Param("time", "longest look on the run clock", default=300.0, minimum=1.0),
            "go_back": Param("bool", "return to where the arm started", default=True),
        },
        requires=("arm", "camera", "planner"),
        inputs={"scene": SCENE_PORT},
        outputs={"scene": SCENE_PORT},
    )

    def check(self) -> list[str]:
        lab = self.context.lab
        if self.context.backend is not None and self.context.planner is None:
            return ["the look-around moves the camera with the motion planner, and this run has none"]
        if lab is None:
            return []
        unknown = [v for v in self.wanted() if v not in lab.vessels]
        untagged = [v for v in self.wanted() if v in lab.vessels and lab.vessels[v].tag_id is None]
        problems = [f"vessels: no vessel {v!r} in lab {lab.name} (vessels: {', '.join(lab.vessels)})" for v in unknown]
        problems += [f"vessels: {v} has no AprilTag to be found by" for v in untagged]
        return problems

    def wanted(self) -> list[str]:
        lab = self.context.lab
        if self.args["vessels"]:
            return [v.strip() for v in self.args["vessels"].split(",") if v.strip()]
        return [vid for vid, v in lab.vessels.items() if v.tag_id is not None] if lab is not None else []

    def perception(self) -> Perception:
        """The run's perception (the refinement hook's, so a close look later starts from what was seen here)."""
        perception = getattr(self.context.perception, "perception", None)
        if perception is None:
            perception = getattr(self, "_own_perception", None)
            if perception is None:
                context = self.context
                perception = self._own_perception = Perception(
                    context.backend, context.robot, context.planner, context.lab
                )
        return perception

    def phases(self) -> list[Phase]:
        phases: list[Phase] = [
            Look(f"look for {len(self.wanted())} tags", self),
            Believe("believe what was seen", self),
        ]
        if self.args["go_back"]:
            phases.append(ReturnToStart("return to the start", self))
        return phases


class Look(Phase):
    """Views one after another until each vessel's tag was seen ``min_views`` times (or the views run out)."""

    skill: LookAround

    writes = ("q_start", "seen")

    def initialise(self) -> None:
        self.started = self.now()
        self.set("q_start", np.asarray(self.backend.arm.joint_state().positions, dtype=float).copy())
        self.look = self.skill.perception().look(self.skill.wanted(), min_views=self.args["min_views"])
        self.feedback_message = f"looking for {', '.join(self.skill.wanted())}"

    def update(self) -> Status:
        state = self.look.tick()
        timed_out = self.now() - self.started > self.args["max_s"]
        if state == "running" and not timed_out:
            self.progress = (float(len(self.look.seen_stamps)), float(max(len(self.look.views), 1)), "views")
            return Status.RUNNING
        if self.backend.arm.is_following():
            self.backend.arm.stop()
        estimator = self.skill.perception().estimator
        seen = {vid: e for vid in self.skill.wanted() if (e := estimator.estimate(vid)) is not None}
        self.set(
            "seen",
            {
                "estimates": seen,
                "missing": self.look.missing,
                "images": len(self.look.seen_stamps),
                "unreachable_views": self.look.failures,
                "sim_time_s": self.now() - self.started,
            },
        )
        missing = self.look.missing
        self.feedback_message = f"saw {len(seen)} of {len(self.skill.wanted())}" + (
            f"; not seen {', '.join(missing)}" if missing else ""
        )
        return Status.SUCCESS


class Believe(Phase):
    """Each pose seen into the scene belief and the planner's collision world; the ``look_around`` event."""

    reads = ("seen",)

    def update(self) -> Status:
        seen = self.get("seen") or {}
        estimates = seen.get("estimates", {})
        belief = self.skill.get("scene")
        for vid, estimate in estimates.items():  # replans and looks see the bench as the camera did
            set_vessel_pose(self.context.planner, self.context.lab, vid, estimate.pose)
            if belief is not None:
                belief.believe(vid, estimate.pose, self.now(), "perception")
        self.event(
            "look_around",
            seen={vid: e.pose[:3, 3].round(4).tolist() for vid, e in estimates.items()},
            missing=seen.get("missing", []),
            images=seen.get("images", 0),
            unreachable_views=seen.get("unreachable_views", 0),
            sim_time_s=seen.get("sim_time_s", 0.0),
        )
        self.feedback_message = f"believed {len(estimates)} poses from the camera"
        return Status.SUCCESS


class ReturnToStart(Phase):
    """A free motion back to where the arm was when the look began (nothing found: stay, and say so)."""

    reads = ("q_start",)

    def initialise(self) -> None:
        self.follower = None
        q_start = self.get("q_start")
        q_now = np.asarray(self.backend.arm.joint_state().positions, dtype=float)
        if q_start is None or np.max(np.abs(q_now - q_start)) < 1e-3:
            self.feedback_message = "already at the start"
            return
        back = self.context.planner.plan_to_config(q_now, q_start, constrained=False)
        if not back.ok:
            self.feedback_message = f"no way back to the start found ({back.message}): staying here"
            self.event("look_around_return", ok=False, message=back.message)
            return
        self.follower = Follower(self.backend.arm, self.context.clock, back.trajectory)
        self.follower.start()
        self.feedback_message = f"returning to the start ({back.trajectory.duration:.1f} s)"

    def update(self) -> Status:
        if self.follower is None:
            return Status.SUCCESS
        try:
            done = self.follower.poll()
        except TrackingError as exc:
            self.backend.arm.stop()
            self.feedback_message = f"tracking lost on the way back: {exc}"
            return Status.FAILURE
        self.progress = self.follower.progress()
        return Status.SUCCESS if done else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if (
            new_status == Status.INVALID
            and getattr(self, "follower", None) is not None
            and self.backend.arm.is_following()
        ):
            self.backend.arm.stop()
