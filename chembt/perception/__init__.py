"""Perception: AprilTag poses from the in-hand camera (apriltag, scene), turbidity (turbidity)."""
