"""chembt: chemistry experiments on a general-purpose robot arm.

XDL in, task and motion planning in the middle, a py_trees behaviour tree of skill
plugins out, run on a pybullet simulation of the lab or on real hardware.
"""

__version__ = "0.1.0"
