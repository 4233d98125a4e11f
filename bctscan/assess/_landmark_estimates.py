"""Landmarks a front scan leaves unclear: a fold hidden under the breast, a rival nipple bump.

Helpers of :func:`bctscan.assess.detect_landmarks`, in its body frame (x: the patient's left,
y: up, z: anterior; mm) on its 2 mm voxel samples.
"""

from __future__ import annotations

import numpy as np


def fold_from_overhang(
    p: np.ndarray, nip: np.ndarray, sgn: float, zmid: np.ndarray
) -> np.ndarray | None:
    """The fold's lowest point where the crease itself is hidden (a scan from the front).

    Per 5 mm column within 85 mm of the nipple sideways, the front profile (most anterior
    sample per 2 mm of height) drops by more than 10 mm from the breast's lower pole to the
    chest wall. The fold in that column is out of sight, in the band between the lower
    pole's lowest sample and the chest wall's highest (the chest wall above it is under the
    breast, and the pole's underside faces away); the middle of the band is the estimate
    whose error is at most half the band. The columns showing the drop span the breast's
    base from its medial to its lateral end; the fold's lowest point is taken below the
    middle of that span measured along the chest wall (a quadratic through the chest-wall
    depths of the columns; across the image the lateral half, turning away from the
    cameras, looks shorter), at the median band middle and chest-wall depth of the columns
    within 12 mm of it. (The lowest point of the chest-wall tops themselves is no guide:
    they are flat across the base, and where each ends depends on the viewing angle.)

    Parameters
    ----------
    p : (N, 3) float ndarray, mm
        The voxel samples, body frame.
    nip : (3,) float ndarray, mm
        The breast's nipple.
    sgn : float
        +1 for the patient's left breast, -1 for the right.
    zmid : (N,) float ndarray, mm
        The midline profile's anterior coordinate at each sample's height.

    Returns
    -------
    (3,) float ndarray or None
        The fold's lowest point (body frame, mm, off the surface); None when fewer than 5
        columns show the drop.
    """
    sel = (
        (p[:, 1] < nip[1])
        & (p[:, 1] > nip[1] - 160.0)
        & (np.abs(p[:, 0] - nip[0]) < 85.0)
        & (sgn * p[:, 0] > 10.0)
        & (p[:, 2] > zmid - 60.0)
    )
    q = p[sel]
    if len(q) < 20:
        return None
    cols = np.floor((q[:, 0] - nip[0]) / 5.0).astype(int)
    found: list[tuple[float, float, float]] = []  # per column: x, middle of the unseen band, z
    for c in np.unique(cols):
        qc = q[cols == c]
        qc = qc[np.argsort(-qc[:, 1])]  # from the nipple downwards
        ybin = np.floor(qc[:, 1] / 2.0).astype(int)
        ub = np.unique(-ybin)
        tops = np.array([qc[ybin == -u][:, 2].max() for u in ub])
        ys = -ub * 2.0 + 1.0
        for i in range(1, len(tops)):
            if tops[i - 1] - tops[i] > 10.0 and ys[i - 1] - ys[i] < 30.0:
                wall = qc[ybin == -ub[i]]
                pole_bottom = float(qc[ybin == -ub[i - 1]][:, 1].min())
                wall_top = float(qc[ybin <= -ub[i]][:, 1].max())
                found.append(
                    (
                        float(wall[np.argmax(wall[:, 2]), 0]),
                        0.5 * (pole_bottom + wall_top),
                        float(wall[:, 2].max()),
                    )
                )
                break
    if len(found) < 5:
        return None
    f = np.array(found)
    f = f[np.argsort(f[:, 0])]
    # the middle of the base along the chest wall, not across the image: the chest curves
    # away from the cameras, so the lateral half of the base is shorter in x than in length
    depth = np.polyfit(f[:, 0], f[:, 2], 2)
    xx = np.linspace(f[0, 0], f[-1, 0], 200)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xx), np.diff(np.polyval(depth, xx))))])
    xs = float(np.interp(0.5 * arc[-1], arc, xx))
    near = f[np.abs(f[:, 0] - xs) < 12.0]
    if not len(near):
        near = f[[int(np.argmin(np.abs(f[:, 0] - xs)))]]
    return np.array([xs, float(np.median(near[:, 1])), float(np.median(near[:, 2]))])


def has_rival_bump(q: np.ndarray, excess: np.ndarray, best: int) -> bool:
    """Whether another peak stands out nearly as much as the nipple's bump at ``best``.

    A rival lies more than 10 mm away, stands out at least 0.7 times as much, and is a peak
    of its own: on the way to the best bump (the samples within 3 mm of the line between
    them, seen from the front) the bump drops below half the rival's, or the scan has a gap.
    The shoulder of one broad bump, on a coarse mesh, is no rival.

    Parameters
    ----------
    q : (N, 3) float ndarray, mm
        The samples around the breast's apex, body frame (z anterior).
    excess : (N,) float ndarray, mm
        How far each sample's bump stands out (the nipple-scale convexity less its median).
    best : int
        Index of the nipple's bump in ``q``.

    Returns
    -------
    bool
        True when a rival stands out nearly as much: either could be the nipple.
    """
    xy = q[:, :2]
    d = np.linalg.norm(q - q[best], axis=1)
    for r in np.flatnonzero((d > 10.0) & (excess >= 0.7 * excess[best])):
        seg = xy[r] - xy[best]
        t = np.clip((xy - xy[best]) @ seg / float(seg @ seg), 0.0, 1.0)
        off = np.linalg.norm(xy - xy[best] - t[:, None] * seg, axis=1)
        on = (off < 3.0) & (t > 0.1) & (t < 0.9)
        if not on.any() or excess[on].min() < 0.5 * excess[r]:
            return True
    return False
