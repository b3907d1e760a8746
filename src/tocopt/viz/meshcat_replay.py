"""3D replay of a solution in meshcat: a standalone HTML page, or a live viewer.

The robot's shapes come from its visual model (``Robot.visual_model``: the MK2 URDF's
cylinders and boxes, the example arms' meshes) and are drawn by Pinocchio's
:class:`pinocchio.visualize.MeshcatVisualizer`. The animation is recorded with
``meshcat.animation.Animation``: for every frame the Pinocchio visualizer's ``viewer`` is
pointed at ``Animation.at_frame(...)`` and ``display(q)`` writes the body placements into
that frame. Joint angles per frame come from the DOP853 re-simulation of the controls
(20 samples per interval, linearly interpolated to the frame times).

No server for the page: :func:`to_html` records meshcat's scene commands in this process
(the same msgpack messages the meshcat server keeps) and embeds them in meshcat's own
static page, so writing ``replay.html`` opens no socket and starts no process.

The live viewer (:func:`play`) runs meshcat's bridge in a child process
(:mod:`tocopt.viz.meshcat_server`) that listens on 127.0.0.1 only (meshcat 0.3.2's own
server listens on every interface), ZMQ on 127.0.0.1 always, and exits when this process
goes (it watches a pipe from us). ``host=`` may name another loopback address (``::1``,
``localhost``) and nothing else: the viewer has no authentication, so it is never served to
the network (:func:`loopback_host`).

The camera frames the robot: the scene is shifted so that the centre of the box swept by
the arm during the motion is at meshcat's orbit target (the origin), the grid at the
robot's base, and the camera is placed at the distance that fits that box in its field of
view.
"""

from __future__ import annotations

import base64
import contextlib
import io
import math
import os
import re
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tocopt.errors import InputError
from tocopt.io.atomic import atomic_write
from tocopt.viz.obstacles import draw_obstacles

__all__ = ["to_html", "play", "Replay", "frame_configurations", "MAX_FRAMES", "external_meshes", "LOOPBACK",
           "loopback_host"]

LOOPBACK = "127.0.0.1"
"""Where the live viewer listens unless ``host=`` says otherwise."""


def loopback_host(host) -> str:
    """``host`` if it is a loopback address (``localhost``, ``127.0.0.0/8``, ``::1``);
    else :class:`~tocopt.errors.InputError`. The live viewer has no authentication and
    accepts scene commands from any page that reaches it, so it listens on loopback only;
    from another machine, forward the port (``ssh -L PORT:127.0.0.1:PORT``)."""
    import ipaddress

    if isinstance(host, str) and host.lower() == "localhost":
        return host
    try:
        if isinstance(host, str) and ipaddress.ip_address(host).is_loopback:
            return host
    except ValueError:
        pass
    raise InputError(
        f"host must be a loopback address (127.0.0.1, ::1 or localhost), got {host!r}: the "
        "viewer is unauthenticated and is never served to the network; to watch it from "
        "another machine, run there ssh -L PORT:127.0.0.1:PORT THIS_MACHINE (PORT from the "
        "viewer's URL) and open that URL")

# meshcat's PerspectiveCamera: 75 degrees vertical field of view
_FOV = math.radians(75.0)


#: most frames of one replay. Each frame is recorded in Python (about 4 ms on the MK2) and
#: embedded in the page (about 750 bytes): 10000 frames, 5.5 minutes at 30 fps, make a
#: page of about 8 MB written in about 40 s. A slow --speed multiplies the count
#: (1e-9 asked for 90 GiB of frames).
MAX_FRAMES = 10_000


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
    t_f = solution.t_final
    count = t_f / speed * fps + hold * fps  # in float: t_f / 1e-300 is inf, not an int
    if not count <= MAX_FRAMES:
        slowest = t_f * fps / max(MAX_FRAMES - hold * fps - 2, 1.0)
        if slowest > 0:  # 3 digits, rounded up, so that the speed named is accepted
            step = 10.0 ** (math.floor(math.log10(slowest)) - 2)
            slowest = math.ceil(slowest / step) * step
        raise InputError(
            f"speed {speed:g} makes {count:.3g} frames of a {t_f:.4g} s motion at {fps:g} fps, "
            f"above the cap of {MAX_FRAMES} (each frame is recorded and embedded in the "
            f"page): give a speed of at least {slowest:.3g}"
        )
    from tocopt.viz.plots import dense_motion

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


def _import_meshcat():
    try:
        with warnings.catch_warnings():  # meshcat 0.3.2 imports zmq.eventloop.ioloop (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat
    except ImportError as exc:  # pragma: no cover - a dependency
        raise InputError(f"meshcat is needed for the replay: pip install meshcat ({exc})") from None
    return meshcat


