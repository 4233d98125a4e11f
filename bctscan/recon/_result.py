"""``Reconstruction``: the pipeline's result (mesh in mm, left camera frame, timings, QA)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bctscan.io import atomic_write_bytes
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._qa import ReconstructionQA


def ply_bytes(
    vertices: np.ndarray, faces: np.ndarray, *, comment: str = "", quality: np.ndarray | None = None
) -> bytes:
    """Binary little-endian PLY of a triangle mesh (float32 vertices, int32 faces).

    Parameters
    ----------
    vertices : (V, 3) float ndarray
        Vertex positions, mm.
    faces : (F, 3) int ndarray
        Triangles as vertex indices.
    comment : str
        An extra ``comment`` line for the header.
    quality : (V,) float ndarray, optional
        In [0, 1], written as the vertex property ``quality`` (MeshLab's name; the
        reconstruction's per-vertex confidence).

    Returns
    -------
    bytes
        The whole file.
    """
    v = np.ascontiguousarray(vertices, dtype="<f4")
    f = np.asarray(faces, dtype="<i4")
    head = [
        "ply",
        "format binary_little_endian 1.0",
        "comment bctscan surface, mm, left camera frame (OpenCV)",
    ]
    if comment:
        head.append(f"comment {comment}")
    props = ["property float x", "property float y", "property float z"]
    if quality is not None and len(quality) == v.shape[0]:
        props.append("property float quality")
        v = np.ascontiguousarray(np.column_stack([v, np.asarray(quality, "<f4")]), dtype="<f4")
    head += [
        f"element vertex {v.shape[0]}",
        *props,
        f"element face {f.shape[0]}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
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
        Quality figures and plain-language ``warnings``: ``report.as_dict()``, JSON-ready.
    params : ReconstructionParams
    debug : dict[str, ndarray]
        Stage images (only with ``debug=True``).
    points : (P, 3) float64
        Every filtered, triangulated stripe-edge point (all rows, before meshing), mm.
    confidence : (V,) float32, [0, 1]
        Per vertex: how well its stripe edge agrees with the projector's geometry (the
        light-plane check, :mod:`bctscan.recon._pencil`): 1 on its light plane, 0 at the
        tolerance beyond which points are dropped. A vertex between two edges takes the
        nearest edge point's. Empty when the check was off.
    report : ReconstructionQA or None
        The same quality figures as a typed record.
    """

    vertices: np.ndarray
    faces: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    qa: dict[str, Any] = field(default_factory=dict)
    params: ReconstructionParams = field(default_factory=ReconstructionParams)
    debug: dict[str, np.ndarray] = field(default_factory=dict)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    report: ReconstructionQA | None = None

    @property
    def n_points(self) -> int:
        """Number of vertices.

        Returns
        -------
        int
            ``len(vertices)``.
        """
        return int(self.vertices.shape[0])

    @property
    def n_triangles(self) -> int:
        """Number of triangles.

        Returns
        -------
        int
            ``len(faces)``.
        """
        return int(self.faces.shape[0])

    def save_ply(self, path: str | Path) -> None:
        """Write the mesh as binary PLY (mm, left camera frame), atomically.

        Parameters
        ----------
        path : str or Path
            The file to write (replaced in one step: never half written).
        """
        atomic_write_bytes(path, ply_bytes(self.vertices, self.faces, quality=self.confidence))

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: counts, timings, QA.

        Returns
        -------
        dict
            ``points``, ``triangles``, ``seconds`` (total), ``timings`` (per stage), ``qa``.
        """
        return {
            "points": self.n_points,
            "triangles": self.n_triangles,
            "seconds": float(self.timings.get("total", 0.0)),
            "timings": {k: float(v) for k, v in self.timings.items()},
            "qa": self.qa,
        }
