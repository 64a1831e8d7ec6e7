"""Motion: constrained and free planning with OMPL, and time parameterisation with Ruckig."""

from chembt.motion.trajectory import Trajectory

__all__ = ["Trajectory"]
