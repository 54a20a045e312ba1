"""Play results back in 3D in the browser with meshcat: live on 127.0.0.1, or as one HTML file.

The robot is drawn from its URDF's visual meshes with their colours (simplified once and cached
by :mod:`~fixedtime_robot.viz.meshes`, so a 10 s Panda playback is about 11 MB), from its collision
meshes, or, where links have no visual (the paper's arm), from simple shapes: a cylinder from
each joint to the next and a sphere at each body's centre of mass.
The desired motion is shown as a translucent ghost robot and the path of the tool frame
(:func:`tool_frame`), the motion itself by the path the tool actually followed; a task-space
reference adds its Cartesian targets (a sphere at each waypoint, with axes when it has an
orientation) and uses its own frame.
The scene is shifted so that the robot's workspace is centred on the origin, where the camera
looks, and the camera is set back to frame it (meshcat 0.3.2 has no camera-target helper; the
camera object's position property survives into the static HTML).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidArgumentError
from ..files.outputs import atomic_write_text
from ..files.progress import open_task
from ..model.dynamics import Dynamics
from ..model.robots import described_robot, reduce_model, tool_frame
from ..model.taskspace import TaskWaypoints
from .meshcat_server import recording_visualizer, serve_scene
from .meshes import visual_geometry
from .recording import Recording

__all__ = ['Scene', 'load_scene', 'animate', 'playback_html', 'write_html', 'serve', 'shape_model',
           'MAX_FRAMES', 'MAX_GEOMETRIES', 'frame_rate']

#: the most animation frames of a playback (a page grows by about 1.5 kB a frame: 6000 frames
#: are about 9 MB); a longer run is played at a lower frame rate, said in one line
MAX_FRAMES = 6000
#: the most geometries (``<visual>`` or ``<collision>`` elements) a playback draws; more is
#: refused in one line (``--meshes shapes`` draws one shape per body)
MAX_GEOMETRIES = 5000

GHOST_COLOR = np.array([0.25, 0.6, 1.0, 0.35])
PATH_COLOR = 0x2E86DE
ACTUAL_COLOR = np.array([0.85, 0.45, 0.15, 1.0])
TOOL_PATH_COLOR = 0xD97326  # ACTUAL_COLOR: the path the tool followed
TARGET_COLOR = 0x27AE60


@dataclass
class Scene:
    """What playback needs: the model, its drawable geometry and the recorded motion.

    Attributes:
        model: Pinocchio model (locked joints removed).
        visual: geometry to draw.
        source: ``"meshes"`` or ``"shapes"``.
        result: the recorded run.
    """

    model: pin.Model
    visual: pin.GeometryModel
    source: str
    result: Recording


def shape_model(model: pin.Model, radius: float | None = None) -> pin.GeometryModel:
    """Simple shapes for a model without visuals: links as cylinders, masses as spheres.

    Args:
        model: the Pinocchio model.
        radius: cylinder radius [m]; default 2% of the total link length.

    Returns:
        A new :class:`pinocchio.GeometryModel`.
    """
    import coal

    gm = pin.GeometryModel()
    segments = []
    for j in range(1, model.njoints):
        children = [c for c in range(j + 1, model.njoints) if model.parents[c] == j]
        ends = [model.jointPlacements[c].translation for c in children]
        if not children:
            ends = [model.inertias[j].lever]
        segments += [(j, np.asarray(e, float)) for e in ends if np.linalg.norm(e) > 1e-6]
    total = sum(np.linalg.norm(e) for _, e in segments) or 1.0
    r = radius or 0.02 * total
    for k, (j, end) in enumerate(segments):
        length = float(np.linalg.norm(end))
        z = end / length
        axis = np.cross([0.0, 0.0, 1.0], z)
        angle = np.arccos(np.clip(z[2], -1.0, 1.0))
        R = pin.AngleAxis(angle, axis / np.linalg.norm(axis)).matrix() \
            if np.linalg.norm(axis) > 1e-9 else (np.eye(3) if z[2] > 0 else np.diag([1, -1, -1.0]))
        geo = pin.GeometryObject(f"link_{k}", j, pin.SE3(R, end / 2), coal.Cylinder(r, length))
        geo.meshColor = ACTUAL_COLOR
        gm.addGeometryObject(geo)
    masses = [model.inertias[j].mass for j in range(1, model.njoints)]
    m_max = max(masses) or 1.0
    for j in range(1, model.njoints):
        m = model.inertias[j].mass
        if m <= 0:
            continue
        geo = pin.GeometryObject(f"mass_{j}", j, pin.SE3(np.eye(3), model.inertias[j].lever),
                                 coal.Sphere(2.5 * r * (m / m_max) ** (1 / 3)))
        geo.meshColor = np.array([0.3, 0.3, 0.35, 1.0])
        gm.addGeometryObject(geo)
    for j in range(1, model.njoints):  # joint discs
        geo = pin.GeometryObject(f"joint_{j}", j, pin.SE3.Identity(), coal.Sphere(1.4 * r))
        geo.meshColor = np.array([0.2, 0.2, 0.2, 1.0])
        gm.addGeometryObject(geo)
    return gm


def load_scene(result: Recording, *, meshes: str = "visual",
               package_dirs: Sequence[str | os.PathLike[str]] = ()) -> Scene:
    """Rebuild the robot of a result with its geometry.

    Args:
        result: a saved or fresh run (its ``meta["robot"]`` names the URDF).
        meshes: ``"visual"`` (the URDF's visuals with their colours, simplified and cached by
            :mod:`~fixedtime_robot.viz.meshes`), ``"collision"`` (the collision meshes, one
            colour) or ``"shapes"`` (cylinders and spheres).
        package_dirs: directories for ``package://`` mesh URIs, searched before the ones the
            result recorded (``play --package-dir``).

    Returns:
        The :class:`Scene`.

    Raises:
        RobotNotFoundError: the result's robot cannot be found.
        InvalidArgumentError: an unknown ``meshes`` choice or a result without its robot.
    """
    if meshes not in ("collision", "visual", "shapes"):
        raise InvalidArgumentError(f"meshes must be collision, visual or shapes, got {meshes!r}")
    robot = described_robot(result.meta.get("robot"), "playback", package_dirs)
    if meshes != "shapes":
        _check_geometry_count(robot.urdf_path, meshes)
    model = robot.model
    geom = pin.GeometryModel()
    if meshes == "visual":  # the URDF's visuals with their colours, simplified and cached
        geom = visual_geometry(robot, model)
    elif meshes == "collision":
        kind = pin.GeometryType.COLLISION
        try:
            full, geom = pin.buildModelsFromUrdf(str(robot.urdf_path), list(robot.package_dirs),
                                                  geometry_types=kind)
        except (ValueError, RuntimeError, OSError) as exc:
            warnings.warn(f"cannot load the {meshes} meshes of {robot.name} "
                          f"({' '.join(str(exc).split())[:120]}); drawing simple shapes "
                          "instead (give --package-dir, or --meshes shapes)", stacklevel=2)
            return Scene(model, shape_model(model), "shapes", result)
        if robot.locked_joints:
            _, (geom,) = reduce_model(full, robot.locked_joints, [geom])
    if geom.ngeoms == 0:
        return Scene(model, shape_model(model), "shapes", result)
    return Scene(model, geom, "meshes", result)


def _check_geometry_count(urdf: Any, meshes: str) -> None:
    """Refuse, in one line, a URDF with more than :data:`MAX_GEOMETRIES` elements to draw."""
    import xml.etree.ElementTree as ET

    if urdf is None or not Path(urdf).is_file():
        return  # the loader has said what is missing
    tag = "collision" if meshes == "collision" else "visual"
    count = 0
    for _, el in ET.iterparse(str(urdf)):  # the file load_robot has checked and parsed
        count += el.tag == tag
        el.clear()
        if count > MAX_GEOMETRIES:
            raise InvalidArgumentError(
                f"{Path(urdf).name} has more than {MAX_GEOMETRIES} <{tag}> elements, over "
                f"the cap of {MAX_GEOMETRIES} a playback draws; use --meshes shapes")


def frame_rate(result: Recording, fps: float) -> float:
    """The frame rate a playback of ``result`` uses: ``fps``, or lower so that the run has at
    most :data:`MAX_FRAMES` frames."""
    t_end = float(result.t[-1])
    if not np.isfinite(t_end) or t_end <= 0:
        return fps
    return min(float(fps), (MAX_FRAMES - 1) / t_end)


def _frames(result: Recording, fps: float) -> np.ndarray:
    t_end = float(result.t[-1])
    rate = frame_rate(result, fps)
    if rate < fps:
        warnings.warn(f"playback: a {t_end:.4g} s run at {fps:g} fps would be "
                      f"{int(t_end * fps) + 1} frames, over the cap of {MAX_FRAMES}: played "
                      f"at {rate:.3g} fps instead", UserWarning, stacklevel=3)
    times = np.arange(0.0, t_end + 1e-9, 1.0 / rate)[:MAX_FRAMES]
    return np.searchsorted(result.t, times - 1e-9).clip(0, result.t.size - 1)


def animate(scene: Scene, vis: Any, *, fps: float = 30.0, ghost: bool = True) -> int:
    """Load the robot (and its ghost) into ``vis`` and set the animation at real time.

    Args:
        scene: from :func:`load_scene`.
        vis: a ``meshcat.Visualizer``.
        fps: frames per second of the animation.
        ghost: also draw the desired motion (ghost robot and end-effector path).

    Returns:
        The number of frames.
    """
    import meshcat.transformations as tf
    from meshcat.animation import Animation
    from pinocchio.visualize import MeshcatVisualizer

    res = scene.result
    for name in ("q", "q_des"):  # what is drawn: a damaged result's NaN is no configuration
        bad = ~np.isfinite(np.asarray(getattr(res, name), float).reshape(len(res.t), -1)).all(1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise InvalidArgumentError(f"playback: {name} at t = {float(res.t[k]):.6g} s is not "
                                       "finite: nothing to draw there")
    dyn = Dynamics(scene.model)
    idx = _frames(res, fps)
    # workspace: joint positions over the run, for centring and framing
    data = scene.model.createData()
    task = _task(res)
    tool = tool_frame(scene.model) if task is None or not scene.model.existFrame(str(task.frame)) \
        else scene.model.getFrameId(str(task.frame))
    pts = [] if task is None else list(task.positions)
    for k in idx[:: max(1, len(idx) // 60)]:
        for qq in (res.q[k], res.q_des[k]):
            pin.framesForwardKinematics(scene.model, data, dyn.configuration(qq))
            pts += [data.oMi[j].translation.copy() for j in range(scene.model.njoints)]
            pts.append(data.oMf[tool].translation.copy())
    pts = np.array(pts)
    center = 0.5 * (pts.min(0) + pts.max(0))
    extent = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0
    root = "/fixedtime"
    # the camera looks at the origin: centre the scene on it. The world grid would then cut
    # through the robot at the centre's height, so it is hidden; the world axes stay at the base.
    shift = tf.translation_matrix(-center)
    vis[root].set_transform(shift)
    vis["/Axes"].set_transform(shift)
    vis["/Grid"].set_property("visible", False)

    viz = MeshcatVisualizer(scene.model, scene.visual, scene.visual)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=f"{root}/robot")
    viz.displayCollisions(False)
    gviz = None
    if ghost:
        gviz = MeshcatVisualizer(scene.model, scene.visual.copy(), scene.visual.copy())
        gviz.initViewer(viewer=vis)
        gviz.loadViewerModel(rootNodeName=f"{root}/desired", visual_color=GHOST_COLOR)
        gviz.displayCollisions(False)
        _tool_line(vis[f"{root}/path"], scene.model, tool, res.q_des, PATH_COLOR)  # desired
    _tool_line(vis[f"{root}/tool_path"], scene.model, tool, res.q, TOOL_PATH_COLOR)  # followed
    if task is not None:
        _draw_targets(vis[f"{root}/targets"], task, 0.01 * extent)
    # camera: face the plane the motion spans most (the smallest principal direction of the
    # swept points is its normal), tilted up and aside, at a distance set by the extent
    _, _, Vt = np.linalg.svd(pts - pts.mean(0), full_matrices=False)
    normal = Vt[-1] if np.abs(Vt[-1]).sum() > 0 else np.array([1.0, 0.0, 0.0])
    normal = normal if normal[0] - normal[1] >= 0 else -normal
    side = np.cross([0.0, 0.0, 1.0], normal)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.array([0, 1.0, 0])
    direction = normal + 0.35 * side + np.array([0.0, 0.0, 0.35])
    off = 1.1 * extent * direction / np.linalg.norm(direction)
    vis["/Cameras/default/rotated/<object>"].set_property("position",
                                                          [off[0], off[2], -off[1]])
    anim = Animation(default_framerate=frame_rate(res, fps))
    saved = viz.viewer
    bar = open_task("playback: frames", total=len(idx), unit="frame")
    for frame, k in enumerate(idx):
        bar.update()
        with anim.at_frame(vis, frame) as f:
            viz.viewer = f
            viz.display(dyn.configuration(res.q[k]))
            if gviz is not None:
                gviz.viewer = f
                gviz.display(dyn.configuration(res.q_des[k]))
    bar.close()
    viz.viewer = saved
    if gviz is not None:
        gviz.viewer = saved
    # the scene's own (non-animated) placements: without them the ghost's bodies sit at the
    # origin, e.g. Panda's link1 below its base, wherever the animation leaves them alone
    viz.display(dyn.configuration(res.q[0]))
    if gviz is not None:
        gviz.display(dyn.configuration(res.q_des[0]))
    vis.set_animation(anim, play=True, repetitions=1)
    return len(idx)


def _tool_line(node: Any, model: pin.Model, frame: int, q: np.ndarray, color: int) -> None:
    """The path of ``frame`` through the joint samples ``q`` ``(N, n)`` (400 of them at most)
    as a line of ``color``."""
    import meshcat.geometry as mg

    dyn, data = Dynamics(model), model.createData()
    tip = []
    for qk in q[:: max(1, len(q) // 400)]:
        pin.framesForwardKinematics(model, data, dyn.configuration(qk))
        tip.append(data.oMf[frame].translation.copy())
    node.set_object(mg.Line(mg.PointsGeometry(np.array(tip).T),
                            mg.LineBasicMaterial(color=color, linewidth=2)))


def _task(result: Recording) -> TaskWaypoints | None:
    """The poses of the run's task-space reference (``meta["reference"]["task"]``), or None."""
    task = (result.meta.get("reference") or {}).get("task")
    return TaskWaypoints.from_dict(task) if isinstance(task, dict) else None


