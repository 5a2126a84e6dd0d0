"""A robot's visual meshes (STL, DAE, OBJ through trimesh; the URDF's boxes, cylinders, spheres) as triangle
arrays in their link frames, cached per file. COLLADA files say which axis is up and what a unit is; trimesh's
loader applies neither, so they are applied here (a Y_UP file is turned so that its Y becomes Z, as ROS viewers
do)."""

from __future__ import annotations

import dataclasses
import functools
import re
import warnings

import numpy as np
import trimesh

from primctl.mocap.errors import InputWarning
from primctl.printable import shown

# Y_UP -> Z_UP: (x, y, z) -> (x, -z, y).
_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_X_UP = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@dataclasses.dataclass
class LinkMesh:
    link: int
    vertices: np.ndarray    # (V, 3) in the link frame
    normals: np.ndarray     # (V, 3) unit, in the link frame
    faces: np.ndarray       # (F, 3) int32
    color: tuple


def _collada_frame(path: str) -> tuple[np.ndarray, float]:
    with open(path, "rb") as handle:
        head = handle.read(4096).decode("utf-8", "replace")
    up = re.search(r"<up_axis>\s*([XYZ])_UP\s*</up_axis>", head)
    unit = re.search(r"<unit[^>]*meter=\"([0-9.eE+-]+)\"", head)
    turn = {"Y": _Y_UP, "X": _X_UP}.get(up.group(1) if up else "Z", np.eye(3))
    return turn, float(unit.group(1)) if unit else 1.0


@functools.lru_cache(maxsize=512)
def _mesh_file(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3)) of a mesh file, in its own frame (metres, z up)."""
    loaded = trimesh.load(path, force="mesh", process=False)
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int32)
    if path.lower().endswith(".dae"):
        turn, unit = _collada_frame(path)
        vertices = unit * vertices @ turn.T
    return vertices, faces


@functools.lru_cache(maxsize=512)
def _shape(kind: str, size: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3)) of a URDF shape (robots.SHAPES), centred on its frame, a cylinder along z."""
    if kind == "box":
        made = trimesh.creation.box(extents=size)
    elif kind == "cylinder":
        made = trimesh.creation.cylinder(radius=size[0], height=size[1], sections=24)
    else:
        made = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    return np.asarray(made.vertices, dtype=np.float64), np.asarray(made.faces, dtype=np.int32)


def link_meshes(visuals, default_color=(0.75, 0.76, 0.80), merge_digits: int | None = None) -> list[LinkMesh]:
    """The meshes of robot visuals (primctl.kinematics.robots.MeshVisual), placed in their link frames with
    per-vertex normals (faces flattened, so that edges stay sharp). merge_digits: simplified for drawing many
    poses a second (the live view), vertices merged where they agree to that many decimals of a metre (2: a 1 cm
    grid, trimesh's merge_vertices) and the faces that collapsed dropped (the G1's 290,000 triangles become
    34,000, TALOS's 159,000 75,000)."""
    out, unreadable = [], []
    for visual in visuals:
        try:
            vertices, faces = _shape(*visual.shape) if visual.shape is not None else _mesh_file(visual.path)
        except Exception as error:  # noqa: BLE001 - any failure of trimesh's loaders on the file's bytes
            unreadable.append(f"{shown(visual.path)} ({type(error).__name__}: {shown(str(error), 120)})")
            continue
        placed = (vertices * visual.scale) @ visual.origin[:3, :3].T + visual.origin[:3, 3]
        if merge_digits is not None and len(faces):
            mesh = trimesh.Trimesh(placed, faces, process=False)
            mesh.merge_vertices(digits_vertex=merge_digits)
            mesh.update_faces(mesh.nondegenerate_faces())
            placed, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32)
        if len(faces) == 0:
            continue
        corners = placed[faces]                                # (F, 3, 3)
        normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(normal, axis=1, keepdims=True)
        normal = np.where(length > 0, normal / np.maximum(length, 1e-30), 0.0)
        if np.linalg.det(visual.origin[:3, :3] * visual.scale) < 0:  # a mirroring scale turns faces inside out
            normal = -normal
        color = visual.color if visual.color is not None and max(visual.color) > 0.05 else default_color
        out.append(LinkMesh(visual.link, corners.reshape(-1, 3), np.repeat(normal, 3, axis=0),
                            np.arange(3 * len(faces), dtype=np.int32).reshape(-1, 3), tuple(color)))
    if unreadable:
        warnings.warn(InputWarning(
            f"{len(unreadable)} mesh file{'s' if len(unreadable) > 1 else ''} cannot be read (e.g. {unreadable[0]}): "
            f"{'their links are drawn without them' if len(unreadable) > 1 else 'its link is drawn without it'} "
            f"(trimesh reads STL, DAE, OBJ)"), stacklevel=2)
    return out
