"""3D replay of a solution in meshcat: a standalone HTML page, or a live viewer.

The robot's shapes come from its visual model (``Robot.visual_model``: the MK2 URDF's
cylinders and boxes, the example arms' meshes) and are drawn by Pinocchio's
:class:`pinocchio.visualize.MeshcatVisualizer`. The animation is recorded with
``meshcat.animation.Animation``: for every frame the Pinocchio visualizer's ``viewer`` is
pointed at ``Animation.at_frame(...)`` and ``display(q)`` writes the body placements into
that frame. Joint angles per frame come from the DOP853 re-simulation of the controls
(20 samples per interval, linearly interpolated to the frame times).

meshcat 0.3.2 starts its server as a subprocess on 127.0.0.1 (ports 7000+ for the web
page, 6000+ for ZMQ). ``Visualizer.close()`` raises AttributeError in that version, so the
server process is stopped here (:meth:`Replay.close`); :func:`to_html` starts a server
only to obtain the page and stops it before returning.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..io import atomic_write
from .obstacles import draw_obstacles

__all__ = ["to_html", "play", "Replay", "frame_configurations"]


# --------------------------------------------------------------------------- pieces
def frame_configurations(solution, *, fps: float = 30.0, speed: float = 0.25,
                         hold: float = 0.5) -> np.ndarray:
    """Joint angles at every animation frame.

    Parameters
    ----------
    solution : tocopt.Solution
    fps : float
        Frames per second of playback.
    speed : float
        Playback speed relative to real time (0.25: four times slower, so that a motion
        of half a second can be followed; 1.0: real time).
    hold : float
        Seconds of playback during which the final pose is held before the loop restarts.

    Returns
    -------
    ndarray, shape (F, m)
        ``q`` [rad] at frame times ``j / fps * speed`` of the motion, then the held pose.
    """
    if not (fps > 0 and math.isfinite(fps)):
        raise InputError(f"fps must be a positive number of frames per second, got {fps!r}")
    if not (speed > 0 and math.isfinite(speed)):
        raise InputError(f"speed must be a positive factor of real time, got {speed!r}")
    if not (hold >= 0 and math.isfinite(hold)):
        raise InputError(f"hold must be >= 0 s, got {hold!r}")
    from .plots import dense_motion

    dense = dense_motion(solution, 20)
    t_f = solution.t_final
    frames = max(2, int(math.ceil(t_f / speed * fps)) + 1)
    t = np.minimum(np.arange(frames) * speed / fps, t_f)
    q = np.stack([np.interp(t, dense.t, dense.q[:, i]) for i in range(dense.q.shape[1])], axis=1)
    held = int(math.ceil(hold * fps))
    if held:
        q = np.concatenate((q, np.repeat(q[-1:], held, axis=0)))
    return q


def visual_model(robot):
    """The robot's visual geometry, for drawing (``Robot.visual_model``).

    Returns
    -------
    pinocchio.GeometryModel

    Raises
    ------
    InputError
        The robot has no shapes (its URDF's meshes could not be found when it was loaded).
    """
    visual = getattr(robot, "visual_model", None)
    if visual is None:
        raise InputError(
            f"{robot!r} has no visual model to replay: its URDF has no shapes, or its "
            "package:// meshes were not found (pass package_dirs= to Robot.from_urdf)"
        )
    return visual


def _start_viewer():
    """A meshcat Visualizer with its own server on 127.0.0.1 (meshcat's banner, printed to
    stdout, is swallowed: stdout belongs to the caller)."""
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
    except ImportError as exc:  # pragma: no cover - a dependency
        raise InputError(f"meshcat is needed for the replay: pip install meshcat ({exc})") from None
    with contextlib.redirect_stdout(io.StringIO()):
        return meshcat.Visualizer()


def _stop_viewer(viewer) -> None:
    """Stop the server process that meshcat.Visualizer() started, and close the socket."""
    window = getattr(viewer, "window", None)
    if window is None:
        return
    proc = getattr(window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:  # pragma: no cover - a server that ignores SIGTERM
            proc.kill()
            proc.wait()
    if proc is not None:
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
    sock = getattr(window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)


def _camera(viz, robot) -> None:
    """Aim the default camera at the arm, at a distance that fits its reach."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, pin.neutral(robot.model))
    reach = max([float(np.linalg.norm(f.translation)) for f in data.oMf] + [0.2])
    # meshcat's camera node lives in a Y-up frame: (x, y, z) there is (x, -z, y) in the world
    d = 1.1 * reach
    viz.viewer["/Cameras/default"].set_transform(np.eye(4))
    viz.viewer["/Cameras/default/rotated/<object>"].set_property("position", [d, 0.6 * d, d * 0.8])
    viz.viewer["/Grid"].set_property("visible", True)


def _load(viewer, robot):
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(robot.model, None, visual_model(robot))
    viz.initViewer(viewer=viewer)
    viz.loadViewerModel(rootNodeName=getattr(robot, "name", "robot") or "robot")
    _camera(viz, robot)
    return viz


def _record(viz, q_frames: np.ndarray, fps: float, repetitions: int, play: bool = True) -> None:
    """Record the frames into a meshcat Animation and send it to the viewer."""
    from meshcat.animation import Animation

    viewer = viz.viewer
    viz.display(q_frames[0])  # the still scene shows the start pose
    anim = Animation(default_framerate=int(round(fps)))
    try:
        for j, q in enumerate(q_frames):
            with anim.at_frame(viewer, j) as frame:
                viz.viewer = frame
                viz.display(q)
    finally:
        viz.viewer = viewer
    viewer.set_animation(anim, play=play, repetitions=int(repetitions))


def _check_solution(solution) -> None:
    if not getattr(solution.problem, "is_robot", False):
        raise InputError("the replay needs a robot problem (an ODESystem has no shapes to draw)")


# --------------------------------------------------------------------------- public
def _recorded_viewer(solution, fps, speed, hold, repetitions):
    """A meshcat server on 127.0.0.1 holding the robot and the recorded animation.

    Returns (viewer, visualizer, frame configurations); the server is stopped here if
    anything fails, otherwise the caller stops it.
    """
    _check_solution(solution)
    q_frames = frame_configurations(solution, fps=fps, speed=speed, hold=hold)
    viewer = _start_viewer()
    try:
        viz = _load(viewer, solution.problem.robot)
        draw_obstacles(viz.viewer, solution)  # the scene's obstacles, if any (tocopt.viz.obstacles)
        _record(viz, q_frames, fps, repetitions)
    except BaseException:
        _stop_viewer(viewer)
        raise
    return viewer, viz, q_frames


def to_html(solution, path: str | os.PathLike, *, fps: float = 30.0, speed: float = 0.25,
            hold: float = 0.5, repetitions: int = 1000) -> Path:
    """Write a standalone HTML page that replays the motion in 3D.

    The page holds meshcat's viewer, the robot's shapes and the animation: it opens
    offline in any browser (``file://``), plays on load and loops; meshcat's controls
    (top right, "Animations") pause, scrub and change the speed.

    Parameters
    ----------
    solution : tocopt.Solution
    path : str or PathLike
        The ``.html`` file, written atomically.
    fps : float
        Frames per second of playback.
    speed : float
        Playback speed relative to real time (default a quarter).
    hold : float
        Seconds the final pose is held before the loop restarts.
    repetitions : int
        Number of loops played on load.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Not a robot problem, or the robot has no shapes.
    """
    viewer, _viz, _q = _recorded_viewer(solution, fps, speed, hold, repetitions)
    try:
        html = viewer.static_html()
    finally:
        _stop_viewer(viewer)
    return atomic_write(path, lambda f: f.write(html))


@dataclass
class Replay:
    """A live meshcat viewer replaying a solution; stop it with :meth:`close` (or use it as
    a context manager).

    Attributes
    ----------
    url : str
        The page to open, ``http://127.0.0.1:PORT/static/``.
    viewer : meshcat.Visualizer
    visualizer : pinocchio.visualize.MeshcatVisualizer
    q_frames : ndarray, shape (F, m)
        The joint angles of the animation frames [rad].
    fps : float
    """

    url: str
    viewer: Any
    visualizer: Any
    q_frames: np.ndarray
    fps: float
    repetitions: int = 1000

    @property
    def running(self) -> bool:
        """Whether the viewer's server process is alive."""
        proc = getattr(self.viewer.window, "server_proc", None)
        return proc is not None and proc.poll() is None

    def replay(self) -> None:
        """Send the animation again (restarts it in connected browsers)."""
        _record(self.visualizer, self.q_frames, self.fps, self.repetitions)

    def show(self, q) -> None:
        """Hold the robot still at configuration ``q`` (shape (m,) [rad])."""
        self.visualizer.display(np.asarray(q, dtype=float))

    def close(self) -> None:
        """Stop the viewer's server. Idempotent."""
        _stop_viewer(self.viewer)

    def __enter__(self) -> "Replay":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def play(solution, *, fps: float = 30.0, speed: float = 0.25, hold: float = 0.5,
         repetitions: int = 1000, open_browser: bool = False) -> Replay:
    """Replay the motion in a live meshcat viewer served on 127.0.0.1.

    A browser that opens :attr:`Replay.url` (now or later) receives the scene and the
    animation, which plays and loops.

    Parameters
    ----------
    solution : tocopt.Solution
    fps, speed, hold, repetitions
        As in :func:`to_html`.
    open_browser : bool
        Also open the page in the default web browser.

    Returns
    -------
    Replay
        Call ``close()`` to stop the server (it is also stopped when Python exits).
    """
    viewer, viz, q_frames = _recorded_viewer(solution, fps, speed, hold, repetitions)
    replay = Replay(url=viewer.url(), viewer=viewer, visualizer=viz, q_frames=q_frames,
                    fps=fps, repetitions=repetitions)
    if open_browser:
        viewer.open()
    return replay
