"""Torso landmarks proposed from the surface geometry.

The sternal notch, the nipples, the inframammary folds and the midline plane.

Method (all lengths mm; see ``docs/measures.md``):

1. **Body frame.** The caller says which way is up and which way the patient faces
   (default: the left camera's frame, up = -y, anterior = -z, the patient facing the
   cameras). The patient's left is ``up x anterior``: +x in the camera frame, on the image's
   right.
2. **Samples.** The mesh is resampled on a 2 mm voxel grid (mean position and mean
   area-weighted normal per voxel), so that every step sees an even density.
3. **Midline plane.** The samples are mirrored in the plane through their median, normal
   to the left/right axis, and the mirror image registered onto the samples by trimmed rigid
   ICP. The composition is a reflection; its plane (eigenvector of eigenvalue -1, through
   the mean of each point and its registered mirror image) is the midline.
4. **Midline profile.** The most anterior sample per 2 mm height bin within 8 mm of the
   midline: the front profile of the sternum and abdomen.
5. **Nipples.** On each side, more than 25 mm from the midline, the facing-forward sample
   of greatest *prominence* (anterior coordinate minus the midline profile at the same
   height) is the breast's apex. Within 40 mm of it the nipple is the sample of greatest
   convexity at nipple scale (normal offset of the sample from the mean of its 7 mm
   neighbourhood); where no nipple bump stands out, the apex is kept (confidence 0.3). A
   scan often loses the dark areola: when the mesh has a round hole (perimeter 40 to 160
   mm: an areola 13 to 50 mm across, not a stripe's gap) within 45 mm of the apex, the
   centre of the largest such hole, put back on the dome
   (:func:`bctscan.assess._holes.small_holes`), is the nipple instead (confidence 0.6; the
   nipple's own few mm above the areola are not in the scan). When another such hole at
   least 0.7 times its perimeter lies more than 10 mm away, either could be the areola: the
   largest is kept, unsure (confidence 0.35). Likewise a bump with a rival (a peak of its
   own, the highest within 6 mm) more than 10 mm away standing out at least 0.7 times as
   much (noise on a blurred pair) is unsure.
6. **Inframammary folds.** From 15 to 160 mm below each nipple and within 70 mm of it
   sideways, the concavity at fold scale (normal offset from the mean of a 12 mm
   neighbourhood) is taken per 5 mm column; the column maxima trace the crease; a
   quadratic through them gives the lateral position of its lowest point, and the most
   concave sample there is the fold's lowest point. Where the crease is hidden (a scan from
   the front of a breast hanging over its fold: no crease column), each column's fold is
   where the front profile drops from the lower pole to the chest wall: the fold is in the
   band the cameras do not see there, between the lower pole's lowest point and the chest
   wall's highest. Those columns span the breast's base; the lowest point is taken below
   the middle of the span measured along the chest wall (the chest curves away from the
   cameras, so across the image the base's lateral half looks shorter), at the middle of
   the unseen band (the estimate off by at most half the band, in the air between the two
   surfaces, not moved onto either; confidence 0.4: an estimate, :attr:`Landmarks.unsure`).
7. **Sternal notch.** On the midline profile more than 100 mm above the nipples, the
   lowest height where the profile is clearly concave at 12 mm scale (mid-point of the
   profile 12 mm above and below, minus the profile; a local maximum at least half the
   deepest: the scan may end above in another bend, the neck's top or the scan's edge) is
   the deepest point of the suprasternal dip; the notch is the dip's lower edge below it,
   where the profile turns from concave to convex: the superior border of the manubrium,
   the point one palpates. The edge is taken from the whole concave lobe around the dip
   (its concavity-weighted centroid less half its length), which on a clean dip is where
   the concavity ends and on a noisy scan is steadier than that zero crossing.

Every point but a hidden one (a hole's nipple, a hidden fold) is finally moved to the
closest point of the mesh. The confidence of each landmark (0 to 1) is a score of how
clearly its feature stood out: the mirror registration's residual for the midline, the
bump, crease or dip size against the size expected on skin for the others; it is not a
probability. Landmarks given by a user (JSON file) have
confidence 1 and source ``"manual"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import MeshQuery, check_mesh
from bctscan.assess._compare import Plane, vertex_normals
from bctscan.assess._holes import small_holes
from bctscan.assess._landmark_estimates import fold_from_overhang, has_rival_bump
from bctscan.assess._landmark_set import CAMERA_FRAME, LANDMARK_NAMES, Landmarks
from bctscan.assess._register import align_icp
from bctscan.errors import InputError


def _frame(up: ArrayLike, anterior: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    u = np.asarray(up, dtype=np.float64).reshape(3)
    a = np.asarray(anterior, dtype=np.float64).reshape(3)
    u = u / np.linalg.norm(u)
    a = a - (a @ u) * u
    if not np.linalg.norm(a) > 1e-6:
        raise InputError("the up and anterior directions must not be parallel")
    a = a / np.linalg.norm(a)
    return np.cross(u, a), u, a


def _voxel_samples(v: np.ndarray, n: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    key = np.floor(v / voxel).astype(np.int64)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    p = np.zeros((len(cnt), 3))
    q = np.zeros((len(cnt), 3))
    for k in range(3):
        p[:, k] = np.bincount(inv, v[:, k], len(cnt)) / cnt
        q[:, k] = np.bincount(inv, n[:, k], len(cnt))
    q /= np.maximum(np.linalg.norm(q, axis=1), 1e-12)[:, None]
    return p, q


def _offset(tree: Any, p: np.ndarray, n: np.ndarray, idx: np.ndarray, radius: float) -> np.ndarray:
    """Normal offset (mm) of the mean of each point's ``radius`` neighbourhood: > 0 concave."""
    out = np.zeros(len(idx))
    nb = tree.query_ball_point(p[idx], radius, workers=-1)
    for i, (j, lst) in enumerate(zip(idx, nb)):
        if len(lst) > 3:
            out[i] = (p[lst].mean(axis=0) - p[j]) @ n[j]
    return out


