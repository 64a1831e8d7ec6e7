"""A USB or network camera through OpenCV (``cv2.VideoCapture``)."""

from __future__ import annotations

import cv2
import numpy as np

from chembt.capabilities import Camera, CameraIntrinsics, Clock, Image
from chembt.errors import DeviceError


class OpenCVCamera(Camera):
    """A USB or network camera through ``cv2.VideoCapture`` (a device index, a path or a URL)."""

    def __init__(self, source, spec, clock: Clock, pose_fn=None):
        self.device_id = "camera"
        self.source = source
        self.spec = spec
        self._clock = clock
        self._pose_fn = pose_fn
        self._capture = cv2.VideoCapture(source)
        if not self._capture.isOpened():
            raise DeviceError(f"camera {source!r}: OpenCV cannot open it")

    def capture(self) -> Image:
        ok, frame = self._capture.read()
        if not ok or frame is None:
            raise DeviceError(f"camera {self.source!r}: no frame")
        rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        if rgb.shape[:2] != (self.spec.height, self.spec.width):
            raise DeviceError(
                f"camera {self.source!r}: frames are {rgb.shape[1]}x{rgb.shape[0]}, "
                f"the layout says {self.spec.width}x{self.spec.height}"
            )
        return Image(rgb, self._clock.now())

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.spec.width, self.spec.height, np.asarray(self.spec.K, float))

    def pose(self) -> np.ndarray:
        if self._pose_fn is None:
            raise DeviceError("camera: its pose needs the arm's joint states (no arm connected)")
        return self._pose_fn()

    def close(self) -> None:
        self._capture.release()
