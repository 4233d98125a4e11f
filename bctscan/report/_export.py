"""Mesh export: binary PLY, STL, OBJ, written atomically (never half a file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bctscan.errors import InputError
from bctscan.io import atomic_write_bytes

#: Suffix -> trimesh file type.
MESH_FORMATS = {".ply": "ply", ".stl": "stl", ".obj": "obj"}


def mesh_bytes(vertices, faces, fmt: str, *, vertex_colors=None) -> bytes:
    """Encode a triangle mesh (mm) as ``ply`` (binary), ``stl`` (binary) or ``obj`` bytes."""
    import trimesh

    fmt = fmt.lower().lstrip(".")
    if fmt not in MESH_FORMATS.values():
        raise InputError(f"mesh format {fmt!r} is not one of ply, stl, obj")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces if faces is not None else np.zeros((0, 3)), dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise InputError(f"mesh to export needs (V, 3) vertices, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"mesh to export needs (F, 3) faces, got shape {f.shape}")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise InputError("mesh to export has faces indexing missing vertices")
    if fmt == "stl" and len(f) == 0:
        raise InputError("STL holds triangles only; this mesh has none (export PLY instead)")
    mesh = trimesh.Trimesh(v, f, vertex_colors=vertex_colors, process=False, validate=False)
    if fmt == "ply":
        data = trimesh.exchange.ply.export_ply(mesh, encoding="binary")
    elif fmt == "stl":
        data = trimesh.exchange.stl.export_stl(mesh)
    else:
        data = trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_color=False,
                                               include_texture=False, header="bctscan mesh, mm")
    return data.encode() if isinstance(data, str) else bytes(data)


def export_mesh(path: str | Path, vertices, faces, *, vertex_colors=None) -> Path:
    """Write a mesh; the format follows the suffix (.ply binary, .stl binary, .obj).

    Atomic: the file appears complete or not at all.
    """
    path = Path(path)
    fmt = MESH_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(f"cannot export {path}: use a .ply, .stl or .obj file name")
    atomic_write_bytes(path, mesh_bytes(vertices, faces, fmt, vertex_colors=vertex_colors))
    return path
