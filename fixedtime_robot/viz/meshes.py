"""The URDF's visual meshes for playback: with their colours, simplified once, cached.

Panda's visual DAE files hold 134 000 triangles in 2 MB-files each; embedded as they are, a
10 s playback is a 58 MB page. Here each visual mesh is read once through trimesh, split by
colour (the DAE's own materials; a mesh without colours takes the URDF ``<material>``'s), its
pieces merged per colour, decimated (quadric error metric, ``fast_simplification``) to at most
``max_faces`` triangles per file, and written as small binary STL files with one colour each.
The results are cached in the package's cache directory
(:func:`~fixedtime_robot.files.cache.cache_dir`: ``$FIXEDTIME_ROBOT_CACHE/meshes``, default
``~/.cache/fixedtime-robot/meshes``), keyed by the file's content hash and the settings, so a
second playback does no mesh work.

Why yourdfpy: it parses the URDF's ``<visual>`` elements (origins, primitive shapes, mesh
file names and scales, named and inline materials) without opening any mesh file. Pinocchio's
own geometry loader raises on the first missing mesh and so loses the whole robot; here every
mesh is resolved on its own (``package://`` against the robot's package directories, relative
paths against the URDF's directory, then yourdfpy's own search), and one that is missing or
unreadable is drawn as a sphere of the link's size with a one-line warning.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..files.cache import cache_dir
from ..files.progress import open_task
from ..model.robots import Robot

__all__ = ["MeshPart", "visual_geometry", "resolve_mesh", "simplified_mesh", "MAX_FACES",
           "DEFAULT_COLOR"]

#: triangles kept per visual mesh file (Panda: 11 files, about 30 000 triangles in all)
MAX_FACES = 3000
#: colour of a mesh that neither carries colours nor has a URDF material (RGBA in [0, 1])
DEFAULT_COLOR = (0.75, 0.75, 0.78, 1.0)
_FORMAT = 1  # bump when the cached layout changes


@dataclass(frozen=True)
class MeshPart:
    """One colour of a simplified visual mesh.

    Attributes:
        path: the binary STL file (in the cache).
        color: RGBA in [0, 1], or None when the mesh file carries no colour.
        faces: number of triangles.
    """

    path: Path
    color: tuple[float, float, float, float] | None
    faces: int


def resolve_mesh(filename: str, urdf_path: Path, package_dirs: tuple[str, ...]) -> Path | None:
    """The file a URDF mesh name points to, or None.

    Args:
        filename: as written in the URDF (``package://pkg/...``, ``file://...``, relative or
            absolute).
        urdf_path: the URDF file (relative names resolve against its directory).
        package_dirs: directories that ``package://`` names resolve against (``<dir>/pkg/...``
            or ``<dir>/...``).

    Returns:
        An existing file, or None.
    """
    import yourdfpy

    candidates: list[Path] = []
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, tail = rest.partition("/")
        for d in package_dirs:
            candidates += [Path(d) / rest, Path(d) / tail]
    elif filename.startswith("file://"):
        candidates.append(Path(filename[len("file://"):]))
    else:
        p = Path(filename)
        candidates.append(p if p.is_absolute() else urdf_path.parent / p)
    # yourdfpy's own search: relative to the URDF, walking up for package:// names (quietly:
    # it logs every name it cannot resolve, and a missing mesh gets its own warning here)
    log = logging.getLogger("yourdfpy")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        candidates.append(Path(yourdfpy.filename_handler_magic(filename,
                                                               dir=str(urdf_path.parent))))
    finally:
        log.setLevel(level)
    for c in candidates:
        if c.is_file():
            return c.resolve()
    return None


def _rgba(visual: Any) -> tuple[float, float, float, float] | None:
    """The main colour of a trimesh visual, RGBA in [0, 1], or None if it has none."""
    kind = getattr(visual, "kind", None)
    if kind is None:
        return None
    if kind == "texture":
        mat = getattr(visual, "material", None)
        c = getattr(mat, "main_color", None) if mat is not None else None
    else:
        c = visual.main_color
    if c is None:
        return None
    arr = np.asarray(c, dtype=float).reshape(-1)[:4]
    if arr.size == 3:
        arr = np.append(arr, 255.0)
    return tuple(float(x) for x in np.round(arr / 255.0, 3))  # type: ignore[return-value]


def simplified_mesh(path: Path, *, scale: NDArray[np.float64] | None = None,
                    max_faces: int = MAX_FACES, cache: Path | None = None) -> list[MeshPart]:
    """Read a mesh file, split it by colour, decimate it and cache the pieces as binary STL.

    Args:
        path: the mesh file (any format trimesh reads: DAE, STL, OBJ, GLB, ...).
        scale: the URDF's ``scale`` (3,), baked into the vertices.
        max_faces: triangles kept for the whole file, shared by the colours by size (the
            decimation reaches its target to within a few percent).
        cache: cache directory (default :func:`~fixedtime_robot.files.cache.cache_dir`
            ``("meshes")``; the temporary directory if it
            cannot be written).

    Returns:
        The parts, one per colour.

    Raises:
        ValueError: trimesh cannot read the file or it holds no triangles.
    """
    import trimesh

    scale = np.ones(3) if scale is None else np.asarray(scale, float).reshape(3)
    digest = hashlib.sha256(path.read_bytes())
    digest.update(json.dumps([_FORMAT, max_faces, scale.round(9).tolist()]).encode())
    key = digest.hexdigest()[:24]
    top = cache or cache_dir("meshes")
    try:
        top.mkdir(parents=True, exist_ok=True)
    except OSError:  # an unwritable cache: work in the temporary directory instead
        top = Path(tempfile.gettempdir()) / "fixedtime-robot-meshes"
        top.mkdir(parents=True, exist_ok=True)
    root = top / key
    index = root / "parts.json"
    if index.is_file():
        try:
            parts = _parts(root, json.loads(index.read_text()))
            if all(p.path.is_file() for p in parts):
                return parts
        except (ValueError, KeyError, TypeError):
            pass
    if root.exists():  # a damaged entry is rebuilt
        shutil.rmtree(root, ignore_errors=True)

    scene = trimesh.load(str(path), force="scene")
    groups: dict[Any, list[Any]] = {}
    for node in scene.graph.nodes_geometry:
        T, name = scene.graph[node]
        geom = scene.geometry.get(name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        color = _rgba(geom.visual)
        mesh = trimesh.Trimesh(geom.vertices.copy(), geom.faces.copy(), process=False)
        mesh.apply_transform(T)
        groups.setdefault(color, []).append(mesh)
    if not groups:
        raise ValueError(f"{path.name} holds no triangles")
    merged = {c: trimesh.util.concatenate(ms) for c, ms in groups.items()}
    total = sum(len(m.faces) for m in merged.values())
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=top))
    doc = []
    for k, (color, mesh) in enumerate(merged.items()):
        mesh.apply_transform(np.diag([*scale, 1.0]))
        mesh.merge_vertices()
        target = max(12, int(max_faces * len(mesh.faces) / total))
        if len(mesh.faces) > target:
            try:
                mesh = mesh.simplify_quadric_decimation(face_count=target)
            except (ImportError, ValueError):  # no fast_simplification: keep it whole
                pass
        name = f"part-{k}.stl"
        (tmp / name).write_bytes(mesh.export(file_type="stl"))
        doc.append({"file": name, "color": None if color is None else list(color),
                    "faces": int(len(mesh.faces))})
    (tmp / "parts.json").write_text(json.dumps(doc))
    try:
        tmp.rename(root)  # atomic: readers see a whole entry or none
    except OSError:  # another process cached the same content meanwhile
        shutil.rmtree(tmp, ignore_errors=True)
    return _parts(root, doc)


def _parts(root: Path, doc: list[dict[str, Any]]) -> list[MeshPart]:
    return [MeshPart(root / p["file"], None if p["color"] is None else tuple(p["color"]),
                     int(p["faces"])) for p in doc]


def _material_colors(urdf: Any) -> dict[str, tuple[float, ...]]:
    out = {}
    for m in urdf.robot.materials or []:
        if m.name and m.color is not None and m.color.rgba is not None:
            out[m.name] = tuple(float(x) for x in m.color.rgba)
    return out


def visual_geometry(robot: Robot, model: pin.Model, *, max_faces: int = MAX_FACES,
                    cache: Path | None = None) -> pin.GeometryModel:
    """The robot's visual geometry with colours, for meshcat.

    Args:
        robot: the robot (its URDF and package directories).
        model: its Pinocchio model (locked joints removed): links are placed on its frames.
        max_faces: triangles kept per mesh file.
        cache: cache directory (default
            :func:`~fixedtime_robot.files.cache.cache_dir` ``("meshes")``).

    Returns:
        A :class:`pinocchio.GeometryModel`: one object per primitive shape and per colour of
        each mesh; empty when the URDF has no visuals.
    """
    import coal
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(robot.urdf_path), load_meshes=False, build_scene_graph=False,
                              load_collision_meshes=False, build_collision_scene_graph=False)
    named = _material_colors(urdf)
    gm = pin.GeometryModel()
    bar = open_task(f"meshes {robot.name}", total=len(urdf.robot.links), unit="link")
    for link in urdf.robot.links:
        bar.update()
        if not link.visuals or not model.existFrame(link.name, pin.FrameType.BODY):
            continue
        frame = model.frames[model.getFrameId(link.name, pin.FrameType.BODY)]
        for k, vis in enumerate(link.visuals):
            origin = np.eye(4) if vis.origin is None else np.asarray(vis.origin, float)
            placement = frame.placement * pin.SE3(origin[:3, :3], origin[:3, 3])
            mat = vis.material
            urdf_color = None
            if mat is not None:
                if mat.color is not None and mat.color.rgba is not None:
                    urdf_color = tuple(float(x) for x in mat.color.rgba)
                elif mat.name in named:
                    urdf_color = named[mat.name]
            base = f"{link.name}_{k}"
            g = vis.geometry
            shape = None
            if g.box is not None:
                shape = coal.Box(*np.asarray(g.box.size, float))
            elif g.cylinder is not None:
                shape = coal.Cylinder(float(g.cylinder.radius), float(g.cylinder.length))
            elif g.sphere is not None:
                shape = coal.Sphere(float(g.sphere.radius))
            elif g.mesh is not None:
                parts = _mesh_parts(robot, link.name, g.mesh, max_faces, cache)
                if parts is None:
                    mass = model.inertias[frame.parentJoint].mass
                    shape = coal.Sphere(max(0.02, (3 * mass / (4 * np.pi * 1000)) ** (1 / 3)))
                else:
                    for j, part in enumerate(parts):
                        color = part.color or urdf_color or DEFAULT_COLOR
                        obj = pin.GeometryObject(f"{base}_{j}", frame.parentJoint,
                                                 placement, coal.BVHModelOBBRSS(),
                                                 str(part.path), np.ones(3), False,
                                                 np.array(color, float))
                        gm.addGeometryObject(obj)
            if shape is not None:
                color = urdf_color or DEFAULT_COLOR
                obj = pin.GeometryObject(base, frame.parentJoint, placement, shape)
                obj.meshColor = np.array(color, float)
                gm.addGeometryObject(obj)
    bar.close()
    return gm


def _mesh_hint(filename: str) -> str:
    """Where a missing mesh was looked for, and the option that adds places to look."""
    if filename.startswith("package://"):
        pkg = filename[len("package://"):].partition("/")[0]
        return (f"give --package-dir DIR, a directory holding {pkg}/ or {pkg} itself; "
                "package_dirs= in Python")
    return ("looked for relative to the URDF's directory; --package-dir adds directories for "
            "package:// names only")


def _mesh_parts(robot: Robot, link: str, mesh: Any, max_faces: int,
                cache: Path | None) -> list[MeshPart] | None:
    """The simplified parts of one ``<mesh>``, or None (after a one-line warning)."""
    path = resolve_mesh(mesh.filename, robot.urdf_path, robot.package_dirs)
    if path is None:
        warnings.warn(f"{robot.name}: visual mesh {mesh.filename} of link {link} not found; "
                      f"drawn as a sphere ({_mesh_hint(mesh.filename)})", stacklevel=3)
        return None
    scale = None if mesh.scale is None else np.broadcast_to(
        np.asarray(mesh.scale, float), (3,))
    try:
        return simplified_mesh(path, scale=scale, max_faces=max_faces, cache=cache)
    except Exception as exc:  # noqa: BLE001 - any unreadable mesh: draw a shape, say why
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        warnings.warn(f"{robot.name}: visual mesh {path} of link {link} is unreadable "
                      f"({reason}); drawn as a sphere", stacklevel=3)
        return None
