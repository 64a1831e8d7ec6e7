"""The 3-D view in the browser (viser): live during ``chembt run --view``, replayed by ``chembt view``.

One :class:`SceneView` draws what a :class:`chembt.view.state.SceneState` knows: the arm
(the URDF chembt.robots.urdf generates, through viser's URDF helper), the table and the
devices as boxes, each vessel as a glass cylinder with its contents' level (solid and
liquid) inside, the planned TCP path, the camera's frustum with its last image, and a
panel with the step, the running skill, its feedback and progress. :class:`LiveBrowserView`
feeds it from the run's record as events are written; :class:`ReplayView` from a record
on disk, with a time slider and a play button. viser is needed here only (imported by
nothing else in chembt).
"""

from __future__ import annotations

import contextlib
import io
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import viser
from viser.extras import ViserUrdf

from chembt.bt.record import read_events
from chembt.errors import InputError
from chembt.robots import load_robot
from chembt.robots.urdf import generate_urdf
from chembt.view.state import Replay, SceneState, matrix, pose7

GLASS = (200, 225, 240)
LIQUID = (60, 130, 220)
SOLID = (245, 245, 235)
IMAGE_WIDTH = 320  # the last camera image, shrunk for the panel and the frustum


def _wxyz_xyz(p7) -> tuple[tuple, tuple]:
    return tuple(p7[3:7]), tuple(p7[:3])


def load_image(path: Path | None) -> np.ndarray | None:
    """An image file as RGB, IMAGE_WIDTH wide (None when there is none or it cannot be read)."""
    if path is None:
        return None
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        return None
    h, w = bgr.shape[:2]
    small = cv2.resize(bgr, (IMAGE_WIDTH, max(1, round(h * IMAGE_WIDTH / w))), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_BGR2RGB)


