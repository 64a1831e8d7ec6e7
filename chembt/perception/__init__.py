"""Perception: vessel poses from AprilTags seen by the in-hand camera, and turbidity.

- ``apriltag``: detection and pose of AprilTag 36h11 markers in one image.
- ``scene``: SceneEstimator, fusing detections over views into upright vessel poses.
- ``views``: camera poses that see a tag; Look, a non-blocking visit of views.
- ``service``: Perception on a backend (look_around before planning, refine before a
  grasp), ``refine_hook`` for the executive, ``perceived_lab`` for the planner.
- ``turbidity``: the dish's turbidity from an image (Hough circle, mean HSV V).
"""

from chembt.perception.service import Perception, perceived_lab, refine_hook

__all__ = ["Perception", "perceived_lab", "refine_hook"]
