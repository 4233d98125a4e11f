"""Comparing a scan with another scanner's mesh.

Rigid registration, distances both ways and coverage (mm).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import MeshQuery, check_mesh
from bctscan.assess._compare import MeshDistance, mesh_distance, vertex_areas
from bctscan.assess._register import IcpResult, _kabsch, align_icp
from bctscan.errors import InputError


@dataclass(frozen=True)
class ReferenceComparison:
    """A mesh against a reference mesh (mm), after rigid registration of the mesh onto it.

    ``to_reference``: distances of the registered mesh's vertices to the reference surface;
    ``from_reference``: of the reference's vertices to the mesh. ``coverage`` is the share of
    the reference's area (its vertices' areas) within ``coverage_mm`` of the mesh, and
    ``overlap`` the share of the mesh's area within it of the reference. ``init`` says how the
    registration started (``"landmarks"`` or ``"centroids"``).
    """

    to_reference: MeshDistance = field(repr=False)
    from_reference: MeshDistance = field(repr=False)
    coverage: float
    overlap: float
    coverage_mm: float
    registration: IcpResult
    init: str
    vertices: np.ndarray = field(repr=False)

    def as_dict(self) -> dict[str, Any]:
        """The comparison as a JSON-ready dict (no per-vertex arrays).

        Returns
        -------
        dict
            Distances both ways (mm), coverage, overlap and the registration.
        """
        return {
            "to_reference_mm": self.to_reference.as_dict(),
            "from_reference_mm": self.from_reference.as_dict(),
            "coverage": round(self.coverage, 4),
            "overlap": round(self.overlap, 4),
            "coverage_mm": self.coverage_mm,
            "init": self.init,
            "registration": {
                "rms_mm": round(self.registration.rms, 3),
                "converged": self.registration.converged,
                "matrix": np.round(self.registration.matrix, 6).tolist(),
            },
        }

    def format(self) -> str:
        """A short human-readable summary.

        Returns
        -------
        str
            The registration, the distances both ways (mm) and the coverage.
        """
        a, b = self.to_reference, self.from_reference
        return "\n".join(
            [
                f"registered ({self.init} start): rms {self.registration.rms:.2f} mm",
                f"mesh -> reference: mean {a.mean:.2f} mm, mean signed {a.mean_signed:+.2f} mm,"
                f" rms {a.rms:.2f}, p95 {a.p95:.2f}, max {a.max:.1f}",
                f"reference -> mesh: mean {b.mean:.2f} mm, mean signed {b.mean_signed:+.2f} mm,"
                f" rms {b.rms:.2f}, p95 {b.p95:.2f}, max {b.max:.1f}",
                f"coverage of the reference within {self.coverage_mm:g} mm:"
                f" {100 * self.coverage:.1f} %; "
                f"mesh overlapping the reference: {100 * self.overlap:.1f} %",
            ]
        )


def compare_with_reference(
    vertices: ArrayLike,
    faces: ArrayLike,
    ref_vertices: ArrayLike,
    ref_faces: ArrayLike,
    *,
    init: np.ndarray | None = None,
    landmark_frames: Any = None,
    coverage_mm: float = 3.0,
    reject_mm: float = 20.0,
) -> ReferenceComparison:
    """Register a mesh onto a reference mesh (rigid) and measure the distances both ways.

    Parameters
    ----------
    vertices, faces : the mesh (mm)
    ref_vertices, ref_faces : the reference (another scanner's mesh, mm, any frame)
    init : (4, 4), optional
        Starting transform of the mesh onto the reference.
    landmark_frames : ((up, anterior), (up, anterior)), optional
        The two meshes' body frames: when given (and no ``init``), the registration starts from
        the landmark fit (:func:`bctscan.assess.detect_landmarks` on both); if detection
        fails, or without it, from the centroids.
    coverage_mm : float
        Distance within which a surface counts as covered, mm.
    reject_mm : float
        ICP ignores pairs further apart than this, mm.

    Returns
    -------
    ReferenceComparison
        The registered mesh, the distances both ways and the coverage.
    """
    v, f = check_mesh(vertices, faces, "mesh")
    rv, rf = check_mesh(ref_vertices, ref_faces, "reference mesh")
    how = "given"
    if init is None:
        init = np.eye(4)
        how = "centroids"
        if landmark_frames is not None:
            from bctscan.assess._landmark_set import LANDMARK_NAMES
            from bctscan.assess._landmarks import detect_landmarks

            try:
                (u1, a1), (u2, a2) = landmark_frames
                l1 = detect_landmarks(v, f, up=u1, anterior=a1)
                l2 = detect_landmarks(rv, rf, up=u2, anterior=a2)
                R, t = _kabsch(
                    np.stack([l1[k] for k in LANDMARK_NAMES]),
                    np.stack([l2[k] for k in LANDMARK_NAMES]),
                )
                init[:3, :3], init[:3, 3] = R, t
                how = "landmarks"
            except InputError:
                pass
        if how == "centroids":
            init[:3, 3] = rv.mean(axis=0) - v.mean(axis=0)
    q = MeshQuery(rv, rf, what="reference mesh")
    icp = align_icp(v, rv, rf, init=init, reject_mm=reject_mm, trim=0.9, max_iter=80, query=q)
    moved = icp.apply(v)
    to_ref = mesh_distance(moved, f, rv, rf, query=q)
    from_ref = mesh_distance(rv, rf, moved, f)
    wa, wr = vertex_areas(moved, f), vertex_areas(rv, rf)
    overlap = float(wa[to_ref.unsigned <= coverage_mm].sum() / max(wa.sum(), 1e-12))
    coverage = float(wr[from_ref.unsigned <= coverage_mm].sum() / max(wr.sum(), 1e-12))
    return ReferenceComparison(to_ref, from_ref, coverage, overlap, coverage_mm, icp, how, moved)