def _draw_targets(node: Any, task: TaskWaypoints, radius: float) -> None:
    """A sphere of ``radius`` [m] at each waypoint, and its axes (3 radii long) if oriented."""
    import meshcat.geometry as mg

    rot = task.rotations()
    for k, p in enumerate(task.positions):
        pose = np.eye(4)
        pose[:3, 3] = p
        if rot is not None:
            pose[:3, :3] = rot[k]
            node[f"axes_{k}"].set_object(mg.triad(3 * radius))
            node[f"axes_{k}"].set_transform(pose)
        node[f"target_{k}"].set_object(mg.Sphere(radius),
                                       mg.MeshLambertMaterial(color=TARGET_COLOR, opacity=0.8,
                                                              transparent=True))
        node[f"target_{k}"].set_transform(pose)


def playback_html(result: Recording, *, fps: float = 30.0, meshes: str = "visual",
                  ghost: bool = True, package_dirs: Sequence[str | os.PathLike[str]] = ()
                  ) -> str:
    """The self-contained HTML page of a playback (what :func:`write_html` writes).

    The scene is recorded in memory: no server is started and no port is opened.

    Args:
        result: the run.
        fps: frames per second (the animation plays at real time).
        meshes: see :func:`load_scene`.
        ghost: draw the desired motion too.
        package_dirs: see :func:`load_scene`.

    Returns:
        The page: meshcat's viewer, the scene and the animation, with no external resource.
    """
    scene = load_scene(result, meshes=meshes, package_dirs=package_dirs)
    vis, recorder = recording_visualizer()  # in memory: no server, no port
    animate(scene, vis, fps=fps, ghost=ghost)
    return str(recorder.static_html())


