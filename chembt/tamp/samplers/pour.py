"""Pour poses: the held vessel upright, its lip over the target's centre, the pouring joint
free to tilt (``sample-pour``).

Everything here follows from the two vessels and what the source holds: how high it is held
(its bottom edge, dipping as it tilts about the grasp, clears the target's rim:
chembt.world.glassware.pour_clearance), where its lip is once it has tilted to the onset of
flow (from its radius, height and fill, chembt.control.geometry.TiltVolumeModel), how far the
pouring joint must be free to turn (to pour a quarter of its contents) and how close to over the
target's centre the lip must come (a fraction of the target's opening). A powder leaves the lip with
some speed and flies sideways as it falls, by an amount nobody has measured for a chemist's powder: its
pour pose also says where the hand goes as the stock tilts (``Conf.offsets``: lower, as far as the
stock's body clears the target's rim, with the lip kept over the target's centre), so that the fall, and
with it the throw, is short (:meth:`PourSampler.landing_offsets`).
"""

from __future__ import annotations

import math

import numpy as np

from chembt.chemistry import substance
from chembt.control.geometry import TiltVolumeModel
from chembt.control.pouring import ShapingParams
from chembt.geometry import frame, rot_z
from chembt.tamp.samplers.scene import YAW_OFFSETS, Conf, Grasp, Pose, SceneModel
from chembt.tamp.streams import Provided, StreamFailure
from chembt.world.glassware import pour_clearance

LIP_TOLERANCE_M = 0.003  # the tilted lip this close to over the target's centre is close enough...
LIP_TOLERANCE_FRACTION = 0.25  # ...or a quarter of a small target's inner radius (a vial's opening is 16 mm)
RIM_POINTS = 48  # the rim as a polygon: the lowest of its points is the lip (0.13 mm off a 50 mm rim's arc)
POUR_SHARE = 0.25
MAX_TILT_RAD = ShapingParams().max_tilt  # the pour controllers' tilt limit
"""The pouring joint must reach the tilt that pours this share of the source's contents: one step of an
experiment takes a portion of a stock, not all of it (the paper's 4-12 g of 40-60 g; 10 mL increments)."""
FIRST_GUESS_LIP = 0.9  # the first pose puts the axis this many radii from the centre: lip_over then refines it
BODY_GAP_M = 0.008  # the held vessel, however tilted, stays this far above the target's rim where it is over the
# target (the hand follows its offsets within a millimetre or two)
FOOTPRINT_MARGIN_M = 0.005  # ... over the target: within its outer radius and this much more
FOLLOW_BEFORE_RAD = math.radians(30.0)  # the hand follows its offsets from this far short of the modelled onset (a
# seed's powder may start a little earlier)
MAX_OFFSET_M = 0.08  # a pour that needs the hand moved further than this is left as it is
TILT_STEP_RAD = math.radians(2.0)


