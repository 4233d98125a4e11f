"""The ground truth of a virtual capture: the true surface each left-camera pixel sees."""

from __future__ import annotations

import numpy as np

from bctscan.sim._render import SHADOW_EPS_MM, World
from bctscan.sim._truth import GroundTruth


def ground_truth(world: World):
    """The :class:`~bctscan.sim.GroundTruth` of a world (left camera frame, mm).

    Parameters
    ----------
    world : World
        The rendered scene.

    Returns
    -------
    GroundTruth
    """
    rig = world.rig
    L, Rc = rig.left, rig.right
    hits = world.trace(L)
    P, N, Ng = hits.P, hits.N, hits.Ng
    if hits.lit is None:
        nh = len(P)
        _, lit, _ = world.projector_light(P, N, Ng, "off", np.zeros(nh), np.zeros(nh))
    else:
        lit = hits.lit
    col, row, z = Rc.project(P)
    inside = (
        (z > 0) & (col >= -0.5) & (col <= Rc.width - 0.5) & (row >= -0.5) & (row <= Rc.height - 0.5)
    )
    toR = Rc.C - P
    dist = np.linalg.norm(toR, axis=1)
    toR /= dist[:, None]
    facing = (np.einsum("ij,ij->i", Ng, toR) > 0) & (np.einsum("ij,ij->i", N, toR) > 0)
    toL = L.C - P
    facing &= np.einsum("ij,ij->i", Ng, toL) > 0
    cand = np.flatnonzero(lit & inside & facing)
    seen = np.zeros(len(P), dtype=bool)
    if len(cand):
        o = P[cand] + Ng[cand] * SHADOW_EPS_MM + toR[cand] * SHADOW_EPS_MM
        seen[cand] = ~world.occluded(o, toR[cand])
    H, W = L.height, L.width
    visible = np.zeros(H * W, dtype=bool)
    visible[hits.index] = seen
    points = np.full((H * W, 3), np.nan, dtype=np.float32)
    points[hits.index] = L.to_camera(P).astype(np.float32)
    R, T = rig.stereo_extrinsics()
    if rig.side is not None:
        sR, sT = rig.relative(rig.side)
        sK, sD = rig.side.K, rig.side.D
    else:
        sR, sT, sK, sD = np.eye(3), np.zeros(3), np.eye(3), np.zeros(5)
    lms = {}
    if world.mannequin is not None:
        for k, v in world.mannequin.landmarks.items():
            lms[k] = L.to_camera(v @ world.R_mw.T + world.t_mw)
    return GroundTruth(
        vertices=L.to_camera(world.V),
        faces=world.F.astype(np.int32),
        face_roi=np.asarray(world.face_roi, bool),
        face_part=np.asarray(world.face_part, np.int8),
        visible=visible.reshape(H, W),
        points=points.reshape(H, W, 3),
        K1=L.K.copy(),
        D1=L.D.copy(),
        K2=Rc.K.copy(),
        D2=Rc.D.copy(),
        R=R,
        T=T,
        side_K=sK.copy(),
        side_R=sR,
        side_T=sT,
        side_D=np.asarray(sD, float).copy(),
        landmarks=lms,
    )
