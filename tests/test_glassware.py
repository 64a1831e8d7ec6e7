"""A lab's own glassware: kinds and their sizes, grasps and pours derived from each vessel's geometry and fill,
and the vessels the Franka Hand cannot carry refused by ``chembt validate --lab`` at their layout line."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from chembt.cli import main
from chembt.collision.geometry import robot_shapes
from chembt.errors import InputError
from chembt.robots import load_robot
from chembt.robots.grasp import MAX_OPENING_M
from chembt.robots.robot import PANDA7_SIDE_GRASP_SEED
from chembt.sim import meshes
from chembt.sim.physics import STREAM_SPEED_SOLID_M_S  # the simulator's stream, to judge where the powder lands
from chembt.tamp.samplers import ChemlabSamplers, Pose, Scene
from chembt.tamp.samplers.pour import RIM_POINTS
from chembt.tamp.streams import StreamFailure
from chembt.world import glassware, markers
from chembt.world.layout import load_lab

LAB = Path(__file__).parent / "data" / "glassware_lab.yaml"
EXPERIMENT = Path(__file__).parents[1] / "trees" / "solubility_nacl.xdl"


@pytest.fixture(scope="module")
def bench():
    lab = load_lab(LAB)
    robot = load_robot(lab.robot.model)
    scene = Scene.from_lab(lab, robot.home)
    return ChemlabSamplers(robot, lab, scene, rng=0), lab, robot, scene


def found(generator, n=4):
    """Up to ``n`` samples and the failures met on the way."""
    out, failures = [], []
    for item in generator:
        (failures if isinstance(item, StreamFailure) else out).append(item)
        if len(out) >= n:
            break
    return out, failures


# -- the hand's figures ------------------------------------------------------------------


WRIST_LINKS = ("panda_link6", "panda_link7", "servo", "panda_hand", "panda_leftfinger", "panda_rightfinger")


def _in_tcp(robot, q, links):
    """Every collision vertex of ``links`` at ``q`` in the TCP frame, by link."""
    T_tcp = robot.fk(q, "tcp")
    out = {}
    for shape in robot_shapes(str(robot.urdf_path)):
        if shape.link not in links:
            continue
        if shape.vertices is None:  # a box
            half = np.asarray(shape.dims) / 2
            vertices = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * half
        else:
            vertices = shape.vertices
        points = np.c_[vertices, np.ones(len(vertices))]
        out[shape.link] = (np.linalg.inv(T_tcp) @ robot.fk(q, shape.link) @ shape.T_link_shape @ points.T).T
    return out


@pytest.mark.parametrize("name", ["panda8", "panda7"])
def test_the_hand_and_wrist_figures_match_the_collision_meshes(name):
    """The extents glassware reasons with are those of the meshes the planner collides, in a side grasp (tcp x up):
    panda8 at home (its servo levels the hand), panda7 on its side-grasp branch."""
    robot = load_robot(name)
    q = robot.home if name == "panda8" else PANDA7_SIDE_GRASP_SEED
    assert robot.fk(q, "tcp")[2, 0] > 0.99  # tcp x is up: a side grasp
    extents = _in_tcp(robot, q, WRIST_LINKS)
    lowest = max(-points[:, 0].min() for points in extents.values())
    assert lowest == pytest.approx(glassware.wrist_below_tcp(name), abs=5e-4)
    assert -extents["panda_hand"][:, 0].min() == pytest.approx(glassware.HAND_BELOW_TCP_M, abs=5e-4)
    assert extents["panda_leftfinger"][:, 0].max() == pytest.approx(glassware.PAD_HALF_WIDTH_M, abs=5e-4)
    assert extents["panda_leftfinger"][:, 2].max() == pytest.approx(glassware.FINGERTIP_AHEAD_M, abs=5e-4)
    assert glassware.MAX_CARRY_RADIUS_M == pytest.approx(0.036)


# -- kinds and sizes ---------------------------------------------------------------------


def test_every_kind_builds_a_mesh_and_loads_in_its_sizes(tmp_path):
    data = yaml.safe_load(LAB.read_text())
    for kind in glassware.VESSEL_KINDS:
        spec = glassware.KINDS[kind]
        r, h = spec.radius_m[0], spec.height_m[1]
        data["vessels"][1].update(
            kind=kind, radius=f"{1000 * r:g} mm", height=f"{1000 * h:g} mm", capacity="5 mL", max_carry="5 mL"
        )
        path = tmp_path / f"{kind}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        vessel = load_lab(path).vessels["vial"]
        assert vessel.kind == kind
        assert markers.tag_pose_in_vessel(vessel).shape == (4, 4)  # the simulator and perception place its tag
        assert meshes.open_vessel_obj(r, h, 0.0012).stat().st_size > 1000
    assert "crystallising_dish" in glassware.VESSEL_KINDS


@pytest.mark.parametrize(
    ("key", "value", "says"),
    [
        ("radius", "70 mm", "radius: 70 mm is outside the sizes a vial comes in (radius 10-60 mm)"),
        ("radius", "8 mm", "radius: 8 mm is outside"),
        ("height", "25 cm", "height: 250 mm is outside the sizes a vial comes in (height 30-200 mm)"),
        ("capacity", "80 mL", "capacity: 80 mL is more than a vessel of 10 mm radius"),
        ("wall", "6 mm", "wall: 6 mm is too thick"),
    ],
)
def test_a_vessel_outside_its_kinds_sizes_is_a_layout_error_at_its_line(tmp_path, capsys, key, value, says):
    text = LAB.read_text()
    vial_at = text.splitlines().index("  - id: vial") + 1
    lines = text.splitlines()
    line = next(i for i in range(vial_at, len(lines)) if lines[i].strip().startswith(f"{key}:")) + 1
    lines[line - 1] = f"    {key}: {value}"
    path = tmp_path / "lab.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=re.escape(says)):
        load_lab(path)
    code, err = validate(capsys, path)
    assert code == 2 and f"{path}:{line}: vessels[1].{key}: " in err


# -- grasps ------------------------------------------------------------------------------


@pytest.mark.parametrize("vessel_id", ["vial", "bottle"])
def test_grasps_lie_on_the_wall_with_the_fingers_clear_of_the_radius(bench, vessel_id):
    cs, lab, robot, scene = bench
    vessel = lab.vessels[vessel_id]
    grasps, failures = found(cs.grasps.sample(vessel_id))
    assert grasps and not failures
    lowest, highest = glassware.grasp_window(vessel.height_m)
    for (grasp,) in grasps:
        side = grasp.side
        assert 0 < lowest <= side.height_m <= highest < vessel.height_m  # on its wall, above its base
        assert side.height_m - glassware.wrist_below_tcp("panda8") >= glassware.SUPPORT_CLEARANCE_M - 1e-9  # clear
        assert side.finger_width_m == pytest.approx(2 * vessel.radius_m)
        assert MAX_OPENING_M - side.finger_width_m >= 2 * glassware.FINGER_CLEARANCE_M  # each finger clears the wall
    # the lowest grasp has the pads just above the filled vessel's centre of mass
    com = glassware.centre_of_mass_m(vessel)
    assert grasps[0][0].side.height_m == pytest.approx(
        min(max(com + glassware.PAD_HALF_WIDTH_M, lowest), highest), abs=1e-9
    )


def test_a_fuller_bottle_is_grasped_lower_and_an_empty_one_higher(bench):
    _, lab, _, _ = bench
    bottle = lab.vessels["bottle"]
    full, empty = glassware.grasp_heights(bottle, 350.0, 0.0), glassware.grasp_heights(bottle, 0.0, 0.0)
    lowest, highest = glassware.grasp_window(bottle.height_m)
    assert lowest < full[0] < empty[0] < highest  # water drags the centre of mass down; glass alone is at half height
    assert empty[0] == pytest.approx(0.5 * bottle.height_m + glassware.PAD_HALF_WIDTH_M, abs=1e-3)


def test_the_vial_grasp_reaches_it_upright_with_an_approach_from_its_radius(bench):
    cs, lab, robot, scene = bench
    ((grasp,),), _ = found(cs.grasps.sample("vial"), 1)
    samples, failures = found(cs.ik.sample("vial", Pose("vial", scene.poses["vial"]), grasp), 1)
    assert samples, failures
    q_pre, q_lift, path = samples[0]
    T = robot.fk(path.q_grasp, "tcp") @ grasp.side.T_tcp_grasped
    expected = scene.poses["vial"][:3, 3] + [0.0, 0.0, grasp.side.height_m]
    assert np.linalg.norm(T[:3, 3] - expected) < 2e-3 and T[2, 2] > math.cos(0.01)
    assert glassware.approach_distance(0.010) < glassware.approach_distance(0.035)


def test_panda7s_lower_wrist_cannot_grasp_the_vial_above_the_table_and_says_why():
    lab = load_lab(LAB)
    robot = load_robot("panda7")
    cs = ChemlabSamplers(robot, lab, Scene.from_lab(lab, robot.home), rng=0)
    grasps, failures = found(cs.grasps.sample("vial"))
    assert not grasps and "40 mm tall is too short for panda7 to grasp from the side" in failures[0].reason
    bottle, _ = found(cs.grasps.sample("bottle"))
    lowest, _ = glassware.grasp_window(lab.vessels["bottle"].height_m, "panda7")
    assert bottle and all(g.side.height_m >= lowest > glassware.grasp_window(0.1, "panda8")[0] for (g,) in bottle)


def test_a_dish_wider_than_the_hand_gets_no_grasp_and_says_why(bench):
    cs, _, _, _ = bench
    grasps, failures = found(cs.grasps.sample("dish"))
    assert not grasps
    assert "dish: no upright side grasp carries it: 45 mm in radius is wider than the Franka Hand takes" in (
        failures[0].reason
    )


# -- pours -------------------------------------------------------------------------------


@pytest.mark.parametrize("source", ["bottle", "vial"])
def test_pours_into_the_crystallising_dish_hold_the_lip_over_it_from_the_geometry(bench, source):
    cs, lab, robot, scene = bench
    vessel, dish = lab.vessels[source], lab.vessels["dish"]
    ((grasp,),), _ = found(cs.grasps.sample(source), 1)
    pours, failures = found(cs.pours.sample(source, grasp, "dish", Pose("dish", scene.poses["dish"])), 1)
    assert pours, failures
    (q,) = pours[0]
    T = robot.fk(q.q, "tcp") @ grasp.side.T_tcp_grasped
    centre = scene.poses["dish"][:3, 3]
    assert T[2, 2] > math.cos(0.01)  # upright until the pour tilts it
    bottom_z = T[2, 3] - grasp.side.height_m
    clearance = glassware.pour_clearance(vessel, grasp.side.height_m)
    assert bottom_z == pytest.approx(centre[2] + dish.height_m + clearance, abs=3e-3)
    # tilted to where its contents start to leave, the lip (the rim's lowest point) is over the dish's centre
    tilts = cs.pours.tilt_model(source)
    tilted = np.array(q.q, dtype=float)
    tilted[-1] += q.pour_direction * tilts.onset_tilt()
    rim_h = vessel.height_m - grasp.side.height_m
    rim = np.array(
        [[vessel.radius_m * math.cos(a), vessel.radius_m * math.sin(a), rim_h, 1.0] for a in np.linspace(0, 6.28, 96)]
    )
    points = (robot.fk(tilted, "tcp") @ grasp.side.T_tcp_grasped @ rim.T).T
    lip = points[int(np.argmin(points[:, 2]))]
    assert np.hypot(*(lip[:2] - centre[:2])) < 0.25 * (dish.radius_m - dish.wall_m)
    room = robot.upper[-1] - q.q[-1] if q.pour_direction > 0 else q.q[-1] - robot.lower[-1]
    assert room >= cs.pours.room(tilts) > tilts.onset_tilt()


def test_pour_clearance_grows_with_the_radius_and_the_tilt_from_the_fill(bench):
    cs, lab, _, _ = bench
    vial, bottle = lab.vessels["vial"], lab.vessels["bottle"]
    assert glassware.pour_clearance(vial, 0.0366) < glassware.pour_clearance(bottle, 0.0366)
    # the bottle, a quarter full, tilts further before its water reaches the lip than when it is full
    scene = cs.model.scene
    scene.liquids["bottle"] = {"water": 100.0}
    low = cs.pours.onset_tilt("bottle")
    scene.liquids["bottle"] = {"water": 380.0}
    high = cs.pours.onset_tilt("bottle")
    scene.liquids["bottle"] = {"water": 250.0}
    assert low > high > 0


# -- refusals by chembt validate --lab -----------------------------------------------------


def validate(capsys, lab_path):
    code = main(["validate", str(EXPERIMENT), "--lab", str(lab_path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, err


def _refused(tmp_path, capsys, changes: dict, vessel_index: int = 1):
    data = yaml.safe_load(LAB.read_text())
    data["vessels"][vessel_index].update(changes)
    path = tmp_path / "lab.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    line = path.read_text().splitlines().index(f"- id: {data['vessels'][vessel_index]['id']}") + 1
    code, err = validate(capsys, path)
    assert code == 2
    return err, f"{path}:{line}: vessel {data['vessels'][vessel_index]['id']}: the hand cannot carry this"


def test_a_carried_vessel_wider_than_the_hand_is_refused_at_its_line(tmp_path, capsys):
    err, where = _refused(tmp_path, capsys, {"kind": "beaker", "radius": "40 mm", "capacity": "150 mL"})
    assert f"{where} beaker: 40 mm in radius is wider than the Franka Hand takes: it opens 80 mm" in err


def test_a_carried_petri_dish_takes_a_rim_grasp_only_and_is_refused(tmp_path, capsys):
    changes = {"kind": "petri_dish", "radius": "45 mm", "height": "16 mm", "capacity": "70 mL", "max_carry": "50 mL"}
    err, where = _refused(tmp_path, capsys, changes, vessel_index=0)
    assert f"{where} petri_dish: 45 mm in radius" in err and "only a rim grasp could hold it" in err
    assert "16 mm tall is too short for panda8 to grasp from the side" in err


def test_a_carried_vial_too_short_to_grasp_above_its_support_is_refused(tmp_path, capsys):
    err, where = _refused(tmp_path, capsys, {"height": "30 mm", "capacity": "6 mL", "max_carry": "6 mL"})
    assert f"{where} vial: 30 mm tall is too short for panda8 to grasp from the side" in err
    assert "at least 39.6 mm" in err


def test_a_bottle_too_heavy_when_filled_is_refused(tmp_path, capsys):
    changes = {"radius": "35 mm", "height": "200 mm", "capacity": "600 mL", "contents": {"nacl": "2 kg"}}
    err, where = _refused(tmp_path, capsys, changes, vessel_index=2)
    assert f"{where} bottle: 2." in err and "kg carried" in err and "more than the hand carries: 2.27 kg" in err


def test_the_same_vessels_left_in_place_are_not_refused(tmp_path, capsys):
    """A dish the robot never carries (max_carry 0 mL) may be as wide as the bench needs."""
    assert glassware.carry_refusals(load_lab(LAB)) == []
    data = yaml.safe_load(LAB.read_text())
    data["vessels"][1].update(kind="beaker", radius="40 mm", capacity="150 mL", max_carry="0 mL")
    data["reagents"] = {"water": "bottle"}
    path = tmp_path / "lab.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert glassware.carry_refusals(load_lab(path)) == []


def _narrow_beaker_bench(tmp_path):
    """The curves bench with a 100 mL beaker (inner radius 24.5 mm) on the hotplate instead of its Petri dish."""
    data = yaml.safe_load((Path(__file__).parents[1] / "trees" / "campaigns" / "curves_lab.yaml").read_text())
    dish = next(v for v in data["vessels"] if v["id"] == "dish")
    dish.update({"kind": "beaker", "radius": "26 mm", "height": "70 mm", "wall": "1.5 mm", "capacity": "100 mL"})
    dish["tag"] = {"id": 0, "size": "25 mm"}
    path = tmp_path / "narrow.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    lab = load_lab(path)
    robot = load_robot(lab.robot.model)
    scene = Scene.from_lab(lab, robot.home)
    return ChemlabSamplers(robot, lab, scene, rng=0), lab, scene


@pytest.mark.parametrize("stock", ["kno3_beaker", "alum_beaker"])
def test_a_powders_pour_lands_in_a_narrow_beaker_at_every_tilt_it_may_reach(tmp_path, stock):
    """A powder leaves the lip at speed (the simulator's stream: the planner does not know it): from the pour pose a
    stock's lip is 45-56 mm above a 100 mL beaker's rim and the stream lands 23-42 mm from its centre, outside its
    24.5 mm opening, on either side of 90 degrees of tilt. The pour pose's offsets lower the stock at each tilt until
    its body over the target is a few mm above the rim, the lip over the centre: from the onset to the controllers'
    tilt limit the simulator's stream lands inside the opening, and no part of the stock comes down on the rim."""
    cs, lab, scene = _narrow_beaker_bench(tmp_path)
    ((grasp,),), _ = found(cs.grasps.sample(stock), 1)
    (((q,),)), failures = found(cs.pours.sample(stock, grasp, "dish", Pose("dish", scene.poses["dish"])), 1)
    assert q.offsets, failures
    target = lab.vessels["dish"]
    centre = scene.poses["dish"][:3, 3]
    rim_z = centre[2] + target.height_m
    opening = target.radius_m - target.wall_m - 0.002  # the simulator's landing margin
    rows = np.array(q.offsets)
    rows[:, 1:] = (cs.model.base[:3, :3] @ rows[:, 1:].T).T
    onset = cs.pours.onset_tilt(stock)
    unaided, aimed = [], []
    for tilt, body, lip in cs.pours.path(q.q, lab.vessels[stock], grasp, q.pour_direction):
        # the simulator throws a powder along the vessel's radius at the lip (past 90 degrees it points back)
        radial = lip[:2] - body[-RIM_POINTS:, :2].mean(axis=0)
        radial /= np.linalg.norm(radial)
        offset = (
            np.zeros(3) if tilt < rows[0, 0] else np.array([np.interp(tilt, rows[:, 0], rows[:, k]) for k in (1, 2, 3)])
        )
        moved = body + offset
        over = np.hypot(moved[:, 0] - centre[0], moved[:, 1] - centre[1]) <= target.radius_m
        assert not over.any() or moved[over, 2].min() > rim_z + 0.005, math.degrees(tilt)
        if tilt < onset:
            continue
        for shift, out in ((np.zeros(3), unaided), (offset, aimed)):
            fall = lip[2] + shift[2] - rim_z
            landing = lip[:2] + shift[:2] + STREAM_SPEED_SOLID_M_S * math.sqrt(2 * fall / 9.81) * radial
            out.append(float(np.hypot(*(landing - centre[:2]))))
    assert max(unaided) > opening  # held where the pour pose is, the powder would miss
    assert max(aimed) < 0.8 * opening, (max(aimed), opening)
