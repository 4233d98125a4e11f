"""Left/right asymmetry: a surface mirrored in its midline plane and registered onto itself."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import MeshQuery, check_mesh
from bctscan.assess._compare import Plane
from bctscan.assess._register import IcpResult, align_icp
from bctscan.errors import InputError

# -- asymmetry ------------------------------------------------------------------------------


@dataclass(frozen=True)
class AsymmetryResult:
    """Left/right asymmetry: mean distance (mm) between the surface and its mirror image.

    ``distances`` (V,) per vertex of the mirrored surface to the original (NaN for vertices
    not used: outside ``vertex_mask`` or with no counterpart within ``max_distance``).
    """

    index_mm: float
    rms_mm: float
    plane: Plane
    n_used: int
    distances: np.ndarray = field(repr=False)
    icp: IcpResult | None = field(repr=False, default=None)

    def as_dict(self) -> dict[str, Any]:
        """The result as a JSON-ready dict (no per-vertex distances).

        Returns
        -------
        dict
            ``index_mm``, ``rms_mm``, ``n_used`` and the plane's point and normal.
        """
        return {
            "index_mm": self.index_mm,
            "rms_mm": self.rms_mm,
            "n_used": self.n_used,
            "plane_point": self.plane.point.tolist(),
            "plane_normal": self.plane.normal.tolist(),
        }


def mirror(points: np.ndarray, plane: Plane) -> np.ndarray:
    """Reflect (N, 3) points in a plane.

    Parameters
    ----------
    points : (N, 3) float ndarray, mm
        The points.
    plane : Plane
        The mirror.

    Returns
    -------
    (N, 3) float ndarray, mm
        The mirror images.
    """
    return cast(np.ndarray, points - 2.0 * plane.height(points)[:, None] * plane.normal)


def asymmetry(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    plane: Plane | None = None,
    vertex_mask: ArrayLike | None = None,
    refine: bool = True,
    max_distance: float = 20.0,
) -> AsymmetryResult:
    """Simple left/right asymmetry index.

    Mirror the surface about the sagittal plane (default: through the median vertex, normal
    along the left camera's x axis -- left/right in the image), optionally refine the mirror
    by rigid ICP of the mirror image onto the surface (absorbs a patient not centred or turned),
    then take the mean point-to-triangle distance of the mirrored vertices to the surface.
    0 for a perfectly symmetric torso.

    Parameters
    ----------
    vertices, faces : the torso mesh (mm)
    plane : Plane, optional
        The sagittal plane.
    vertex_mask : (V,) bool, optional
        Vertices whose mirror images count (e.g. the breast ROI); default all.
    refine : bool
        Refine the mirror with ICP.
    max_distance : float
        Mirrored vertices further than this from the surface (no counterpart) are ignored, mm.

    Returns
    -------
    AsymmetryResult
        The index (mm), the plane and the per-vertex distances.
    """
    v, f = check_mesh(vertices, faces, "mesh")
    if plane is None:
        plane = Plane.make(np.median(v, axis=0), [1.0, 0.0, 0.0])
    mv = mirror(v, plane)
    q = MeshQuery(v, f, what="mesh")
    icp = None
    if refine:
        icp = align_icp(mv, v, f, reject_mm=max_distance, query=q)
        mv = icp.apply(mv)
    d = q.closest(mv).distance
    use = d <= max_distance
    if vertex_mask is not None:
        m = np.asarray(vertex_mask, dtype=bool)
        if m.shape != (len(v),):
            raise InputError(f"vertex_mask has shape {m.shape}, expected ({len(v)},)")
        use &= m
    if not use.any():
        raise InputError("no vertex has a mirror counterpart; is the sagittal plane right?")
    dist = np.where(use, d, np.nan)
    return AsymmetryResult(
        index_mm=float(d[use].mean()),
        rms_mm=float(np.sqrt(np.mean(d[use] ** 2))),
        plane=plane,
        n_used=int(use.sum()),
        distances=dist,
        icp=icp,
    )
