"""``Reconstruction``: the pipeline's result (mesh in mm, left camera frame, timings, QA)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bctscan.io import atomic_write_bytes
from bctscan.recon._params import ReconstructionParams


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, *, comment: str = "") -> bytes:
    """Binary little-endian PLY of a triangle mesh (float32 vertices, int32 faces)."""
    v = np.ascontiguousarray(vertices, dtype="<f4")
    f = np.asarray(faces, dtype="<i4")
    head = ["ply", "format binary_little_endian 1.0", "comment bctscan surface, mm, left camera frame (OpenCV)"]
    if comment:
        head.append(f"comment {comment}")
    head += [f"element vertex {v.shape[0]}", "property float x", "property float y", "property float z",
             f"element face {f.shape[0]}", "property list uchar int vertex_indices", "end_header"]
    rec = np.empty(f.shape[0], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    return ("\n".join(head) + "\n").encode("ascii") + v.tobytes() + rec.tobytes()


@dataclass
class Reconstruction:
    """A reconstructed surface.

    Attributes
    ----------
    vertices : (V, 3) float64
        mm, in the ORIGINAL (unrectified) left camera frame, OpenCV convention
        (x right, y down, z forward).
    faces : (F, 3) int32
    timings : dict[str, float]
        Seconds per stage, plus ``"total"``.
    qa : dict
        Quality figures and plain-language ``warnings`` (see :func:`bctscan.recon.reconstruct`).
    params : ReconstructionParams
    debug : dict[str, ndarray]
        Stage images (only with ``debug=True``).
    points : (P, 3) float64
        Every filtered, triangulated stripe-edge point (all rows, before meshing), mm.
    """

    vertices: np.ndarray
    faces: np.ndarray
    timings: dict = field(default_factory=dict)
    qa: dict = field(default_factory=dict)
    params: ReconstructionParams = field(default_factory=ReconstructionParams)
    debug: dict = field(default_factory=dict)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def n_points(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])

    def save_ply(self, path: str | Path) -> None:
        """Write the mesh as binary PLY (mm, left camera frame), atomically."""
        atomic_write_bytes(path, ply_bytes(self.vertices, self.faces))

    def summary(self) -> dict:
        """JSON-ready summary: counts, timings, QA."""
        return {"points": self.n_points, "triangles": self.n_triangles,
                "seconds": float(self.timings.get("total", 0.0)),
                "timings": {k: float(v) for k, v in self.timings.items()}, "qa": self.qa}
