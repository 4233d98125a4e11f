"""Visit-to-visit follow-up: the signed change of the breasts and their volume change.

A later scan is registered onto an earlier one on the regions that should not change, then
the breasts' signed change and their volume change are measured (mm, ml, %).

See ``docs/measures.md``. Sides are the patient's (her left is on the image's right).
(Just over 500 lines: the records, their verdicts and the one function that fills them.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._breast_volume import (
    SIDES,
    breast_height_field,
    breast_region,
    change_volume_parts,
)
from bctscan.assess._closest import MeshQuery, check_mesh
from bctscan.assess._compare import mesh_distance, vertex_normals
from bctscan.assess._landmark_set import LANDMARK_NAMES, Landmarks
from bctscan.assess._register import IcpResult, _kabsch, align_icp
from bctscan.errors import InputError

#: Breast volume change (%, of the previous volume) below which a change is within measurement
#: error: the largest difference measured between reconstructions of two virtual captures of
#: the same unchanged torso (other sensor noise, turned 2 degrees and moved 15 mm), each
#: measured on its own landmarks (0.9 %; the follow-up's own change between them: 0.23 %),
#: rounded up to the 2 % the method is held to.
VOLUME_REPEATABILITY_PERCENT = 2.0
#: Surface change (95th percentile of |signed distance| over a breast, mm) below which it is
#: within measurement error: the largest measured between such reconstructions (0.41 mm),
#: rounded up.
DISTANCE_REPEATABILITY_MM = 0.5
#: A local change: skin that moved at least this far (mm) ...
LOCAL_CHANGE_MM = 1.0
#: ... over one connected patch at least this large (cm^2) is a change even where the breast
#: as a whole (95th percentile) is within measurement error: twice the largest such patch
#: found between reconstructions of two captures of the same unchanged torso (0.5 cm^2; a
#: lumpectomy dent deepened by 5 mm makes one of 2.5 cm^2 where the cameras see it).
LOCAL_AREA_CM2 = 1.0
#: A volume change is an estimate, not a measurement, when more than this share of it lies
#: in skin that one of the two scans does not show (filled from the skin around it; see
#: :func:`~bctscan.assess._breast_volume.change_volume_parts`).
ESTIMATED_SHARE = 0.25


@dataclass(frozen=True)
class SideChange:
    """One breast between two visits (mm, ml, %).

    ``distance_*``: signed distances of the current breast-region vertices to the previous
    surface (> 0: outwards): ``most_inward_mm`` / ``most_outward_mm`` the extremes, ``p1_mm`` /
    ``p99_mm`` the 1st and 99th percentiles, ``p95_abs_mm`` the 95th percentile of the
    absolute distance (the verdict uses it with ``largest_patch_cm2``, the largest connected
    patch of skin that moved by ``LOCAL_CHANGE_MM`` or more, cm^2). ``volume_*`` on the
    previous visit's region and chest-wall plane: ``volume_previous_ml`` its front height
    field (:func:`~bctscan.assess._breast_volume.breast_height_field`), ``volume_current_ml``
    that plus the change (:func:`~bctscan.assess._breast_volume.change_volume_parts`);
    ``volume_change_seen_ml`` the part of the change over the skin both scans show (the rest
    is filled in).
    """

    side: str
    volume_previous_ml: float
    volume_current_ml: float
    mean_signed_mm: float
    most_inward_mm: float
    most_outward_mm: float
    p1_mm: float
    p99_mm: float
    p95_abs_mm: float
    n_vertices: int
    largest_patch_cm2: float = 0.0
    volume_change_seen_ml: float | None = None

    @property
    def estimated_share(self) -> float:
        """The share of the volume change that lies in skin one of the scans does not show.

        Returns
        -------
        float
            0 to 1 (0 when the change is all in skin both scans show, or not known).
        """
        total = self.volume_change_ml
        if self.volume_change_seen_ml is None or abs(total) < 1e-9:
            return 0.0
        return float(np.clip(1.0 - self.volume_change_seen_ml / total, 0.0, 1.0))

    @property
    def volume_estimated(self) -> bool:
        """Whether the volume change is mostly filled in rather than measured.

        Returns
        -------
        bool
            True when the volume changed (beyond the repeatability) and more than
            ``ESTIMATED_SHARE`` of the change lies where a scan does not reach.
        """
        return not self.volume_within_error and self.estimated_share > ESTIMATED_SHARE

    @property
    def volume_change_ml(self) -> float:
        """Current minus previous volume (ml).

        Returns
        -------
        float
            Negative when the breast shrank.
        """
        return self.volume_current_ml - self.volume_previous_ml

    @property
    def volume_change_percent(self) -> float:
        """The volume change as a percentage of the previous volume.

        Returns
        -------
        float
            Percent.
        """
        return 100.0 * self.volume_change_ml / self.volume_previous_ml

    @property
    def volume_within_error(self) -> bool:
        """Whether the volume change is below ``VOLUME_REPEATABILITY_PERCENT``.

        Returns
        -------
        bool
            True when within measurement error.
        """
        return abs(self.volume_change_percent) < VOLUME_REPEATABILITY_PERCENT

    @property
    def local_change(self) -> bool:
        """A connected patch of at least ``LOCAL_AREA_CM2`` moved by ``LOCAL_CHANGE_MM`` or more.

        Returns
        -------
        bool
            True when such a patch exists.
        """
        return self.largest_patch_cm2 >= LOCAL_AREA_CM2

    @property
    def surface_within_error(self) -> bool:
        """Whether the surface change is within measurement error.

        Returns
        -------
        bool
            ``p95_abs_mm`` below ``DISTANCE_REPEATABILITY_MM`` and no local change.
        """
        return self.p95_abs_mm < DISTANCE_REPEATABILITY_MM and not self.local_change

    def as_dict(self) -> dict[str, Any]:
        """The side's numbers and verdicts as a JSON-ready dict.

        Returns
        -------
        dict
            Volumes (ml, %), distances (mm), verdicts and the vertex count.
        """
        return {
            "volume_previous_ml": round(self.volume_previous_ml, 2),
            "volume_current_ml": round(self.volume_current_ml, 2),
            "volume_change_ml": round(self.volume_change_ml, 2),
            "volume_change_percent": round(self.volume_change_percent, 2),
            "volume_change_seen_ml": None
            if self.volume_change_seen_ml is None
            else round(self.volume_change_seen_ml, 2),
            "volume_change_estimated_share": round(self.estimated_share, 3),
            "volume_verdict": "within measurement error"
            if self.volume_within_error
            else (
                "changed (estimate: partly in unscanned skin)"
                if self.volume_estimated
                else "changed"
            ),
            "distance_mm": {
                "mean_signed": round(self.mean_signed_mm, 3),
                "most_inward": round(self.most_inward_mm, 3),
                "most_outward": round(self.most_outward_mm, 3),
                "p1": round(self.p1_mm, 3),
                "p99": round(self.p99_mm, 3),
                "p95_abs": round(self.p95_abs_mm, 3),
            },
            "surface_verdict": "within measurement error"
            if self.surface_within_error
            else "changed",
            "largest_change_patch_cm2": round(self.largest_patch_cm2, 2),
            "local_verdict": "local change" if self.local_change else "no local change",
            "n_vertices": self.n_vertices,
        }


@dataclass(frozen=True)
class FollowupResult:
    """Change from a previous to a current scan (previous scan's frame, mm).

    ``registration`` takes the current scan onto the previous one; ``current_vertices`` are
    the current scan's vertices after it (``current_faces`` its faces); ``signed`` (Vc,) their
    signed distances to the previous surface (NaN outside the breast regions).
    """

    sides: dict[str, SideChange]
    registration: IcpResult
    stable_rms_mm: float
    landmarks_previous: Landmarks
    treated: str | None
    current_vertices: np.ndarray = field(repr=False)
    signed: np.ndarray = field(repr=False)
    current_faces: np.ndarray | None = field(repr=False, default=None)

    def as_dict(self) -> dict[str, Any]:
        """The follow-up as a JSON-ready dict.

        Returns
        -------
        dict
            The convention, the treated side, the registration, the repeatability limits and
            one entry per side.
        """
        return {
            "convention": (
                "sides are the patient's; her left is on the image's right; distance > 0: outwards"
            ),
            "treated": self.treated,
            "registration": {
                "rms_mm": round(self.registration.rms, 3),
                "stable_rms_mm": round(self.stable_rms_mm, 3),
                "matrix": np.round(self.registration.matrix, 6).tolist(),
            },
            "repeatability": {
                "volume_percent": VOLUME_REPEATABILITY_PERCENT,
                "distance_mm": DISTANCE_REPEATABILITY_MM,
                "local_change_mm": LOCAL_CHANGE_MM,
                "local_area_cm2": LOCAL_AREA_CM2,
            },
            **{s: c.as_dict() for s, c in self.sides.items()},
        }

    def format(self) -> str:
        """A short human-readable table, one row per side, and the verdicts.

        Returns
        -------
        str
            The table (ml, %, mm).
        """
        lines = [
            f"registered on the unchanging regions: rms {self.stable_rms_mm:.2f} mm",
            "side    previous ml  current ml   change ml       %   inward mm  outward mm",
        ]
        for s, c in self.sides.items():
            tag = " (treated)" if s == self.treated else ""
            lines.append(
                f"{s:<6}{c.volume_previous_ml:>12.1f}{c.volume_current_ml:>12.1f}{c.volume_change_ml:>12.1f}"
                f"{c.volume_change_percent:>8.1f}{c.most_inward_mm:>12.1f}{c.most_outward_mm:>12.1f}{tag}"
            )
            if c.volume_within_error:
                lines.append(
                    f"  {s} volume: within measurement error (< {VOLUME_REPEATABILITY_PERCENT:g} %)"
                )
            if c.volume_estimated:
                lines.append(
                    f"  {s} volume: an estimate; {100 * c.estimated_share:.0f} % of the change"
                    " lies in skin the scans do not show (the breast's side or fold), filled from"
                    f" the skin around it; measured on the skin both show:"
                    f" {c.volume_change_seen_ml:+.1f} ml"
                )
            if c.surface_within_error:
                lines.append(
                    f"  {s} surface: within measurement error (< {DISTANCE_REPEATABILITY_MM:g} mm)"
                )
            elif c.local_change:
                lines.append(
                    f"  {s} surface: local change, {c.largest_patch_cm2:.1f} cm2 moved by "
                    f"{LOCAL_CHANGE_MM:g} mm or more"
                )
        lines.append("sides are the patient's: her left is on the image's right")
        return "\n".join(lines)


def _seen_in(
    vertices: np.ndarray,
    normals: np.ndarray,
    other: MeshQuery,
    mask: ArrayLike,
    *,
    max_mm: float = 25.0,
    slide_mm: float = 3.0,
) -> np.ndarray:
    """(V,) bool: masked vertices with a counterpart on the other surface.

    A counterpart: the closest point is less than ``max_mm`` away and lies along the normal
    (less than ``slide_mm`` sideways), not on the other scan's edge.
    """
    out = np.zeros(len(vertices), dtype=bool)
    idx = np.flatnonzero(mask)
    if not len(idx):
        return out
    cp = other.closest(vertices[idx])
    off = cp.points - vertices[idx]
    along = np.einsum("nd,nd->n", off, normals[idx])
    side = np.sqrt(np.maximum(np.einsum("nd,nd->n", off, off) - along**2, 0.0))
    out[idx] = (cp.distance < max_mm) & (side < slide_mm)
    return out


def largest_patch_cm2(vertices: np.ndarray, faces: np.ndarray, mask: ArrayLike) -> float:
    """Area (cm^2) of the largest connected patch of masked vertices.

    A patch: masked vertices joined by edges of faces whose corners are all masked; a vertex
    counts a third of the area of its faces.

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        Mesh vertices.
    faces : (F, 3) int ndarray
        Mesh triangles.
    mask : (V,) array_like of bool
        The vertices that count.

    Returns
    -------
    float
        The largest patch's area, cm^2 (0 when there is none).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from bctscan.assess._compare import vertex_areas

    mask = np.asarray(mask, dtype=bool)
    f = faces[mask[faces].all(axis=1)]
    if not len(f):
        return 0.0
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    n = len(vertices)
    _, lab = connected_components(
        coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)), directed=False
    )
    used = np.zeros(n, dtype=bool)
    used[f] = True
    area = vertex_areas(vertices, f)
    sums = np.bincount(lab[used], weights=area[used])
    return float(sums.max() / 100.0) if len(sums) else 0.0