class _SceneRecorder:
    """A meshcat "window" that keeps the scene in this process instead of sending it to a
    server: the same tree of msgpack messages as meshcat's server (object, properties,
    transform, animation per path), turned into meshcat's static page by
    :meth:`get_scene`."""

    server_proc = None
    web_url = None

    def __init__(self):
        from meshcat.servers.tree import SceneTree

        self._new_tree = SceneTree
        self.tree = SceneTree()

    def send(self, command) -> None:
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        kind = data["type"]
        if kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
            else:
                self.tree = self._new_tree()

    def get_scene(self) -> str:
        """meshcat's standalone page (its viewer script inline) with the scene's commands."""
        from meshcat.servers.tree import walk
        from meshcat.servers.zmqserver import VIEWER_ROOT

        commands = []
        for node in walk(self.tree):
            blobs = ([node.object] if node.object is not None else []) + list(node.properties)
            blobs += [b for b in (node.transform, node.animation) if b is not None]
            commands += [_command_js(b) for b in blobs]
        with open(os.path.join(VIEWER_ROOT, "main.min.js"), encoding="utf-8") as f:
            script = f.read()
        return _PAGE.format(mainminjs=script, commands="".join(commands))


def _command_js(blob: bytes) -> str:
    # as meshcat's server does: each message decoded by the viewer from a data: URL
    return ('fetch("data:application/octet-binary;base64,' + base64.b64encode(blob).decode("ascii")
            + '").then(res => res.arrayBuffer()).then(buffer => '
            "viewer.handle_command_bytearray(new Uint8Array(buffer)));\n")


# meshcat 0.3.2's static page (zmqserver.py, "get_scene")
_PAGE = """<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {mainminjs}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
            {commands}
        </script>
         <style>
            body {{margin: 0; }}
            #meshcat-pane {{
                width: 100vw;
                height: 100vh;
                overflow: hidden;
            }}
        </style>
        <script id="embedded-json"></script>
    </body>
</html>
"""


def _recording_viewer():
    """A meshcat Visualizer writing into a :class:`_SceneRecorder` (no server)."""
    meshcat = _import_meshcat()
    return meshcat.Visualizer(window=_SceneRecorder())


def _start_viewer(host: str = LOOPBACK):
    """A meshcat Visualizer connected to a server of ours that listens on ``host`` only
    and dies with this process (see :mod:`tocopt.viz.meshcat_server`)."""
    meshcat = _import_meshcat()
    from meshcat.visualizer import ViewerWindow

    host = loopback_host(host)
    env = dict(os.environ)
    # the child must import this very tocopt, wherever it comes from
    here = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([here] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "tocopt.viz.meshcat_server", "--host", host],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env,
        start_new_session=True,  # a Ctrl-C in the terminal goes to us; we stop it
    )
    try:
        urls = {}
        while len(urls) < 2:
            line = proc.stdout.readline().decode("utf-8", "replace").strip()
            if not line and proc.poll() is not None:
                raise InputError(f"the meshcat server could not start on {host} (exit code {proc.returncode})")
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat's banner: stdout is the caller's
            window = ViewerWindow(zmq_url=urls["zmq_url"], start_server=False, server_args=[])
    except BaseException:
        _kill(proc)
        raise
    window.server_proc = proc
    window.web_url = urls["web_url"]
    return meshcat.Visualizer(window=window)


def _kill(proc) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:  # pragma: no cover - a server that ignores SIGTERM
            proc.kill()
            proc.wait()
    for stream in (proc.stdin, proc.stdout, proc.stderr):
        if stream is not None:
            with contextlib.suppress(Exception):
                stream.close()


def _stop_viewer(viewer) -> None:
    """Stop the server process of a live viewer, and close the socket."""
    window = getattr(viewer, "window", None)
    if window is None:
        return
    proc = getattr(window, "server_proc", None)
    if proc is not None:
        _kill(proc)
    sock = getattr(window, "zmq_socket", None)
    if sock is not None:
        sock.close(linger=0)


def external_meshes(robot) -> list[str]:
    """Mesh files of the robot's shapes that lie outside its URDF's folder and its package
    folders (absolute paths or ``../..`` in the URDF): the replay page embeds whole files,
    so these are named to the user.

    Returns
    -------
    list of str
        Resolved paths, sorted, without repeats.
    """
    visual = getattr(robot, "visual_model", None)
    if visual is None:
        return []
    roots = [Path(d).resolve() for d in getattr(robot, "package_dirs", ()) or ()]
    urdf = getattr(robot, "urdf_path", None)
    if urdf:
        roots.append(Path(urdf).resolve().parent)
    outside = set()
    for geom in visual.geometryObjects:
        mesh = getattr(geom, "meshPath", "") or ""
        if not mesh or not os.path.isfile(mesh):
            continue
        path = Path(mesh).resolve()
        if not any(path.is_relative_to(root) for root in roots):
            outside.add(str(path))
    return sorted(outside)