def write_html(result: Recording, path: str | os.PathLike[str], *, fps: float = 30.0,
               meshes: str = "visual", ghost: bool = True,
               package_dirs: Sequence[str | os.PathLike[str]] = ()) -> Path:
    """Write a self-contained HTML playback (viewer, scene and animation embedded).

    Args:
        result: the run.
        path: the HTML file.
        fps: frames per second (the animation plays at real time).
        meshes: see :func:`load_scene`.
        ghost: draw the desired motion too.
        package_dirs: see :func:`load_scene`.

    Returns:
        The path.
    """
    html = playback_html(result, fps=fps, meshes=meshes, ghost=ghost,
                         package_dirs=package_dirs)
    return atomic_write_text(path, html)


def serve(result: Recording, *, fps: float = 30.0, meshes: str = "visual",
          seconds: float | None = None, ready: Any = None,
          package_dirs: Sequence[str | os.PathLike[str]] = ()) -> str:
    """Play a result live from this process, on 127.0.0.1 only (see :mod:`.meshcat_local`).

    Args:
        result: the run.
        fps: frames per second.
        meshes: see :func:`load_scene`.
        seconds: keep serving this long (None: until interrupted).
        ready: called with the URL once the scene is loaded.
        package_dirs: see :func:`load_scene`.

    Returns:
        The URL that was served.

    Raises:
        KeyboardInterrupt: on Ctrl-C, after the server has stopped.
    """
    scene = load_scene(result, meshes=meshes, package_dirs=package_dirs)
    vis, recorder = recording_visualizer()
    animate(scene, vis, fps=fps)
    return serve_scene(recorder, seconds=seconds, ready=ready)
