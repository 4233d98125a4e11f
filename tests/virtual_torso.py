"""The virtual rig's true torso in the left camera frame, without rendering (fast).

Same placement as :class:`bctscan.sim.World`: the mannequin turned by the scene's yaw, shifted
by its offset, in front of the rig; then the left camera's frame (mm).
"""

from __future__ import annotations

import numpy as np

from bctscan.sim import build_rig, make_mannequin, scaled_profile


def camera_torso(cfg, *, n_around: int | None = None, n_rows: int | None = None):
    """A scene's torso in the left camera frame, mm.

    Returns ``(vertices (V, 3), faces (F, 3), landmarks dict, mannequin)``.
    """
    mp = cfg.mannequin
    upd = {k: v for k, v in (("n_around", n_around), ("n_rows", n_rows)) if v is not None}
    if upd:
        mp = mp.model_copy(update=upd)
    m = make_mannequin(mp)
    profile = scaled_profile(cfg.rig, 0.25)
    g = profile.geometry
    yaw = np.radians(cfg.pose_yaw_deg)
    Ry = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    R_mw = np.diag([1.0, -1.0, -1.0]) @ Ry
    t_mw = np.array([0.0, cfg.aim_height_mm, g.standoff_mm + mp.chest_depth_mm + 20.0])
    t_mw = t_mw + np.asarray(cfg.pose_offset_mm, dtype=np.float64)
    centre = t_mw.copy()
    centre[1] = t_mw[1] - mp.nipple_height_mm
    L = build_rig(profile, subject_centre=centre).left
    verts = L.to_camera(m.vertices @ R_mw.T + t_mw)
    lms = {k: L.to_camera(v @ R_mw.T + t_mw) for k, v in m.landmarks.items()}
    return verts, np.asarray(m.faces), lms, m