class PourSampler:
    """Upright pour configurations over a target, shifted so that the stream leaves the lip
    over the target's centre at the tilt where the contents start to flow."""

    def __init__(self, model: SceneModel):
        self.model = model

    def provides(self) -> list[Provided]:
        return [Provided("sample-pour", self.sample, cost=0.5, prefix="q")]

    def sample(self, vessel_id: str, grasp: Grasp, target_id: str, target_pose: Pose):
        """Holding the vessel upright, its lip over the target's centre, the pouring joint free to tilt."""
        if vessel_id == target_id:
            return
        model = self.model
        robot = model.robot
        vessel = model.lab.vessels[vessel_id]
        target = model.lab.vessels[target_id]
        centre = target_pose.T[:3, 3]
        base_yaw = model.bearing(centre)
        tilts = self.tilt_model(vessel_id)
        tilt = 0.0 if tilts is None else tilts.onset_tilt()  # where the flow starts: the lip goes over the centre there
        needed_room = 0.0 if tilts is None else self.room(tilts)
        clearance = pour_clearance(vessel, grasp.side.height_m)
        tolerance = min(LIP_TOLERANCE_M, LIP_TOLERANCE_FRACTION * (target.radius_m - target.wall_m))
        failures = []
        for offset in YAW_OFFSETS:
            yaw = base_yaw + offset
            R = rot_z(yaw)
            for side in (1.0, -1.0):
                # the lip that goes down when the vessel is tilted about the approach (grasped x)
                lip_dir = -side * R[:, 1]
                axis_xy = centre[:2] - lip_dir[:2] * vessel.radius_m * FIRST_GUESS_LIP
                z = centre[2] + target.height_m + clearance + grasp.side.height_m
                T_grasped = frame((axis_xy[0], axis_xy[1], z), yaw)
                T_tcp = T_grasped @ np.linalg.inv(grasp.side.T_tcp_grasped)
                for q in model.side_grasp_ik(T_tcp, n=2):
                    q = self.lip_over(q, T_grasped, vessel, grasp, side, tilt, centre, tolerance)
                    if q is None:
                        failures.append("no IK with the tilted lip over the target")
                        continue
                    last = len(q) - 1
                    room = (robot.upper[last] - q[last]) if side > 0 else (q[last] - robot.lower[last])
                    if room < needed_room:
                        failures.append(
                            f"the pouring joint turns {room:.2f} rad, less than the {needed_room:.2f} rad "
                            f"to pour a quarter of {vessel_id}"
                        )
                        continue
                    if not model.holding_clear([q], vessel_id, grasp):
                        failures.append("collides with the fixed scene")
                        continue
                    offsets = None
                    if tilts is not None and tilts.repose_rad > 0.0:  # a powder: flies off the lip, it is poured low
                        offsets = self.landing_offsets(q, vessel, target, grasp, side, tilt, centre)
                    yield (Conf(q, f"pour {vessel_id} into {target_id}", pour_direction=int(side), offsets=offsets),)
                failures.append(f"no IK at yaw {math.degrees(yaw):.0f} deg")
        yield StreamFailure(f"pour {vessel_id} into {target_id}: {failures[-1] if failures else 'no IK'}")

    def tilt_model(self, vessel_id: str) -> TiltVolumeModel | None:
        """How the vessel's contents, as the scene has them, leave it as it tilts (None: it holds nothing)."""
        scene = self.model.scene
        vessel = self.model.lab.vessels[vessel_id]
        liquid_ml = sum(scene.liquids.get(vessel_id, {}).values())
        inner_r, inner_h = vessel.radius_m - vessel.wall_m, vessel.height_m - vessel.wall_m
        if liquid_ml > 0:
            return TiltVolumeModel(inner_r, inner_h, liquid_ml)
        solids = {k: g for k, g in scene.solids.get(vessel_id, {}).items() if g > 0}
        if not solids:
            return None
        s = substance(max(solids, key=lambda k: solids[k]))
        bulk = s.bulk_density_g_per_ml or 1.0
        repose = math.radians(s.angle_of_repose_deg or 35.0)
        return TiltVolumeModel(inner_r, inner_h, sum(solids.values()) / bulk, repose, bulk)

    def onset_tilt(self, vessel_id: str) -> float:
        """The tilt at which the vessel's contents, as the scene has them, start to leave (geometry only)."""
        model = self.tilt_model(vessel_id)
        return 0.0 if model is None else model.onset_tilt()

    @staticmethod
    def room(model: TiltVolumeModel) -> float:
        """How far the pouring joint must be free to turn from upright: as far as pours a quarter of what the
        vessel holds (:data:`POUR_SHARE`). A joint that stops short of that cannot start the flow for a full
        stock (a powder starts only past its angle of repose) or runs out of travel in the pour."""
        return model.tilt_for_poured(POUR_SHARE * model.fill_ml * model.density)

    def lip_over(self, q, T_grasped, vessel, grasp: Grasp, side: float, tilt: float, centre, tolerance: float):
        """Shift the upright pour pose until the lip, once the pouring joint has turned by ``tilt``
        (where the flow starts), is over the target's centre: a tall vessel's lip swings several
        centimetres outwards as it tilts, and a stream from there lands on the target's rim."""
        if tilt <= 0.0:
            return q
        model = self.model
        last = len(q) - 1
        T_tcp_grasped = grasp.side.T_tcp_grasped
        rim_h = vessel.height_m - grasp.side.height_m  # the rim above the grasped frame
        rim = np.array(
            [
                [vessel.radius_m * math.cos(a), vessel.radius_m * math.sin(a), rim_h, 1.0]
                for a in np.linspace(0.0, 2.0 * math.pi, RIM_POINTS, endpoint=False)
            ]
        )
        T_target = T_grasped.copy()
        for _ in range(3):
            q_tilted = np.array(q, dtype=float)
            q_tilted[last] += side * tilt
            points = (model.base @ model.robot.fk(q_tilted, "tcp") @ T_tcp_grasped @ rim.T).T
            lip = points[int(np.argmin(points[:, 2]))]
            shift = centre[:2] - lip[:2]
            if np.linalg.norm(shift) < tolerance:
                return q
            T_target[:2, 3] += shift
            found = model.ik(T_target @ np.linalg.inv(T_tcp_grasped), q, n=1)
            if not found:
                return None
            q = found[0]
        return q

    def landing_offsets(self, q, vessel, target, grasp: Grasp, side: float, onset: float, centre) -> list | None:
        """Where the hand goes, by tilt, so that a powder's stream falls a short way onto the target: rows (tilt rad,
        dx, dy, dz m of the TCP from the pour pose, the robot's base frame) from :data:`FOLLOW_BEFORE_RAD` short of
        the onset to the controllers' tilt limit (None: the offsets would take the hand further than
        :data:`MAX_OFFSET_M`).

        From the pour pose (its bottom clear of the rim upright) a stock's lip is 45-56 mm above the rim, and a
        powder sliding off it flies sideways as it falls: from that height even a slow stream lands beyond a 100 mL
        beaker's opening (24.5 mm), on either side of the lip once the stock is past 90 degrees. How fast a powder
        leaves the lip is not known here (it depends on the powder), so it is not aimed: at each tilt the vessel is
        lowered until its lowest point over the target (within its outer radius) is :data:`BODY_GAP_M` above the
        rim, which shortens the fall and the throw with it, and moved so that the lip stays over the target's
        centre. Below the rows' first tilt the hand stays at the pour pose (the bottom's edge dips over the rim as it
        tilts)."""
        rim_z = centre[2] + target.height_m
        reach = target.radius_m + FOOTPRINT_MARGIN_M
        start = max(onset - FOLLOW_BEFORE_RAD, 0.0)
        rows = []
        for tilt, body, lip in self.path(q, vessel, grasp, side, start):
            offset = np.array([centre[0] - lip[0], centre[1] - lip[1], 0.0])  # the lip over the centre
            for _ in range(4):  # the lowest point over the target depends on how far the vessel is lowered
                moved = body + offset
                over = np.hypot(moved[:, 0] - centre[0], moved[:, 1] - centre[1]) <= reach
                lowest = float(moved[over, 2].min()) if over.any() else rim_z + BODY_GAP_M
                offset[2] += rim_z + BODY_GAP_M - lowest
            if np.linalg.norm(offset) > MAX_OFFSET_M:
                return None
            in_base = self.model.base[:3, :3].T @ offset  # the hand follows them in the robot's base frame
            rows.append([round(float(tilt), 4), *(round(float(x), 5) for x in in_base)])
        return rows

    def path(self, q, vessel, grasp: Grasp, side: float, start: float = 0.0):
        """The held vessel tilted from ``start`` to the controllers' limit, :data:`TILT_STEP_RAD` at a time: (tilt,
        points of its body (world; the last :data:`RIM_POINTS` are its rim), the lip where a powder leaves it (the
        inner rim's lowest point))."""
        model = self.model
        last = len(q) - 1
        g, inner = grasp.side.height_m, vessel.radius_m - vessel.wall_m
        angles = np.linspace(0.0, 2.0 * math.pi, RIM_POINTS, endpoint=False)
        ring = np.c_[np.cos(angles), np.sin(angles)]
        body = np.array(
            [[*(vessel.radius_m * c), z, 1.0] for z in np.linspace(-g, vessel.height_m - g, 5) for c in ring]
        )
        lips = np.array([[*(inner * c), vessel.height_m - g, 1.0] for c in ring])
        out = []
        for tilt in np.arange(start, MAX_TILT_RAD + 1e-9, TILT_STEP_RAD):
            q_tilted = np.array(q, dtype=float)
            q_tilted[last] += side * tilt
            T = model.base @ model.robot.fk(q_tilted, "tcp") @ grasp.side.T_tcp_grasped
            rim = (T @ lips.T).T
            out.append((float(tilt), (T @ body.T).T[:, :3], rim[int(np.argmin(rim[:, 2])), :3]))
        return out