def stable_mask(vertices: ArrayLike, lm: Landmarks, *, treated: str | None = None) -> np.ndarray:
    """The regions that should not change between visits.

    The upper chest (from 35 % of the way from the higher nipple to the sternal notch, up to
    30 mm above the notch) and the sternum strip (within 20 mm of the midline, from the folds
    to the notch); front surface only.

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        The scan's vertices.
    lm : Landmarks
        The scan's landmarks (its body frame).
    treated : {"left", "right"}, optional
        The treated side; not used here (:func:`followup` adds the other breast's region).

    Returns
    -------
    (V,) bool ndarray
        The vertices in the unchanging regions.
    """
    b = lm.body(vertices)
    nb = {k: lm.body(lm[k][None])[0] for k in LANDMARK_NAMES}
    top_n = max(nb["nipple_left"][1], nb["nipple_right"][1])
    notch = nb["sternal_notch"][1]
    fold = min(nb["imf_left"][1], nb["imf_right"][1])
    front = b[:, 2] > min(nb["imf_left"][2], nb["imf_right"][2]) - 60.0
    half = 1.2 * max(abs(nb["nipple_left"][0]), abs(nb["nipple_right"][0]))
    upper = (
        (b[:, 1] > top_n + 0.35 * (notch - top_n))
        & (b[:, 1] < notch + 30.0)
        & (np.abs(b[:, 0]) < half)
    )
    sternum = (np.abs(b[:, 0]) < 20.0) & (b[:, 1] > fold) & (b[:, 1] <= notch)
    return cast(np.ndarray, front & (upper | sternum))


