"""The robots' URDFs, generated at run time from pybullet_data's ``franka_panda/panda.urdf``.

One source of truth: both panda7 and panda8 are edits of the URDF that ships with
pybullet_data, written into a cache folder with every mesh referred to by its absolute path
(nothing is copied into the repository). A cached file is keyed by everything it is made
from: the source URDF's contents, the pybullet_data folder it was found in (the meshes'
paths are written into the file, so a second virtual environment never reads the first
one's meshes, and a deleted environment's file is never used), this generator's source and
the robot's name. pinocchio and pybullet load the same generated file, so they see the same
kinematics and the same link frames.

Edits made to the shipped file, for both robots:

* arm joint limits (position, velocity) set to libfranka's (``rate_limiting.h``, see
  shared/reference/facts.md) instead of the URDF's wider hard limits, so that every
  planner and the simulator respect the limits the real arm enforces;
* named links ``flange`` (Franka's flange, the same frame as ``panda_link8``) and ``tcp``
  (the tool centre point between the fingertips, 0.1034 m along the hand's z axis: Franka
  Hand's documented flange-to-TCP distance).

panda8 (the paper's 8-DoF arm) adds a Dynamixel XM540-W150 servo between the flange and the
hand, see :data:`SERVO`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data
from lxml import etree

ARM_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGER_JOINTS = ["panda_finger_joint1", "panda_finger_joint2"]
SERVO_JOINT = "servo_joint"  # panda8 only (panda_joint8 is already the fixed link7-to-flange joint)

# libfranka rate_limiting.h (facts.md)
PANDA_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
PANDA_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
PANDA_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
PANDA_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
PANDA_JERK = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])

TCP_OFFSET_M = 0.1034  # Franka Hand: flange (= hand frame origin) to the TCP between the fingertips


@dataclass(frozen=True)
class ServoMount:
    """How panda8's servo sits between the flange and the hand, and its limits.

    Mounting: an L-bracket on the flange holds the servo so that its output axis is
    perpendicular to the flange axis, ``axis_below_flange_m`` below the flange face. The
    hand is bolted to the servo horn (through an adapter plate) with its approach axis (hand
    z) along the servo axis. With the flange pointing down, the gripper therefore approaches
    horizontally ("flat, parallel to the floor", as the paper has it) while the arm keeps
    its comfortable flange-down posture; turning the servo rolls the gripper about its
    approach, which tilts a side-grasped vessel sideways for pouring. At servo angle 0 the
    fingers close horizontally (hand y is horizontal), and the mount keeps Franka's -45 deg
    yaw of the hand, so panda_joint7 = pi/4 points the approach along the base's +x axis.

    Offsets: the servo's axis is 60 mm below the flange face (a 31 mm bracket above the
    58.5 mm servo body) and the hand sits 50 mm in front of the horn (an adapter plate):
    the Franka Hand is 0.2 m wide, and nearer the flange its ends would sweep into links 6
    and 7 as the servo rolls it (with the axis 40 mm below the flange, every servo angle
    beyond +-0.9 rad at the home pose collided); at these offsets the hand rolls through
    the whole +-2 rad at the home pose without touching the arm.

    Limits (the XM540-W150 datasheet: 360 deg position range, about 53 rpm = 5.5 rad/s
    no-load at 12 V, stall torque 7.3 N m; profile acceleration and jerk are not published
    as such): +-2.0 rad is enough to empty a beaker in either direction (a pour needs about
    1.6-1.9 rad) while keeping the hand's cable from winding up; 2.0 rad/s is a little over
    a third of the no-load speed, so the servo is not speed-saturated with a full 250 mL
    beaker (about 0.35 kg at ~0.05 m: 0.2 N m static); 6 rad/s^2 and 60 rad/s^3 keep the
    liquid's sloshing slow against the arm's own (a 10 Hz position loop bandwidth times
    the acceleration bound for the jerk).
    """

    axis_below_flange_m: float = 0.060
    horn_to_hand_m: float = 0.050
    body_size_m: tuple = (0.0585, 0.0335, 0.044)  # along servo x (= flange axis), y, z (= servo axis)
    bracket_thickness_m: float = 0.011
    mass_kg: float = 0.165 + 0.060  # servo + bracket and adapter plate
    lower: float = -2.0
    upper: float = 2.0
    velocity: float = 2.0
    acceleration: float = 6.0
    jerk: float = 60.0


SERVO = ServoMount()


def source_urdf() -> Path:
    """pybullet_data's Panda URDF, the single source both robots are generated from."""
    path = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    if not path.is_file():
        raise FileNotFoundError(f"pybullet_data has no franka_panda/panda.urdf at {path}")
    return path