def _swept_box(robot, q_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners [m] of the box holding every frame origin and shape centre of
    the robot over (a sample of) the animation frames, with a margin for the shapes'
    size."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    visual = getattr(robot, "visual_model", None)
    gdata = visual.createData() if visual is not None else None
    points = []
    sample = list(q_frames[:: max(1, len(q_frames) // 24)]) + [q_frames[-1]]
    for q in sample:
        q = np.asarray(q, dtype=float)
        pin.framesForwardKinematics(model, data, q)
        points += [np.array(f.translation) for f in data.oMf]
        if visual is not None:
            pin.updateGeometryPlacements(model, data, visual, gdata, q)
            points += [np.array(g.translation) for g in gdata.oMg]
    P = np.array(points)
    lo, hi = P.min(axis=0), P.max(axis=0)
    margin = 0.08 * float(np.max(hi - lo)) + 0.03
    return lo - margin, hi + margin


def _camera(viz, robot, q_frames: np.ndarray) -> None:
    """Frame the robot: the centre of the box it sweeps goes to the orbit target (the
    world origin, where meshcat's camera controls look), the grid moves with the robot's
    base, and the camera sits on a three-quarter view at the distance that fits the box."""
    lo, hi = _swept_box(robot, q_frames)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    shift = np.eye(4)
    shift[:3, 3] = -centre
    viz.viewer.set_transform(shift)  # the robot's root node: every body moves with it
    viz.viewer.window.send(_set_transform("/Grid", shift))
    # the box's half-diagonal spans the vertical half field of view at this distance
    d = radius / math.tan(_FOV / 2)
    direction = np.array([1.0, -0.8, 0.9])  # world x, y, z: in front, to the side, 35 deg above
    eye = d * direction / np.linalg.norm(direction)
    # meshcat's camera node lives in a Y-up frame: world (x, y, z) is (x, z, -y) there
    viz.viewer["/Cameras/default"].set_transform(np.eye(4))
    viz.viewer["/Cameras/default/rotated/<object>"].set_property(
        "position", [float(eye[0]), float(eye[2]), float(-eye[1])])
    viz.viewer["/Grid"].set_property("visible", True)


def _set_transform(path: str, matrix: np.ndarray):
    from meshcat.commands import SetTransform
    from meshcat.path import Path as MeshcatPath

    return SetTransform(matrix, MeshcatPath(tuple(p for p in path.split("/") if p)))


def _node_name(robot) -> str:
    """The robot's node in the scene: its name as one path component (it comes from the
    URDF, and a "/" would make nested nodes)."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", str(getattr(robot, "name", "") or "")).strip("._")
    return name[:64] or "robot"


def _load(viewer, robot, q_frames):
    from pinocchio.visualize import MeshcatVisualizer

    viz = MeshcatVisualizer(robot.model, None, visual_model(robot))
    viz.initViewer(viewer=viewer)
    viz.loadViewerModel(rootNodeName=_node_name(robot))
    _camera(viz, robot, q_frames)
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
def _recorded_viewer(solution, fps, speed, hold, repetitions, *, live: bool, host: str = LOOPBACK):
    """A meshcat viewer holding the robot and the recorded animation: a live server on
    ``host`` (``live=True``) or an in-process recording for the static page.

    Returns (viewer, visualizer, frame configurations); a server is stopped here if
    anything fails, otherwise the caller stops it.
    """
    _check_solution(solution)
    q_frames = frame_configurations(solution, fps=fps, speed=speed, hold=hold)
    visual_model(solution.problem.robot)  # no shapes: refuse before starting anything
    viewer = _start_viewer(host) if live else _recording_viewer()
    try:
        viz = _load(viewer, solution.problem.robot, q_frames)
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
    (top right, "Animations") pause, scrub and change the speed. No server is started:
    the scene is recorded in this process. Mesh files outside the URDF's folder and the
    package folders are embedded with a warning naming each.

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
    for mesh in external_meshes(solution.problem.robot):
        warnings.warn(f"replay page embeds {mesh}, which is outside the URDF's folder and "
                      "the package folders", stacklevel=2)
    viewer, _viz, _q = _recorded_viewer(solution, fps, speed, hold, repetitions, live=False)
    html = viewer.window.get_scene()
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
         repetitions: int = 1000, open_browser: bool = False, host: str = LOOPBACK) -> Replay:
    """Replay the motion in a live meshcat viewer served on 127.0.0.1 (only).

    A browser that opens :attr:`Replay.url` (now or later) receives the scene and the
    animation, which plays and loops.

    Parameters
    ----------
    solution : tocopt.Solution
    fps, speed, hold, repetitions
        As in :func:`to_html`.
    open_browser : bool
        Also open the page in the default web browser.
    host : str
        The loopback address the page listens on (``127.0.0.1``, ``::1`` or
        ``localhost``); any other is refused (:func:`loopback_host`).

    Returns
    -------
    Replay
        Call ``close()`` to stop the server (it also stops when this process exits, even
        when killed: it watches a pipe from this process).
    """
    host = loopback_host(host)  # before any work
    viewer, viz, q_frames = _recorded_viewer(solution, fps, speed, hold, repetitions, live=True,
                                             host=host)
    replay = Replay(url=viewer.url(), viewer=viewer, visualizer=viz, q_frames=q_frames,
                    fps=fps, repetitions=repetitions)
    if open_browser:
        viewer.open()
    return replay
