"""Collision checking with python-fcl: the robot, the object it holds, and the lab.

    from chembt.collision import CollisionWorld
    world = CollisionWorld.from_lab(robot, lab, margin=0.01)   # or CollisionWorld(robot)
    world.add_box(name, T, (x, y, z))          # T: pose of the box's centre
    world.add_cylinder(name, T, (radius, h))   # T: pose of the centre, axis along T's z
    world.add_vessel(vessel)                    # a layout Vessel on its bottom-centre pose
    world.set_pose(name, T); world.remove(name); world.names
    world.attach(name, T_grasped_object, ("cylinder", (r, h)), T_tcp_grasped=T)  # hang it from the tcp
    world.attach_vessel(vessel, side_grasp(r, h))   # take a scene vessel into the hand
    world.detach(q=None)                        # with q: leave it in the scene where it is at q
    world.allow(a, b); world.disallow(a, b)     # link / scene names, or the groups "robot", "attached"
    world.in_collision(q) -> bool               # plain Python bool, margin included
    world.is_valid(q) -> bool                   # limits + collisions (an OMPL validity checker)
    world.contacts(q) -> [(a, b), ...]          # what touches what
    world.distance(q) -> float                  # smallest clearance over checked pairs (0 if touching)

What is in it:

* the robot's links as convex pieces, the convex hulls of their collision meshes (what
  pybullet collides too; :mod:`chembt.collision.geometry`), placed by pinocchio's forward
  kinematics, each with a bounding box for the broad phase; the fingers stand fully open
  (``robot.finger_position``, 0.04 m each), the widest they get, so a closed grip is covered;
* the held object, hung from the TCP, with contact against the hand and fingers holding
  it ignored;
* the scene from a lab layout: the table as a box whose top is z = 0 (the robot's base
  link stands on it: that contact is ignored), each device as a box on its footprint, each
  vessel as a cylinder on its bottom centre;
* self-collision between links on joints that are neither the same nor adjacent, not
  touching at the home configuration, and that come within 1 cm of each other in at least
  one of 5000 random configurations (MoveIt's setup assistant filters pairs the same way;
  panda7 keeps 22 of its 39 non-adjacent pairs, panda8 27 of 48; cached next to the URDF);
* ``margin``: a pair closer than this counts as a collision (fcl distance).

Frames: everything is in the robot's base frame, where the robot's FK answers; a lab whose
robot base is not at the world origin is moved into it by ``from_lab``.

Thread safety: the fcl objects of the robot are per thread; the scene may be changed only
while no other thread checks.
"""

from chembt.collision.geometry import Shape, robot_shapes
from chembt.collision.world import ATTACHED, ROBOT, CollisionWorld

__all__ = ["CollisionWorld", "Shape", "robot_shapes", "ATTACHED", "ROBOT"]