def followup(
    previous_vertices: ArrayLike,
    previous_faces: ArrayLike,
    current_vertices: ArrayLike,
    current_faces: ArrayLike,
    *,
    landmarks_previous: Landmarks,
    landmarks_current: Landmarks,
    treated: str | None = None,
    reject_mm: float = 15.0,
) -> FollowupResult:
    """Register the current scan onto the previous one and measure the change of each breast.

    Parameters
    ----------
    previous_vertices, previous_faces : the earlier scan (mm)
    current_vertices, current_faces : the later scan (mm, any pose)
    landmarks_previous, landmarks_current : Landmarks of each scan
        The current ones only start the registration (a landmark fit).
    treated : {"left", "right"}, optional
        The treated side: the other breast then also anchors the registration.
    reject_mm : float
        ICP ignores pairs further apart than this (mm).

    Returns
    -------
    FollowupResult
        Volumes on the previous visit's breast regions and chest-wall planes, for both visits.
    """
    if treated is not None and treated not in SIDES:
        raise InputError(f"treated side must be 'left' or 'right', got {treated!r}")
    pv, pf = check_mesh(previous_vertices, previous_faces, "previous scan")
    cv, cf = check_mesh(current_vertices, current_faces, "current scan")
    names = [n for n in LANDMARK_NAMES if treated is None or not n.endswith(treated)]
    src = np.stack([landmarks_current[n] for n in names])
    dst = np.stack([landmarks_previous[n] for n in names])
    R0, t0 = _kabsch(src, dst)
    init = np.eye(4)
    init[:3, :3], init[:3, 3] = R0, t0
    regions = {s: breast_region(pv, pf, landmarks_previous, s) for s in SIDES}
    keep_p = stable_mask(pv, landmarks_previous)
    if treated is not None:
        keep_p |= regions["left" if treated == "right" else "right"].vertex_mask
    fixed_faces = pf[keep_p[pf].all(axis=1)]
    if len(fixed_faces) < 50:
        raise InputError(
            "the previous scan shows too little of the upper chest and sternum to register the"
            " visits"
        )
    keep_c = stable_mask(cv, landmarks_current)
    if treated is not None:
        other = "left" if treated == "right" else "right"
        keep_c |= breast_region(cv, cf, landmarks_current, other).vertex_mask
    moving = cv[keep_c]
    if len(moving) < 50:
        raise InputError(
            "the current scan shows too little of the upper chest and sternum to register the"
            " visits"
        )
    q_fixed = MeshQuery(pv, fixed_faces, what="previous scan (unchanging regions)")
    icp = align_icp(
        moving,
        pv,
        fixed_faces,
        init=init,
        reject_mm=reject_mm,
        trim=0.9,
        max_iter=80,
        query=q_fixed,
    )
    cur = icp.apply(cv)
    q = MeshQuery(pv, pf, what="previous scan")
    # signed distances > 0 outwards whatever the previous scan's winding
    rmask = regions["left"].vertex_mask | regions["right"].vertex_mask
    outward = (
        1.0
        if float((vertex_normals(pv, pf)[rmask] @ landmarks_previous.anterior_axis).mean()) >= 0
        else -1.0
    )
    sides = {}
    signed = np.full(len(cv), np.nan)
    n_cur = vertex_normals(cur, cf)
    for s in SIDES:
        reg = regions[s]
        cur_reg = breast_region(cur, cf, landmarks_previous, s, plane=reg.plane)
        # the volume change cell by cell over the skin both scans measure, the rest of the
        # outline filled from it (a scan's edge or hole is no change)
        seen_c = _seen_in(cur, n_cur, q, cur_reg.vertex_mask)
        hp = breast_height_field(pv, pf, reg, landmarks_previous)
        hc = breast_height_field(cur, cf, cur_reg, landmarks_previous, grid=hp.grid)
        if (hp.covered & hc.covered).sum() < 20 or seen_c.sum() < 20:
            raise InputError(f"the two scans share too little of the {s} breast to compare them")
        v_prev = hp.volume_ml
        change_ml, seen_ml = change_volume_parts(hp, hc)
        v_cur = v_prev + change_ml
        idx = np.flatnonzero(seen_c)
        d = outward * mesh_distance(cur[idx], None, q.vertices, q.faces, query=q).signed
        signed[idx] = d
        moved = np.zeros(len(cv), dtype=bool)
        moved[idx] = np.abs(d) >= LOCAL_CHANGE_MM
        sides[s] = SideChange(
            s,
            v_prev,
            v_cur,
            float(d.mean()),
            float(d.min()),
            float(d.max()),
            float(np.percentile(d, 1)),
            float(np.percentile(d, 99)),
            float(np.percentile(np.abs(d), 95)),
            int(len(idx)),
            largest_patch_cm2(cur, cf, moved),
            seen_ml,
        )
    return FollowupResult(sides, icp, float(icp.rms), landmarks_previous, treated, cur, signed, cf)
