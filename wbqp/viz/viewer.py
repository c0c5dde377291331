"""meshcat: the robot and its balance markers, live or as a self-contained HTML recording.

A `Track` is what a run shows: per tick, the URDF configuration, the CoM (blue sphere, and
its ground projection), the multibody ZMP (red) and its reference (green), the support
polygon (a line loop), the limb targets (yellow), and for walks the planned footprints.
Tracks come from a finished run (`from_run`) or a saved one (`from_npz`); the viewer never
runs inside the timed tick: a run is computed, then played.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
import zmq
from pinocchio.visualize import MeshcatVisualizer

from wbqp.errors import InputError
from wbqp.outputs import write_atomic
from wbqp.robot import Robot
from wbqp.types import FEET, FloatArray
from wbqp.zmp import support_polygon

AWAY = (0.0, 0.0, -100.0)  # [m] where a hidden marker waits
COLOURS = {
    "com": 0x1F77B4,
    "zmp": 0xD62728,
    "zmp_ref": 0x2CA02C,
    "target": 0xFFB000,
    "polygon": 0x333333,
}


@dataclass
class Track:
    robot: Robot
    t: FloatArray  # (T,) [s]
    q: FloatArray  # (T, nq) URDF configurations
    com: FloatArray  # (T, 3)
    zmp: FloatArray  # (T, 2)
    zmp_ref: FloatArray  # (T, 2)
    target_ref: FloatArray  # (T, 4, 3), NaN where none
    polygons: list[FloatArray]  # distinct support polygons (k, 2)
    polygon_index: np.ndarray  # (T,) index into polygons
    footprints: FloatArray  # (F, 4, 3) sole corners of planned footprints

    @classmethod
    def from_arrays(
        cls, robot: Robot, arrays: dict[str, np.ndarray], footprints: FloatArray | None = None
    ) -> Track:
        q_full = arrays["q"]
        q = robot.from_full(q_full)
        model, data = robot.model, robot.model.createData()
        support = arrays["support"]
        keys: dict[tuple[float, ...], int] = {}
        polygons: list[FloatArray] = []
        index = np.zeros(len(q), dtype=int)
        for k in range(len(q)):
            pin.framesForwardKinematics(model, data, q[k])
            corners = [
                robot.soles[foot].corners(data.oMf[robot.limbs[foot].frame_id])
                for i, foot in enumerate(FEET)
                if support[k, i] or not support[k].any()  # none (a sim's fall): both
            ]
            hull = support_polygon(np.vstack(corners))
            key = tuple(np.round(hull.ravel(), 4))
            if key not in keys:
                keys[key] = len(polygons)
                polygons.append(hull)
            index[k] = keys[key]
        return cls(
            robot=robot,
            t=arrays["t"],
            q=q_full,
            com=arrays["com"],
            zmp=arrays["zmp"],
            zmp_ref=arrays["zmp_ref"],
            target_ref=arrays["target_ref"],
            polygons=polygons,
            polygon_index=index,
            footprints=np.zeros((0, 4, 3)) if footprints is None else footprints,
        )

    @classmethod
    def from_npz(cls, path: Path) -> Track:
        """A saved run (`wbqp.record.read_run` checks it first)."""
        from wbqp.record import read_run

        robot, arrays = read_run(path)
        return cls.from_arrays(robot, arrays, arrays.get("footprints"))


class Scene:
    """The robot (pinocchio's meshcat visualizer) and the markers, in one meshcat viewer."""

    def __init__(self, track: Track, vis: meshcat.Visualizer) -> None:
        robot = track.robot
        self.vis = vis
        self.track = track
        # a three-quarter front view (meshcat's camera frame is y-up; it looks at the origin)
        height = float(np.max(track.com[:, 2]))  # [m], about half the robot's height
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [3.0 * height, 1.0 * height, 2.0 * height]
        )
        markers = vis["markers"]
        markers["com"].set_object(g.Sphere(0.035), _material("com"))
        markers["com_ground"].set_object(g.Cylinder(0.004, 0.03), _material("com", 0.6))
        markers["zmp"].set_object(g.Sphere(0.022), _material("zmp"))
        markers["zmp_ref"].set_object(g.Sphere(0.016), _material("zmp_ref"))
        for i in range(4):
            markers[f"target_{i}"].set_object(g.Sphere(0.025), _material("target", 0.8))
        for i, hull in enumerate(track.polygons):
            points = np.hstack([hull, np.full((len(hull), 1), 0.002)]).T
            line = g.LineLoop(
                g.PointsGeometry(points), g.LineBasicMaterial(color=COLOURS["polygon"], linewidth=3)
            )
            markers[f"polygon_{i}"].set_object(line)
        for i, corners in enumerate(track.footprints):
            points = np.hstack([corners[:, :2], np.full((4, 1), 0.001)]).T
            line = g.LineLoop(g.PointsGeometry(points), g.LineBasicMaterial(color=0x888888))
            vis["footprints"][f"{i}"].set_object(line)
        # the robot last: its meshes are megabytes, the markers show up at once
        model, collision, visual = pin.buildModelsFromUrdf(
            str(robot.urdf_path), robot.package_dirs, pin.JointModelFreeFlyer()
        )
        self.viz = MeshcatVisualizer(model, collision, visual)
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName="robot")

    def show(self, k: int, target: Any | None = None) -> None:
        """Draw tick k, on the live viewer or on an animation frame `target`."""
        track = self.track
        node = self.vis if target is None else target
        if target is None:
            self.viz.display(track.q[k])
        else:
            self._display_frame(target, track.q[k])
        markers = node["markers"]
        com = track.com[k]
        markers["com"].set_transform(tf.translation_matrix(com))
        ground = tf.translation_matrix([com[0], com[1], 0.002]) @ tf.rotation_matrix(
            np.pi / 2, [1, 0, 0]
        )
        markers["com_ground"].set_transform(ground)
        markers["zmp"].set_transform(tf.translation_matrix([*track.zmp[k], 0.0]))
        markers["zmp_ref"].set_transform(tf.translation_matrix([*track.zmp_ref[k], 0.0]))
        for i in range(4):  # hidden markers are parked under the floor (animations move, not hide)
            ref = track.target_ref[k, i]
            markers[f"target_{i}"].set_transform(
                tf.translation_matrix(ref if np.all(np.isfinite(ref)) else AWAY)
            )
        for i in range(len(track.polygons)):
            shown = track.polygon_index[k] == i
            markers[f"polygon_{i}"].set_transform(
                tf.translation_matrix((0.0, 0.0, 0.0) if shown else AWAY)
            )

    def _display_frame(self, target: Any, q: FloatArray) -> None:
        """The robot on an animation frame. Animation clips keep position and orientation
        only, so the mirroring in meshScale (1, -1, 1) of Talos' right-side meshes, which
        pinocchio folds into the transform, goes in a scale track of its own."""
        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        for i, visual in enumerate(viz.visual_model.geometryObjects):
            node = target[viz.getViewerNodeName(visual, pin.GeometryType.VISUAL)]
            node.set_transform(viz.visual_data.oMg[i].homogeneous)
            node.set_property("scale", "vector3", [float(s) for s in visual.meshScale])