def _profile(
    y: np.ndarray, z: np.ndarray, lo: float, hi: float, step: float = 2.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    edges = np.arange(lo, hi + step, step)
    b = np.digitize(y, edges) - 1
    ok = (b >= 0) & (b < len(edges) - 1)
    prof = np.full(len(edges) - 1, -np.inf)
    np.maximum.at(prof, b[ok], z[ok])
    centres = 0.5 * (edges[:-1] + edges[1:])
    have = np.isfinite(prof)
    return centres, prof, have


def detect_landmarks(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    up: ArrayLike = CAMERA_FRAME[0],
    anterior: ArrayLike = CAMERA_FRAME[1],
    voxel_mm: float = 2.0,
) -> Landmarks:
    """Propose the torso landmarks and the midline plane from a torso mesh.

    Parameters
    ----------
    vertices : (V, 3) float, mm
        A closed torso or a front scan (breasts, sternum, upper abdomen at least).
    faces : (F, 3) int
        Consistent winding (normals outwards, towards the cameras on a scan).
    up, anterior : (3,) float
        Directions of the patient's up and front in the mesh's frame; default the camera
        frame (:data:`CAMERA_FRAME`); :data:`Y_UP_FRAME` for y-up models facing +z.
    voxel_mm : float
        Resampling grid, mm.

    Returns
    -------
    Landmarks
        See the module docstring for the method and the confidences.

    Raises
    ------
    InputError
        If the mesh does not show a torso's front (too small, no breast on one side).
    """
    from scipy.spatial import cKDTree

    v, f = check_mesh(vertices, faces, "torso mesh")
    ex, ey, ez = _frame(up, anterior)
    vn = vertex_normals(v, f)
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    m = np.stack([ex, ey, ez])
    c0 = np.median(v[used], axis=0)
    b = (v[used] - c0) @ m.T
    nb = vn[used] @ m.T
    if np.ptp(b[:, 1]) < 150.0 or np.ptp(b[:, 0]) < 150.0:
        raise InputError(
            f"the mesh spans {np.ptp(b[:, 0]):.0f} x {np.ptp(b[:, 1]):.0f} mm; a torso "
            "front (both breasts and the sternum) is needed for landmarks"
        )
    p, n = _voxel_samples(b, nb, voxel_mm)
    front = n[:, 2] > 0
    if front.mean() < 0.3 and (n[:, 2] < 0).mean() > 0.6:  # winding inwards: flip
        n = -n
        front = n[:, 2] > 0

    # 3. midline plane by mirror registration
    x0 = float(np.median(p[front, 0]))
    mir = p.copy()
    mir[:, 0] = 2 * x0 - mir[:, 0]
    sub = p[front][:: max(1, int(front.sum()) // 15000)]
    msub = sub.copy()
    msub[:, 0] = 2 * x0 - msub[:, 0]
    icp = align_icp(msub, p[front], None, trim=0.8, reject_mm=30.0, max_iter=60, tol_mm=1e-3)
    S = np.diag([-1.0, 1.0, 1.0])
    L = icp.R @ S
    w, V = np.linalg.eigh(0.5 * (L + L.T))
    nrm = V[:, np.argmin(w)]
    if nrm[0] < 0:
        nrm = -nrm
    mids = 0.5 * (sub + icp.apply(msub))
    plane_b = Plane.make(mids.mean(axis=0), nrm)
    conf = {"midline": float(np.clip(1.2 - icp.rms / 5.0, 0.0, 1.0))}
    # re-express the samples in the midline frame
    ux = plane_b.normal
    uy = np.array([0.0, 1.0, 0.0]) - ux[1] * ux
    uy /= np.linalg.norm(uy)
    uz = np.cross(ux, uy)
    mm = np.stack([ux, uy, uz])
    p = (p - plane_b.point) @ mm.T
    n = n @ mm.T
    front = n[:, 2] > 0
    tree = cKDTree(p)

    # 4. midline profile
    ymin, ymax = float(p[:, 1].min()), float(p[:, 1].max())
    mid = (np.abs(p[:, 0]) < 8.0) & front
    if mid.sum() < 20:
        raise InputError("the mesh has too little surface on the midline for landmarks")
    yc, zmid, have = _profile(p[mid, 1], p[mid, 2], ymin, ymax)
    zmid_f = np.interp(p[:, 1], yc[have], zmid[have])

    pts: dict[str, np.ndarray] = {}
    off_surface: set[str] = set()
    holes = small_holes(v, f, vn)
    holes[:, :3] = ((holes[:, :3] - c0) @ m.T - plane_b.point) @ mm.T
    # 5. nipples
    prom = p[:, 2] - zmid_f
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        cand = np.flatnonzero(
            (sgn * p[:, 0] > 25.0) & (n[:, 2] > 0.3) & (p[:, 1] < ymax - 0.05 * (ymax - ymin))
        )
        if len(cand) < 10:
            raise InputError(
                f"no surface on the patient's {side} of the midline; is the whole torso front"
                " in the mesh?"
            )
        apex = cand[np.argmax(prom[cand])]
        win = np.flatnonzero(np.linalg.norm(p - p[apex], axis=1) < 40.0)
        win = win[n[win, 2] > 0]
        bump = -_offset(tree, p, n, win, 7.0)
        k = int(np.argmax(bump))
        excess = float(bump[k] - np.median(bump))
        near = holes[np.linalg.norm(holes[:, :3] - p[apex], axis=1) < 45.0]
        if len(near):  # a scan lost the dark areola: the nipple is the hole's centre
            best = near[np.argmax(near[:, 3])]
            pts[f"nipple_{side}"] = best[:3]
            off_surface.add(f"nipple_{side}")
            # another hole nearly as large, elsewhere: either could be the areola
            rival = (near[:, 3] > 0.7 * best[3]) & (
                np.linalg.norm(near[:, :3] - best[:3], axis=1) > 10.0
            )
            conf[f"nipple_{side}"] = 0.35 if rival.any() else 0.6
        elif excess > 0.4:
            pts[f"nipple_{side}"] = p[win[k]]
            conf[f"nipple_{side}"] = float(np.clip(0.4 + 0.6 * excess / 1.5, 0.0, 1.0))
            # another bump nearly as clear elsewhere (noise on a blurred or washed-out pair):
            # either could be the nipple
            if has_rival_bump(p[win], bump - np.median(bump), k):
                conf[f"nipple_{side}"] = 0.35
        else:
            pts[f"nipple_{side}"] = p[apex]
            conf[f"nipple_{side}"] = 0.3

    # 6. folds
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        nip = pts[f"nipple_{side}"]
        cand = np.flatnonzero(
            (p[:, 1] < nip[1] + 20.0)
            & (p[:, 1] > nip[1] - 160.0)
            & (np.abs(p[:, 0] - nip[0]) < 70.0)
            & (sgn * p[:, 0] > 10.0)
            & (p[:, 2] > zmid_f - 60.0)
            & (np.linalg.norm(p - nip, axis=1) > 25.0)
        )
        if len(cand) < 10:
            pts[f"imf_{side}"] = nip + [0.0, -60.0, -30.0]
            conf[f"imf_{side}"] = 0.0
            continue
        conc = _offset(tree, p, n, cand, 12.0)
        cols = np.floor((p[cand, 0] - nip[0]) / 5.0).astype(int)
        cx: Any = []
        cy: Any = []
        cw: Any = []
        for cidx in np.unique(cols):
            sel = np.flatnonzero(cols == cidx)
            sel = sel[(p[cand[sel], 1] < nip[1] + 10.0) & (np.abs(p[cand[sel], 0] - nip[0]) < 50.0)]
            if not len(sel):
                continue
            j = sel[np.argmax(conc[sel])]
            if conc[j] > 0.5:
                cx.append(p[cand[j], 0])
                cy.append(p[cand[j], 1])
                cw.append(conc[j])
        cx, cy, cw = np.array(cx), np.array(cy), np.array(cw)
        if len(cx) >= 5:
            a2, a1, _ = np.polyfit(cx, cy, 2, w=np.sqrt(cw))
            xs = -a1 / (2 * a2) if a2 > 0 else cx[np.argmin(cy)]
            xs = float(np.clip(xs, cx.min(), cx.max()))
            sel = np.flatnonzero(np.abs(p[cand, 0] - xs) < 4.0)
            j = sel[np.argmax(conc[sel])]
            pts[f"imf_{side}"] = p[cand[j]]
            conf[f"imf_{side}"] = float(np.clip(conc[j] / 3.0, 0.0, 1.0) * min(1.0, len(cx) / 10.0))
        else:
            found = fold_from_overhang(p, nip, sgn, zmid_f)
            if found is not None:
                pts[f"imf_{side}"] = found
                conf[f"imf_{side}"] = 0.4  # an estimate: below UNSURE_BELOW
                off_surface.add(f"imf_{side}")  # in the unseen band, between two surfaces
            else:
                below = cand[p[cand, 1] < nip[1] - 5.0]
                j = (
                    below[np.argmax(conc[np.isin(cand, below)])]
                    if len(below)
                    else cand[int(np.argmax(conc))]
                )
                pts[f"imf_{side}"] = p[j]
                conf[f"imf_{side}"] = 0.1

    # 7. sternal notch: the dip's deepest point, then down to its lower edge
    ny = max(pts["nipple_left"][1], pts["nipple_right"][1]) + 100.0
    step = yc[1] - yc[0]
    k = int(round(12.0 / step))
    zf = np.interp(yc, yc[have], zmid[have])
    dd = np.full(len(yc), np.nan)
    if len(yc) > 2 * k + 2:
        dd[k:-k] = 0.5 * (zf[: -2 * k] + zf[2 * k :]) - zf[k:-k]
        ylo, yhi = yc[have].min(), yc[have].max()
        dd[(yc - 12.0 < ylo) | (yc + 12.0 > yhi)] = np.nan
        # only where the scan shows the profile at the height and 12 mm above and below it
        # (within 4 mm): across a gap the profile is a straight bridge, and its ends kink
        seen = np.convolve(have.astype(float), np.ones(5), mode="same") > 0
        dd[k:-k][~(seen[: -2 * k] & seen[k:-k] & seen[2 * k :])] = np.nan
        dd = np.convolve(np.nan_to_num(dd, nan=-1e3), np.ones(3) / 3.0, mode="same")
    idx = np.flatnonzero((yc > ny) & (yc < ymax - 15.0) & (dd > -100.0))
    if len(idx):
        # going up the sternum, the first clear dip (at least half the deepest): above the
        # notch the scan may end in another bend (the top of the neck, the edge of the scan)
        j = int(idx[np.argmax(dd[idx])])
        inner = idx[(idx > 0) & (idx < len(dd) - 1)]
        peaks = inner[
            (dd[inner] >= dd[inner - 1]) & (dd[inner] >= dd[inner + 1]) & (dd[inner] >= 0.5 * dd[j])
        ]
        if len(peaks) and dd[j] > 0:
            j = int(peaks[np.argmin(yc[peaks])])
        depth = float(dd[j])
        lo = hi = j  # the dip's concave lobe around its deepest point
        while lo > 0 and dd[lo - 1] > 0 and yc[lo - 1] > ny - 50.0:
            lo -= 1
        while hi < len(dd) - 1 and dd[hi + 1] > 0:
            hi += 1
        # its lower edge from the whole lobe (centroid less half its length), not from where
        # the noisy concavity first crosses zero: the same point on a clean dip, steadier
        w = dd[lo : hi + 1]
        y_n = float((yc[lo : hi + 1] * w).sum() / w.sum()) - 0.5 * float(yc[hi] - yc[lo])
        pts["sternal_notch"] = np.array([0.0, y_n, float(np.interp(y_n, yc, zf))])
        conf["sternal_notch"] = float(np.clip(depth / 1.5, 0.0, 1.0))
    else:
        top = np.flatnonzero(mid)[np.argmax(p[mid, 1])]
        pts["sternal_notch"] = p[top]
        conf["sternal_notch"] = 0.0

    # back to the mesh frame, onto the surface
    names = list(LANDMARK_NAMES)
    back = np.stack([pts[k] for k in names]) @ mm + plane_b.point
    world = back @ m + c0
    q = MeshQuery(v, f, what="torso mesh")
    snapped = q.closest(world).points
    for i, name in enumerate(names):
        if name in off_surface:  # a hole's centre, a hidden fold: no scanned surface there
            snapped[i] = world[i]
    plane = Plane.make(plane_b.point @ m + c0, plane_b.normal @ m)
    return Landmarks(
        {k: snapped[i] for i, k in enumerate(names)},
        conf,
        plane,
        ey,
        ez,
        {k: "auto" for k in names + ["midline"]},
    )


def landmarks_for(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    overrides: dict[str, Any] | None = None,
    up: ArrayLike = CAMERA_FRAME[0],
    anterior: ArrayLike = CAMERA_FRAME[1],
) -> Landmarks:
    """Detected landmarks with ``overrides`` (from :func:`read_landmark_file`) applied.

    When ``overrides`` holds every landmark and the midline, nothing is detected.

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The torso mesh's vertices.
    faces : (F, 3) int
        Its triangles (consistent winding).
    overrides : dict, optional
        Landmark names to (3,) positions (mm), and optionally ``"midline"`` to a Plane.
    up, anterior : (3,) float
        Directions of the patient's up and front in the mesh's frame (see
        :func:`detect_landmarks`).

    Returns
    -------
    Landmarks
        The detected landmarks, the overridden ones marked ``manual``.
    """
    ov = dict(overrides or {})
    if all(k in ov for k in LANDMARK_NAMES) and "midline" in ov:
        ex, ey, ez = _frame(up, anterior)
        plane = ov["midline"]
        if plane.normal @ ex < 0:
            plane = Plane(plane.point, -plane.normal)
        names = list(LANDMARK_NAMES) + ["midline"]
        return Landmarks(
            {k: ov[k] for k in LANDMARK_NAMES},
            {k: 1.0 for k in names},
            plane,
            ey,
            ez,
            {k: "manual" for k in names},
        )
    lm = detect_landmarks(vertices, faces, up=up, anterior=anterior)
    return lm.with_overrides(ov) if ov else lm
