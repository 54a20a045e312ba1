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
import os
import shutil
import stat
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..exceptions import FixedTimeRobotError, InvalidArgumentError
from ..files.cache import ENV, CacheEntryWarning, cache_dir, private_dir
from ..files.inputs import check_document, decode_text, file_kind, parse_document, read_bytes
from ..files.progress import open_task
from ..model.robots import Robot

__all__ = ["MeshPart", "visual_geometry", "resolve_mesh", "simplified_mesh", "MAX_FACES",
           "DEFAULT_COLOR", "PARTS_SCHEMA", "MAX_MESH_BYTES"]

#: triangles kept per visual mesh file (Panda: 11 files, about 30 000 triangles in all)
MAX_FACES = 3000
#: colour of a mesh that neither carries colours nor has a URDF material (RGBA in [0, 1])
DEFAULT_COLOR = (0.75, 0.75, 0.78, 1.0)
_FORMAT = 2  # bump when the cached layout changes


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


_COLOR = {"type": "array", "items": {"type": "number", "minimum": 0, "maximum": 1},
          "minItems": 4, "maxItems": 4, "description": "an RGBA colour, 4 numbers in [0, 1]"}
#: The schema of a mesh-cache entry's ``parts.json``: its key, and per part a file of the
#: entry's own directory (``part-K.stl``, no path), its colour, its triangles and its SHA-256.
PARTS_SCHEMA = {
    "type": "object", "description": "a mesh-cache index (an object)",
    "additionalProperties": False, "required": ["format", "key", "parts"],
    "properties": {
        "format": {"const": _FORMAT, "description": f"{_FORMAT}"},
        "key": {"type": "string", "description": "the entry's key"},
        "parts": {"type": "array", "minItems": 1, "description": "a list of parts",
                  "items": {"type": "object", "additionalProperties": False,
                            "required": ["file", "color", "faces", "sha256"],
                            "description": "a part: file, color, faces, sha256",
                            "properties": {
                                "file": {"type": "string", "pattern": r"^part-[0-9]{1,6}\.stl$",
                                         "description": "part-K.stl, a file of the entry"},
                                "color": {"anyOf": [{"type": "null"}, _COLOR],
                                          "description": "null or an RGBA colour, 4 numbers "
                                                         "in [0, 1]"},
                                "faces": {"type": "integer", "minimum": 0,
                                          "description": "an integer >= 0"},
                                "sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$",
                                           "description": "a SHA-256 (64 hex digits)"}}}}}}
#: the size caps of a mesh file the URDF names, of a cached part and of an entry's index
MAX_MESH_BYTES = 256 * 2**20
_MAX_PART_BYTES = 64 * 2**20
_MAX_INDEX_BYTES = 2**20


def _mesh_top(cache: Path | None) -> Path:
    """The mesh cache's directory: ``cache``, else the package's; when that cannot be
    written, this user's private ``fixedtime-robot-UID/meshes`` of the temporary directory
    (mode 0700, owned by this user: :func:`~fixedtime_robot.files.cache.private_dir`), else
    none (OSError). Never a directory another user could plant."""
    top = cache if cache is not None else cache_dir("meshes")
    if top is not None:
        try:
            top.mkdir(mode=0o700, parents=True, exist_ok=True)
            if top.is_dir() and os.access(top, os.W_OK | os.X_OK):
                return top
        except OSError:
            pass
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    own = private_dir(Path(tempfile.gettempdir()) / f"fixedtime-robot-{uid}")
    mine = None if own is None else private_dir(own / "meshes")
    if mine is None:
        raise OSError(f"no mesh cache can be written ({top or 'no home directory'}, nor a "
                      f"private directory of {tempfile.gettempdir()}); set {ENV} to a "
                      "writable directory")
    return mine