def cache_dir() -> Path:
    """``$CHEMBT_CACHE`` or ``~/.cache/chembt`` (a temp dir if neither is writable)."""
    base = os.environ.get("CHEMBT_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "chembt")
    path = Path(base) / "robots"
    try:
        path.mkdir(parents=True, exist_ok=True)
        return path
    except OSError:
        path = Path(tempfile.gettempdir()) / "chembt-cache" / "robots"
        path.mkdir(parents=True, exist_ok=True)
        return path


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _sub(parent, tag, **attrs):
    return etree.SubElement(parent, tag, {k: str(v) for k, v in attrs.items()})


def _add_fixed_link(robot, name: str, parent: str, xyz=(0, 0, 0), rpy=(0, 0, 0)) -> None:
    link = _sub(robot, "link", name=name)
    inertial = _sub(link, "inertial")
    _sub(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    _sub(inertial, "mass", value="0.0")
    _sub(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
    joint = _sub(robot, "joint", name=f"{name}_joint", type="fixed")
    _sub(joint, "parent", link=parent)
    _sub(joint, "child", link=name)
    _sub(joint, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _box_link(robot, name: str, size, centre, mass: float) -> None:
    link = _sub(robot, "link", name=name)
    inertial = _sub(link, "inertial")
    _sub(inertial, "origin", xyz=_fmt(centre), rpy="0 0 0")
    _sub(inertial, "mass", value=f"{mass:.6g}")
    a, b, c = size
    _sub(
        inertial,
        "inertia",
        ixx=f"{mass * (b * b + c * c) / 12:.6g}",
        ixy="0",
        ixz="0",
        iyy=f"{mass * (a * a + c * c) / 12:.6g}",
        iyz="0",
        izz=f"{mass * (a * a + b * b) / 12:.6g}",
    )
    for tag in ("visual", "collision"):
        element = _sub(link, tag)
        _sub(element, "origin", xyz=_fmt(centre), rpy="0 0 0")
        geometry = _sub(element, "geometry")
        _sub(geometry, "box", size=_fmt(size))
        if tag == "visual":
            material = _sub(element, "material", name="servo_black")
            _sub(material, "color", rgba="0.1 0.1 0.1 1")


def _edit(tree: etree._ElementTree, name: str, mesh_root: Path) -> None:
    robot = tree.getroot()
    robot.set("name", name)
    for mesh in robot.iter("mesh"):
        filename = mesh.get("filename")
        if filename.startswith("package://"):
            filename = filename[len("package://") :]
        mesh.set("filename", str((mesh_root / filename).resolve()))
    joints = {j.get("name"): j for j in robot.findall("joint")}
    for i, joint_name in enumerate(ARM_JOINTS):
        joint = joints[joint_name]
        limit = joint.find("limit")
        limit.set("lower", f"{PANDA_LOWER[i]:.10g}")
        limit.set("upper", f"{PANDA_UPPER[i]:.10g}")
        limit.set("velocity", f"{PANDA_VELOCITY[i]:.10g}")
        safety = joint.find("safety_controller")
        if safety is not None:
            safety.set("soft_lower_limit", f"{PANDA_LOWER[i]:.10g}")
            safety.set("soft_upper_limit", f"{PANDA_UPPER[i]:.10g}")
    _add_fixed_link(robot, "flange", "panda_link8")
    if name == "panda8":
        hand_joint = joints["panda_hand_joint"]
        rpy = hand_joint.find("origin").get("rpy").split()  # Franka's -45 deg hand yaw
        yaw = float(rpy[2])
        body = SERVO.body_size_m
        # servo body: centred on the axis across it, behind the horn face along the axis
        _box_link(robot, "servo", body, (0.0, 0.0, -body[2] / 2), SERVO.mass_kg)
        mount = _sub(robot, "joint", name="servo_mount", type="fixed")
        _sub(mount, "parent", link="panda_link8")
        _sub(mount, "child", link="servo")
        # servo z (its axis) = flange x after the hand yaw; servo x = -flange z
        _sub(mount, "origin", xyz=_fmt((0, 0, SERVO.axis_below_flange_m)), rpy=_fmt((0, np.pi / 2, yaw)))
        horn = _sub(robot, "link", name="servo_horn")
        inertial = _sub(horn, "inertial")
        _sub(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        _sub(inertial, "mass", value="0.0")
        _sub(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
        joint8 = _sub(robot, "joint", name=SERVO_JOINT, type="revolute")
        _sub(joint8, "origin", xyz="0 0 0", rpy="0 0 0")
        _sub(joint8, "parent", link="servo")
        _sub(joint8, "child", link="servo_horn")
        _sub(joint8, "axis", xyz="0 0 1")
        _sub(
            joint8,
            "limit",
            effort="7.3",
            lower=f"{SERVO.lower:.10g}",
            upper=f"{SERVO.upper:.10g}",
            velocity=f"{SERVO.velocity:.10g}",
        )
        hand_joint.find("parent").set("link", "servo_horn")
        hand_joint.find("origin").set("xyz", _fmt((0, 0, SERVO.horn_to_hand_m)))
        hand_joint.find("origin").set("rpy", "0 0 0")
    _add_fixed_link(robot, "tcp", "panda_hand", xyz=(0, 0, TCP_OFFSET_M))


def cache_key(source: Path, name: str) -> str:
    """What a generated URDF is made from, hashed: the source's bytes and where it lies (its meshes'
    absolute paths are written into the file), this generator's source, and the robot's name."""
    digest = hashlib.sha256()
    for part in (source.read_bytes(), str(source.resolve()).encode(), Path(__file__).read_bytes(), name.encode()):
        digest.update(hashlib.sha256(part).digest())  # each part hashed alone: no two inputs run into each other
    return digest.hexdigest()[:16]


def generate_urdf(name: str) -> Path:
    """Write (once) and return the absolute path of robot ``name``'s URDF ("panda7"/"panda8")."""
    if name not in ("panda7", "panda8"):
        raise ValueError(f"unknown robot {name!r}: expected panda7 or panda8")
    source = source_urdf()
    target = cache_dir() / f"{name}-{cache_key(source, name)}.urdf"
    if target.is_file():
        return target
    parser = etree.XMLParser(remove_blank_text=True, resolve_entities=False, no_network=True)
    tree = etree.parse(str(source), parser)
    _edit(tree, name, source.parent)
    data = etree.tostring(tree, pretty_print=True, xml_declaration=True, encoding="utf-8")
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=target.name, suffix=".tmp")
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)
    os.replace(tmp, target)  # atomic: parallel processes never see half a file
    return target