def _material(name: str, opacity: float = 1.0) -> g.MeshLambertMaterial:
    return g.MeshLambertMaterial(color=COLOURS[name], opacity=opacity, transparent=opacity < 1.0)


ZMQ_URL = re.compile(r"^tcp://[A-Za-z0-9.\-]+:[0-9]{1,5}$")
ANSWER_S = 3.0  # how long a meshcat server has to answer [s]


def check_viewer_url(url: str) -> None:
    """A meshcat server answers at zmq `url` within ANSWER_S, or InputError."""
    if not ZMQ_URL.match(url):
        raise InputError(
            None, "--viz-url", repr(url[:60]), "a zmq URL such as tcp://127.0.0.1:6000"
        )
    socket: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    socket.setsockopt(zmq.RCVTIMEO, int(ANSWER_S * 1000))
    try:
        socket.connect(url)
        socket.send(b"url")
        socket.recv()
    except zmq.ZMQError:
        raise InputError(
            None,
            "--viz-url",
            f"no meshcat server answering at {url} within {ANSWER_S:g} s",
            "the zmq URL a running `meshcat-server` prints",
        ) from None
    finally:
        socket.close()


def open_viewer(url: str | None = None) -> meshcat.Visualizer:
    """A new meshcat server, or the one at zmq `url` (as `meshcat-server` prints it)."""
    if url:
        check_viewer_url(url)
        return meshcat.Visualizer(zmq_url=url)
    return meshcat.Visualizer()


def play(track: Track, vis: meshcat.Visualizer, speed: float = 1.0, fps: float = 50.0) -> None:
    """Play the track in real time (times `speed`), at most `fps` frames a second."""
    scene = Scene(track, vis)
    start = time.perf_counter()
    k, T = 0, len(track.t)
    while k < T:
        scene.show(k)
        elapsed = (time.perf_counter() - start) * speed
        next_time = elapsed + speed / fps
        k = int(np.searchsorted(track.t, next_time))
        wait = (track.t[min(k, T - 1)] - elapsed) / speed
        if k < T and wait > 0:
            time.sleep(wait)
    scene.show(T - 1)


def write_html(track: Track, path: Path, fps: int = 30) -> Path:
    """One self-contained HTML file that plays the track offline (meshes included)."""
    vis = meshcat.Visualizer()
    try:
        scene = Scene(track, vis)
        scene.show(0)
        animation = meshcat.animation.Animation(default_framerate=fps)
        frames = np.arange(0.0, track.t[-1] + 1e-9, 1.0 / fps)
        for frame, t in enumerate(frames):
            k = min(int(np.searchsorted(track.t, t - 1e-9)), len(track.t) - 1)
            with animation.at_frame(vis, frame) as target:
                scene.show(k, target)
        vis.set_animation(animation, play=True, repetitions=1)
        html = vis.static_html().encode()
        write_atomic(path, lambda f: f.write(html))
    finally:
        vis.delete()
        _close(vis)
    return path


def _close(vis: meshcat.Visualizer) -> None:
    """Stop the server process a Visualizer() started."""
    server = getattr(getattr(vis, "window", None), "server_proc", None)
    if server is not None:
        server.kill()
        server.wait()