def _cached_parts(root: Path, key: str) -> list[MeshPart] | None:
    """The parts of the entry ``root``, or None when absent; a damaged or foreign entry (a
    part outside its directory, a symlink, a digest that differs, an index not of
    :data:`PARTS_SCHEMA`) is said in one line and None."""
    index = root / "parts.json"
    try:
        st = os.lstat(root)
    except OSError:
        return None
    try:
        if not stat.S_ISDIR(st.st_mode):
            raise InvalidArgumentError(f"{root} is {file_kind(st.st_mode)}, not a directory")
        text = decode_text(read_bytes(index, "mesh-cache index", max_bytes=_MAX_INDEX_BYTES),
                           f"mesh-cache index {index}")
        doc = parse_document(text, f"mesh-cache index {index}")
        check_document(doc, PARTS_SCHEMA, f"mesh-cache index {index}")
        if doc["key"] != key:
            raise InvalidArgumentError(f"{index} is stored under another key")
        parts = []
        for p in doc["parts"]:
            path = root / p["file"]
            pst = os.lstat(path)
            if not stat.S_ISREG(pst.st_mode) or path.resolve().parent != root.resolve():
                raise InvalidArgumentError(f"part {path} is {file_kind(pst.st_mode)} or a "
                                           "symlink, not a file of its entry")
            data = read_bytes(path, "mesh-cache part", max_bytes=_MAX_PART_BYTES)
            if hashlib.sha256(data).hexdigest() != p["sha256"]:
                raise InvalidArgumentError(f"part {path}: its digest does not match")
            parts.append(MeshPart(path, None if p["color"] is None else
                                  tuple(float(x) for x in p["color"]), int(p["faces"])))
        return parts
    except (FixedTimeRobotError, OSError) as exc:
        warnings.warn(f"mesh cache entry {root} ignored ({' '.join(str(exc).split())}); "
                      "simplifying the mesh again", CacheEntryWarning, stacklevel=4)
        return None


def _discard(root: Path) -> None:
    """Remove a cache entry: a symlink or a file itself (never what it points to)."""
    try:
        if root.is_symlink() or not root.is_dir():
            root.unlink()
        else:
            shutil.rmtree(root, ignore_errors=True)
    except OSError:
        pass


def simplified_mesh(path: Path, *, scale: NDArray[np.float64] | None = None,
                    max_faces: int = MAX_FACES, cache: Path | None = None) -> list[MeshPart]:
    """Read a mesh file, split it by colour, decimate it and cache the pieces as binary STL.

    A cache entry is a directory named by the key (the file's SHA-256 and the settings): its
    ``parts.json`` (:data:`PARTS_SCHEMA`) names files of that directory only, each with its
    SHA-256; an entry that does not match is said in one line and made again.

    Args:
        path: the mesh file (any format trimesh reads: DAE, STL, OBJ, GLB, ...; a regular
            file of at most :data:`MAX_MESH_BYTES`).
        scale: the URDF's ``scale`` (3,), baked into the vertices.
        max_faces: triangles kept for the whole file, shared by the colours by size (the
            decimation reaches its target to within a few percent).
        cache: cache directory (default :func:`~fixedtime_robot.files.cache.cache_dir`
            ``("meshes")``; there is no shared fallback).

    Returns:
        The parts, one per colour.

    Raises:
        ValueError: trimesh cannot read the file or it holds no triangles.
        OSError: no cache directory can be written.
        FixedTimeRobotError: the mesh file is not a regular file, or too large.
    """
    import trimesh

    scale = np.ones(3) if scale is None else np.asarray(scale, float).reshape(3)
    source = read_bytes(path, "mesh file", max_bytes=MAX_MESH_BYTES)
    digest = hashlib.sha256(source)
    digest.update(json.dumps([_FORMAT, max_faces, scale.round(9).tolist()]).encode())
    key = digest.hexdigest()[:24]
    top = _mesh_top(cache)
    root = top / key
    parts = _cached_parts(root, key)
    if parts is not None:
        return parts
    if os.path.lexists(root):  # a damaged entry is rebuilt
        _discard(root)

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
        data = mesh.export(file_type="stl")
        (tmp / name).write_bytes(data)
        doc.append({"file": name, "color": None if color is None else list(color),
                    "faces": int(len(mesh.faces)), "sha256": hashlib.sha256(data).hexdigest()})
    (tmp / "parts.json").write_text(json.dumps({"format": _FORMAT, "key": key, "parts": doc}))
    try:
        tmp.rename(root)  # atomic: readers see a whole entry or none
    except OSError:  # another process cached the same content meanwhile
        shutil.rmtree(tmp, ignore_errors=True)
    return [MeshPart(root / p["file"], None if p["color"] is None else tuple(p["color"]),
                     p["faces"]) for p in doc]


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