class SceneView:
    """The scene of one run in a viser server, redrawn by :meth:`show`."""

    def __init__(self, server: viser.ViserServer, scene: dict, title: str = "chembt"):
        self.server = server
        self.scene_info = scene
        self.robot = load_robot(scene["robot"])
        self.base = matrix(scene["base"])
        s = server.scene
        s.set_up_direction("+z")
        server.initial_camera.position = (1.1, -0.75, 0.7)  # beside and above the bench, facing the arm
        server.initial_camera.look_at = (0.42, 0.0, 0.12)
        table = scene["table"]
        thickness = float(table["thickness_m"])
        s.add_box(
            "/bench/table",
            color=(180, 160, 130),
            dimensions=(float(table["size_m"][0]), float(table["size_m"][1]), thickness),
            position=(float(table["center_xy"][0]), float(table["center_xy"][1]), -thickness / 2),
        )
        for did, d in scene["devices"].items():
            wxyz, xyz = _wxyz_xyz(d["pose"])
            size = d["size_m"]
            s.add_box(
                f"/bench/{did}",
                color=(90, 95, 105),
                dimensions=tuple(size),
                wxyz=wxyz,
                position=(xyz[0], xyz[1], xyz[2] + size[2] / 2),
            )
            s.add_label(f"/bench/{did}/label", did, position=(0, 0, size[2] / 2 + 0.02), font_screen_scale=0.7)
        wxyz, xyz = _wxyz_xyz(scene["base"])
        s.add_frame("/robot", show_axes=False, wxyz=wxyz, position=xyz)
        self.urdf = ViserUrdf(server, generate_urdf(scene["robot"]), root_node_name="/robot")
        self.joints = list(self.urdf.get_actuated_joint_names())
        self.vessels = {}
        for vid, v in scene["vessels"].items():
            wxyz, xyz = _wxyz_xyz(v["pose"])
            frame = s.add_frame(f"/vessels/{vid}", show_axes=False, wxyz=wxyz, position=xyz)
            r, h = float(v["radius_m"]), float(v["height_m"])
            s.add_cylinder(
                f"/vessels/{vid}/glass", radius=r, height=h, color=GLASS, opacity=0.35, position=(0, 0, h / 2)
            )
            solid = s.add_cylinder(f"/vessels/{vid}/solid", radius=0.96 * r, height=1e-4, color=SOLID, visible=False)
            liquid = s.add_cylinder(
                f"/vessels/{vid}/liquid", radius=0.95 * r, height=1e-4, color=LIQUID, opacity=0.7, visible=False
            )
            s.add_label(f"/vessels/{vid}/label", vid, position=(0, 0, h + 0.02), font_screen_scale=0.7)
            self.vessels[vid] = (frame, solid, liquid)
        cam = scene["camera"]
        self.camera = s.add_camera_frustum(
            "/camera",
            fov=float(cam["fov_y_rad"]),
            aspect=cam["width"] / cam["height"],
            scale=0.035,
            color=(220, 120, 30),
        )
        self.T_link_camera = matrix(cam["T_link_camera"])
        self.path: viser.SplineCatmullRomHandle | None = None
        self._path_key: tuple | None = None
        self._image_key = None
        self.title = server.gui.add_markdown(f"**{title}**")
        self.panel = server.gui.add_markdown("waiting for the run to start")
        self.progress = server.gui.add_progress_bar(0.0, visible=False)
        self.image = server.gui.add_image(
            np.zeros((240, IMAGE_WIDTH, 3), dtype=np.uint8), label="camera: last image", visible=False
        )

    def configuration(self, q, width) -> np.ndarray:
        """The URDF's actuated joints from the arm's joints and the gripper's opening."""
        values = dict(zip(self.robot.joint_names, np.asarray(q, dtype=float)))
        finger = 0.5 * float(width) if width is not None else 0.04
        return np.array([values.get(name, finger if "finger" in name else 0.0) for name in self.joints])

    def show(
        self, state: SceneState, image: np.ndarray | None = None, image_key=None, skill: tuple | None = None
    ) -> None:
        """Draw ``state``; ``skill`` (name, feedback, progress) overrides the state's (the live run knows better)."""
        if state.q is not None:
            self.urdf.update_cfg(self.configuration(state.q, state.width))
            T = (
                self.base
                @ self.robot.fk(np.asarray(state.q)[: self.robot.dof], self.scene_info["camera"]["link"])
                @ self.T_link_camera
            )
            self.camera.wxyz, self.camera.position = _wxyz_xyz(pose7(T))
        for vid, (frame, solid, liquid) in self.vessels.items():
            if vid in state.poses:
                frame.wxyz, frame.position = _wxyz_xyz(state.poses[vid])
            total_h, solid_h = state.level(vid)
            _level(solid, 0.0, solid_h)
            _level(liquid, solid_h, total_h)
        key = (state.path_node, len(state.path), tuple(state.path[-1]) if state.path else None)
        if key != self._path_key:
            self._path_key = key
            if self.path is not None:
                self.path.remove()
                self.path = None
            if len(state.path) >= 2:
                self.path = self.server.scene.add_spline_catmull_rom(
                    "/path", points=np.asarray(state.path), color=(230, 60, 140), thickness=0.004
                )
        if image is not None and image_key != self._image_key:
            self._image_key = image_key
            self.image.image = image
            self.image.visible = True
            self.camera.image = image
        name, feedback, progress = skill if skill is not None else (state.skill, state.feedback, state.progress)
        lines = [
            f"**t = {state.t:.1f} s**" + (f" · {state.outcome}" if state.outcome else ""),
            f"**step:** {state.step or '–'}",
            f"**skill:** {name or '–'}",
            f"**feedback:** {feedback or '–'}",
        ]
        if progress and progress[1]:
            lines.append(
                f"**progress:** {float(progress[0]):.2f} of {float(progress[1]):.2f} {progress[2] or ''}".rstrip()
            )
        if state.fault:
            lines.append(f"**fault:** {state.fault}")
        self.panel.content = "\n\n".join(lines)
        if progress and progress[1]:
            self.progress.visible = True
            self.progress.value = float(max(0.0, min(100.0, 100.0 * float(progress[0]) / float(progress[1]))))  # type: ignore[misc]  # assignable at run time; viser types it read-only
        else:
            self.progress.visible = False


def _level(handle, bottom: float, top: float) -> None:
    height = top - bottom
    handle.visible = height > 1e-4
    if handle.visible:
        handle.height = height
        handle.position = (0.0, 0.0, bottom + height / 2)


def start_server(port: int, label: str) -> viser.ViserServer:
    """A viser server on localhost (InputError naming the port when it cannot listen there)."""
    try:
        with contextlib.redirect_stdout(
            io.StringIO()
        ):  # viser prints a banner whatever verbose says: we print the address
            server = viser.ViserServer(host="127.0.0.1", port=port, label=label, verbose=False)
    except OSError as exc:
        raise InputError(f"--port {port}: cannot serve the view there ({exc.strerror or exc})") from None
    if port and server.get_port() != port:  # viser moves on to the next free port; a user who named one wants it
        stop_server(server)
        raise InputError(f"--port {port}: in use (another program listens there); give another port")
    return server


