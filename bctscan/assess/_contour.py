"""Side-view contour error: the paper's mannequin validation (Lepoutre et al. 2014, Fig. 10).

The reconstruction and a reference are both seen through the side camera: each gives, on
every image row, the anterior edge of the torso's silhouette (the front profile). The error
on a row is the horizontal offset between the two edges, converted from pixels to mm at the
contour's depth (``Z / fx``, i.e. measured in the plane through the contour point that faces
the side camera) -- the paper's "same plane of projection".

Two kinds of reference:

* a mesh (the virtual rig's truth, or another scanner's mesh in the same frame): its
  silhouette edge is computed exactly from the projected triangle edges, like the
  reconstruction's;
* the side photograph itself: the torso is segmented (Otsu threshold on the smoothed image,
  the largest component, holes filled) and the edge refined to sub-pixel precision where the
  intensity crosses the threshold along the row.

Conventions
-----------
* Meshes are in mm in the left-camera frame; the side camera maps them with
  ``x_side = R x_left + T`` and its intrinsics ``K`` (ideal pinhole; a side image with lens
  distortion ``D`` has its edge points undistorted before comparison).
* Rows are image rows of the side camera (the camera must be roughly upright).
* "Anterior" is the side of the silhouette facing the left camera (the stereo rig looks at
  the front of the torso).
* ``error_mm`` > 0: the reconstruction lies anterior of (outside) the reference.
* ``height_mm``: height of the contour point, up positive, in the side camera frame
  (``-Y_side``), mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan import constants
from bctscan.assess._closest import check_mesh
from bctscan.assess._side_camera import SideCamera, anterior_sign
from bctscan.assess._side_image import image_profile, segment_side_image
from bctscan.assess._silhouette import (
    Profile,
    _mesh_parts,
    boundary_edge_mask,
    mesh_profile,
    near_surface,
    roi_height_range,
)
from bctscan.errors import InputError

__all__ = [
    "ContourError",
    "Profile",
    "SideCamera",
    "anterior_sign",
    "boundary_edge_mask",
    "contour_error",
    "image_profile",
    "mesh_profile",
    "near_surface",
    "roi_height_range",
    "segment_side_image",
]


@dataclass(frozen=True)
class ContourError:
    """Contour error along the torso height (see module notes for signs and frames).

    Arrays, one entry per compared side-image row: ``rows``, ``height_mm``, ``error_mm``
    (signed), ``recon_u`` / ``reference_u`` (px), ``mm_per_px``, ``in_roi``, ``valid``,
    ``covered``.
    Two kinds of row are ``valid == False``, plotted but left out of the summaries:

    * rows the scan does not cover (``covered == False``, counted in ``n_uncovered``): the
      reconstruction's front silhouette there is the open edge of a hole (e.g. under the
      breast, where the fold hides the skin from a camera) or of the scan (its top and
      bottom), not the surface -- or, against a reference mesh, the reference's silhouette
      point has no reconstructed surface within ``constants.CONTOUR_GAP_MM`` while the
      reconstruction's own silhouette point lies on the reference surface (the scan is
      right where it is, it just does not reach that far). The per-row distance measures
      missing data there, not inaccuracy (coverage is reported by ``surface_accuracy``);
    * rows where the silhouette runs nearly horizontally (slope above ``max_slope`` px per
      row, e.g. under a ptotic breast): a per-row horizontal distance is meaningless there
      (counted in ``n_excluded``, covered rows only).

    A reconstruction that is wrong where it exists (shifted, bulging) is never uncovered:
    its silhouette is the surface, and its distance from the reference is reported in full.
    Summaries of ``|error_mm|`` over the valid ROI rows (all valid rows when no ROI is
    known): ``max_roi``, ``mean_roi``; over all valid rows: ``max``, ``mean``, ``rms``.
    """

    source: str
    rows: np.ndarray = field(repr=False)
    height_mm: np.ndarray = field(repr=False)
    error_mm: np.ndarray = field(repr=False)
    recon_u: np.ndarray = field(repr=False)
    reference_u: np.ndarray = field(repr=False)
    mm_per_px: np.ndarray = field(repr=False)
    in_roi: np.ndarray = field(repr=False)
    valid: np.ndarray = field(repr=False)
    roi_range_mm: tuple[float, float] | None
    n_rows: int
    n_excluded: int
    max: float
    mean: float
    rms: float
    max_roi: float
    mean_roi: float
    height_at_max_roi: float
    # None only until __post_init__ fills it (every row covered)
    covered: np.ndarray = field(default=None, repr=False)  # type: ignore[arg-type]
    n_uncovered: int = 0
    n_uncovered_roi: int = 0

    def __post_init__(self) -> None:
        if self.covered is None:
            object.__setattr__(self, "covered", np.ones(len(self.rows), dtype=bool))

    def as_dict(self, arrays: bool = False) -> dict[str, Any]:
        """Summary numbers (and, with ``arrays=True``, the per-row curves as lists).

        Parameters
        ----------
        arrays : bool
            Add the per-row curves (``height_mm``, ``error_mm``, ``in_roi``, ``valid``,
            ``covered``) as lists.

        Returns
        -------
        dict
            JSON-ready numbers (mm); non-finite values become None.
        """

        def f(x: float | None) -> float | None:
            return None if x is None or not np.isfinite(x) else float(x)

        d = {
            "source": self.source,
            "n_rows": self.n_rows,
            "n_excluded": self.n_excluded,
            "n_uncovered": self.n_uncovered,
            "n_uncovered_roi": self.n_uncovered_roi,
            "max": f(self.max),
            "mean": f(self.mean),
            "rms": f(self.rms),
            "max_roi": f(self.max_roi),
            "mean_roi": f(self.mean_roi),
            "height_at_max_roi": f(self.height_at_max_roi),
            "roi_range_mm": None
            if self.roi_range_mm is None
            else [float(x) for x in self.roi_range_mm],
        }
        if arrays:
            d["height_mm"] = self.height_mm.tolist()
            d["error_mm"] = self.error_mm.tolist()
            d["in_roi"] = self.in_roi.tolist()
            d["valid"] = self.valid.tolist()
            d["covered"] = self.covered.tolist()
        return d

    def format(self) -> str:
        """A short human-readable summary.

        Returns
        -------
        str
            The errors (mm) and the rows left out.
        """

        def mm(x: float) -> str:
            return "n/a" if not np.isfinite(x) else f"{x:.3f} mm"

        left_out = []
        if self.n_uncovered:
            left_out.append(
                f"{self.n_uncovered} not covered by the scan ({self.n_uncovered_roi} in ROI)"
            )
        if self.n_excluded:
            left_out.append(f"{self.n_excluded} with a nearly horizontal silhouette")
        return (
            f"contour error vs {self.source} over {self.n_rows} rows: "
            f"ROI max {mm(self.max_roi)} mean {mm(self.mean_roi)}; "
            f"all max {mm(self.max)} mean {mm(self.mean)} rms {mm(self.rms)}"
            + (f"; left out: {', '.join(left_out)}" if left_out else "")
        )


# -- the comparison -------------------------------------------------------------------------


def contour_error(
    vertices: ArrayLike,
    faces: ArrayLike,
    camera: Any,
    *,
    reference: Any = None,
    side_image: ArrayLike | None = None,
    roi: Any = None,
    threshold: float | None = None,
    max_slope: float = 3.0,
    boundary_px: float = 1.0,
    gap_mm: float | None = None,
    coverage_reference: Any = None,
) -> ContourError:
    """Side-view contour error of a reconstruction against a reference mesh or a side photo.

    Parameters
    ----------
    vertices : (V, 3) float, mm, left-camera frame
    faces : (F, 3) int
        The reconstructed mesh.
    camera : SideCamera or GroundTruth-like
        The side camera (a truth object's ``side_K/side_R/side_T`` are used).
    reference : (vertices, faces[, face_roi]) or mesh-like, optional
        Reference mesh in the same frame (e.g. the truth, or another scanner's mesh
        aligned with :func:`align_icp`). Its ``face_roi`` (if any) gives the ROI heights.
    side_image : (H, W) or (H, W, 3) array, optional
        The side photograph; exactly one of ``reference`` and ``side_image`` is needed.
    roi : (lo, hi) heights in mm, or GroundTruth-like, optional
        ROI height range (``-Y_side``); by default from the reference's ``face_roi``; without
        any, every row counts as ROI.
    threshold : float, optional
        Segmentation threshold in [0, 1] for ``side_image`` (default: three-class Otsu).
    max_slope : float
        Rows where the reference's or the reconstruction's silhouette moves more than this
        many columns per row (nearly horizontal, within ~18 degrees for 3, or jumping from
        one surface to another) are excluded from the summaries.
    boundary_px : float
        A row whose reconstructed silhouette is within this many columns of the crossing of
        an open boundary edge of the reconstruction (a hole's or the scan's rim) is not
        covered by the scan (see :class:`ContourError`).
    gap_mm : float
        Against a reference mesh, a row is also not covered when the reference's silhouette
        point has no reconstructed surface within ``gap_mm`` while the reconstruction's own
        silhouette point lies within ``gap_mm`` of the reference (default
        ``constants.CONTOUR_GAP_MM``, 1 mm: the scan's silhouette is on the true surface, the
        true silhouette is not on the scan -- missing data, not a shifted surface; a surface
        shifted by more than ``gap_mm`` fails the second test and is reported in full).
    coverage_reference : (vertices, faces[, face_roi]) or mesh-like, optional
        With ``side_image``: a mesh of the true surface (e.g. the virtual rig's truth) used
        only for that coverage test (a photograph has no 3D silhouette point). Without it,
        a side-image comparison detects uncovered rows from the open boundary alone.

    Returns
    -------
    ContourError
        The per-row profile errors and their summary.
    """
    cam = camera if isinstance(camera, SideCamera) else SideCamera.from_truth(camera)
    v, f = check_mesh(vertices, faces, "reconstruction")
    if (reference is None) == (side_image is None):
        raise InputError(
            "contour_error needs exactly one reference: a mesh (reference=) or a side image"
            " (side_image=)"
        )
    sign = anterior_sign(cam, v)
    rec = mesh_profile(v, f, cam, sign, what="reconstruction", boundary_px=boundary_px)
    gap = constants.CONTOUR_GAP_MM if gap_mm is None else float(gap_mm)
    roi_range = None
    if roi is not None:
        if isinstance(roi, tuple | list) and len(roi) == 2 and np.isscalar(roi[0]):
            roi_range = (float(min(roi)), float(max(roi)))
        else:
            roi_range = roi_height_range(roi, cam)
    if reference is not None:
        rv, rf, rroi = _mesh_parts(reference, "reference")
        rv, rf = check_mesh(rv, rf, "reference mesh")
        ref = mesh_profile(rv, rf, cam, sign, what="reference mesh", boundary_px=None)
        if roi_range is None and rroi is not None:
            roi_range = roi_height_range(rv, cam, rf, rroi)
        source = "reference mesh"
    else:
        # not None: exactly one of reference and side_image is given (checked above)
        ref = image_profile(cast(ArrayLike, side_image), cam, sign, threshold=threshold)
        source = "side image"
    common, ia, ib = np.intersect1d(rec.rows, ref.rows, return_indices=True)
    if len(common) == 0:
        raise InputError(
            f"the reconstruction and the {source} share no side-camera rows; wrong side camera?"
        )
    # rows the scan does not cover: the reconstruction's silhouette is the rim of a hole or of
    # the scan (an open boundary edge), or -- against a mesh -- the reference's silhouette
    # point has no reconstructed surface near it while the reconstruction's silhouette point
    # lies on the reference (missing data, not a shifted surface)
    # not None: the reconstruction's profile is taken with a boundary_px
    covered = ~cast(np.ndarray, rec.on_boundary)[ia]
    if reference is not None:
        cov, cv, cf = ref, rv, rf
    elif coverage_reference is not None:
        cv, cf, _ = _mesh_parts(coverage_reference, "coverage_reference")
        cv, cf = check_mesh(cv, cf, "coverage reference mesh")
        cov = mesh_profile(cv, cf, cam, sign, what="coverage reference mesh", boundary_px=None)
    else:
        cov = None
    if cov is not None and covered.any():
        pos = np.searchsorted(cov.rows, common)
        pos = np.minimum(pos, len(cov.rows) - 1)
        has = cov.rows[pos] == common
        chk = np.flatnonzero(covered & has)
        cov_left = (cov.points[pos[chk]] - cam.T) @ cam.R  # side frame -> left frame
        reached = near_surface(cov_left, v, f, gap)
        miss = chk[~reached]
        if len(miss):
            rec_left = (rec.points[ia[miss]] - cam.T) @ cam.R
            on_ref = near_surface(rec_left, cv, cf, gap)
            covered[miss[on_ref]] = False
    # rows where the silhouette runs nearly horizontally (under the breast) are ill-posed for a
    # per-row horizontal comparison: a tiny vertical offset becomes a huge error there
    # (either silhouette: where the scan's jumps from one surface to another, e.g. from the
    # lowest reconstructed row of the breast to the chest wall, the row compares two parts)
    if len(common) > 1:
        slope = np.maximum(
            np.abs(np.gradient(ref.u[ib], common)), np.abs(np.gradient(rec.u[ia], common))
        )
    else:
        slope = np.zeros(1)
    steep = slope > max_slope
    depth_pts = ref.points[ib] if reference is not None else rec.points[ia]
    mm_per_px = depth_pts[:, 2] / cam.K[0, 0]
    height = -depth_pts[:, 1]
    err = sign * (rec.u[ia] - ref.u[ib]) * mm_per_px
    order = np.argsort(height)
    common, height, err, mm_per_px = common[order], height[order], err[order], mm_per_px[order]
    rec_u, ref_u = rec.u[ia][order], ref.u[ib][order]
    covered = covered[order]
    steep = steep[order]
    valid = ~steep & covered
    in_roi = (
        np.ones(len(common), dtype=bool)
        if roi_range is None
        else ((height >= roi_range[0]) & (height <= roi_range[1]))
    )
    a = np.abs(err)
    use = valid & in_roi
    ar = a[use]
    if len(ar):
        j = int(np.argmax(ar))
        max_roi, mean_roi, h_max = float(ar[j]), float(ar.mean()), float(height[use][j])
    else:
        max_roi = mean_roi = h_max = float("nan")
    av = a[valid] if valid.any() else np.array([np.nan])
    return ContourError(
        source=source,
        rows=common,
        height_mm=height,
        error_mm=err,
        recon_u=rec_u,
        reference_u=ref_u,
        mm_per_px=mm_per_px,
        in_roi=in_roi,
        valid=valid,
        roi_range_mm=roi_range,
        n_rows=len(common),
        n_excluded=int((steep & covered).sum()),
        max=float(np.max(av)),
        mean=float(np.mean(av)),
        rms=float(np.sqrt(np.mean(av**2))),
        max_roi=max_roi,
        mean_roi=mean_roi,
        height_at_max_roi=h_max,
        covered=covered,
        n_uncovered=int((~covered).sum()),
        n_uncovered_roi=int((~covered & in_roi).sum()),
    )