def stop_server(server: viser.ViserServer) -> None:
    with contextlib.redirect_stdout(io.StringIO()):  # and "(viser) Server stopped"
        server.stop()


class LiveBrowserView:
    """The view during a run: fed by the record's events, redrawn at most ``refresh_hz`` a wall second."""

    refresh_hz = 10.0

    def __init__(self, record, robot_name: str, port: int = 8080):
        self.record = record
        self.server = start_server(port, "chembt run")
        self.url = f"http://127.0.0.1:{self.server.get_port()}"
        self.state = SceneState()
        self.scene: SceneView | None = None
        self._last = 0.0
        record.listeners.append(self.state.apply)

    def on_status(self, node, t: float) -> None:
        pass

    def update(self, executive, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < 1.0 / self.refresh_hz:
            return
        self._last = now
        if self.state.scene is None:
            return
        if self.scene is None:
            self.scene = SceneView(
                self.server, self.state.scene, title=f"chembt run: {Path(self.state.scene.get('lab_path', '')).stem}"
            )
        self.state.t = executive.clock.now()
        skill = None
        running = executive.running_skills() if hasattr(executive, "running_skills") else []
        if running:
            s = running[-1]
            skill = (s.name, s.feedback_message, s.progress)
        image_path = self._last_image()
        self.scene.show(
            self.state,
            load_image(image_path) if image_path is not None and image_path != self.scene._image_key else None,
            image_key=image_path,
            skill=skill,
        )

    def _last_image(self) -> Path | None:
        directory = getattr(self.record, "directory", None)
        if directory is None or not (Path(directory) / "images").is_dir():
            return None
        newest = max((Path(directory) / "images").glob("*.png"), key=lambda p: p.stat().st_mtime, default=None)
        return newest

    def close(self, outcome) -> None:
        if self.scene is not None:
            self.scene.show(self.state)
        stop_server(self.server)


class ReplayView:
    """A record replayed in the view, with a time slider, play and a speed."""

    def __init__(self, directory: str | Path, port: int = 8080, at: float | None = None):
        directory = Path(directory)
        if not (directory / "events.jsonl").is_file():
            raise InputError(f"{directory}: not a run record (no events.jsonl)")
        self.replay = Replay(read_events(directory), directory)
        self.server = start_server(port, f"chembt view {directory.name}")
        self.url = f"http://127.0.0.1:{self.server.get_port()}"
        first = self.replay.at(self.replay.end)
        self.scene = SceneView(self.server, first.scene, title=f"chembt view: {directory}")
        gui = self.server.gui
        start = round(self.replay.start, 1)
        if at is not None and not start <= at <= self.replay.end:
            raise InputError(f"--at {at:g}: the record runs from {start:g} to {self.replay.end:.1f} s")
        self.slider = gui.add_slider(
            "time (s)",
            min=start,
            max=round(self.replay.end, 1),
            step=0.1,
            initial_value=round(at if at is not None else start, 1),
        )
        self.playing = gui.add_checkbox("play", initial_value=False)
        self.speed = gui.add_dropdown("speed", options=("1x", "5x", "20x", "100x"), initial_value="5x")
        self._lock = threading.Lock()
        self.slider.on_update(lambda _event: self.show(self.slider.value))
        self.show(self.slider.value)

    def show(self, t: float) -> None:
        with self._lock:
            state = self.replay.at(float(t))
            path = self.replay.image_at(float(t))
            self.scene.show(
                state, load_image(path) if path is not None and path != self.scene._image_key else None, image_key=path
            )

    def serve(self, period_s: float = 0.1) -> None:
        """Until Ctrl-C: advance the slider while "play" is ticked."""
        while True:
            time.sleep(period_s)
            if self.playing.value:
                speed = float(self.speed.value.rstrip("x"))
                t = self.slider.value + speed * period_s
                if t >= self.replay.end:
                    t, self.playing.value = self.replay.end, False  # type: ignore[misc]  # assignable at run time; viser types it read-only
                self.slider.value = round(t, 1)  # type: ignore[misc]  # assignable at run time; viser types it read-only

    def stop(self) -> None:
        stop_server(self.server)
