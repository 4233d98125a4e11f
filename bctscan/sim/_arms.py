"""Arms beside the mannequin's torso: tapered tubes along a jointed centre line, in mm.

Mannequin frame (see :mod:`bctscan.sim._mannequin`): ``y`` up, ``z`` forward, ``x`` towards
the anatomical left. An arm's centre line runs shoulder joint -> elbow -> wrist -> finger-tip
cap; every bend is rounded by a circular arc a little wider than the tube (so the tube never
folds into itself), and the radius tapers linearly between the joints. The tube is swept
with rotation-minimising frames and closed by a hemisphere at each end: one watertight
surface per arm, apart from the torso.

Placement is by clearance: the torso surface is sampled densely, and the arm is moved
sideways until its closest approach to the torso (centre-line distance less the local
radius) is the wanted gap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from bctscan.errors import InputError
from bctscan.sim._config import ArmParams

#: Closest approach of a hand resting on the hip to the torso, mm.
HAND_REST_GAP_MM = 2.0
#: Shoulder joint height, fraction of the torso height (hips to neck base).
SHOULDER_HEIGHT = 0.86
#: Wrist height of a hand on the hip, fraction of the torso height.
HIP_WRIST_HEIGHT = 0.22
#: Spacing of the tube's rings (and of the cap rings), mm.
STEP_MM = 2.0
#: Torso sampling pitch for the clearance, mm.
_SAMPLE_MM = 1.5


@dataclass
class Arm:
    """One generated arm.

    Attributes
    ----------
    side : str
        ``"left"`` (+x) or ``"right"``.
    joints : (4, 3) float64, mm, mannequin frame
        Shoulder joint, elbow, wrist, centre of the finger-tip cap.
    clearance_mm : float
        Closest approach of the arm's surface to the torso, mm.
    vertices : (V, 3) float64, mm
    faces : (F, 3) int32, counter-clockwise seen from outside
    """

    side: str
    joints: np.ndarray
    clearance_mm: float
    vertices: np.ndarray
    faces: np.ndarray


class _Torso:
    """Dense samples of the torso surface for clearance queries."""

    def __init__(self, surf) -> None:
        p = surf.p
        ys = np.arange(0.0, surf.top, _SAMPLE_MM)
        r_max = 1.3 * max(p.hip_half_width_mm, p.shoulder_half_width_mm, p.chest_half_width_mm)
        phis = np.linspace(-np.pi, np.pi, int(2 * np.pi * r_max / _SAMPLE_MM), endpoint=False)
        PHI, Y = np.meshgrid(phis, ys)
        self.points = surf.points(PHI.ravel(), Y.ravel())
        self.tree = cKDTree(self.points)
        self.surf = surf

    def half_width(self, y: float) -> float:
        return float(self.surf.base_radius(np.array([np.pi / 2]), np.array([y]))[0])

    def clearance(self, pts: np.ndarray, radii: np.ndarray) -> float:
        d, _ = self.tree.query(pts, k=1)
        return float(np.min(d - radii))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def centre_line(joints: np.ndarray, radii: np.ndarray, step: float = STEP_MM):
    """Sample the rounded centre line of a jointed tube.

    Parameters
    ----------
    joints : (K, 3) float64, mm
        Polyline corners, first and last are the tube's end centres.
    radii : (K,) float64, mm
        Tube radius at each joint (the radius at a rounded joint is reached at its arc's
        middle).
    step : float
        Sample spacing along the line, mm.

    Returns
    -------
    pts : (N, 3) float64, mm
    rad : (N,) float64, mm
    """
    K = len(joints)
    d = [_unit(joints[i + 1] - joints[i]) for i in range(K - 1)]
    seg = [float(np.linalg.norm(joints[i + 1] - joints[i])) for i in range(K - 1)]
    # corner arcs: start point, end point, centre, normal, bend angle, radius
    arcs = {}
    for i in range(1, K - 1):
        beta = float(np.arccos(np.clip(np.dot(d[i - 1], d[i]), -1.0, 1.0)))
        if beta < 1e-4:
            continue
        R = radii[i] + 5.0
        L = min(R * np.tan(beta / 2.0), 0.45 * seg[i - 1], 0.45 * seg[i])
        R = L / np.tan(beta / 2.0)
        n = _unit(d[i] - np.dot(d[i - 1], d[i]) * d[i - 1])
        p1 = joints[i] - d[i - 1] * L
        arcs[i] = (p1, joints[i] + d[i] * L, p1 + R * n, n, beta, R, L)
    pts, knots = [], []

    def line(a, b):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        return a + (b - a) * (np.arange(n)[:, None] / n)

    start = joints[0]
    for i in range(1, K):
        end = arcs[i][0] if i in arcs else joints[i]
        if i == 1:
            knots.append(0)
        pts.extend(line(start, end))
        if i in arcs:
            p1, p2, c, n, beta, R, _ = arcs[i]
            m = max(2, int(np.ceil(beta * R / step)), int(np.ceil(np.degrees(beta) / 3.0)))
            th = np.linspace(0.0, beta, m, endpoint=False)
            arc = c - R * np.cos(th)[:, None] * n + R * np.sin(th)[:, None] * d[i - 1]
            knots.append(len(pts) + m // 2)
            pts.extend(arc)
            start = p2
        else:
            knots.append(len(pts))
            start = joints[i]
    pts.append(joints[-1])
    knots[-1] = len(pts) - 1
    path = np.asarray(pts)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    rad = np.interp(s, s[knots], radii)
    return path, rad


def tube_mesh(pts: np.ndarray, rad: np.ndarray, n_around: int, step: float = STEP_MM):
    """A closed tube along a sampled centre line, hemispheres at both ends.

    Parameters
    ----------
    pts : (N, 3) float64, mm
        The sampled centre line (:func:`centre_line`).
    rad : (N,) float64, mm
        The tube's radius at each sample.
    n_around : int
        Vertices per ring.
    step : float
        Spacing of the end caps' rings, mm.

    Returns
    -------
    vertices : (V, 3) float64
        The tube's vertices, mm.
    faces : (F, 3) int32
        Triangles, outward, counter-clockwise.
    """
    t = np.gradient(pts, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    # rotation-minimising frames by double reflection (Wang et al. 2008)
    N = np.empty_like(pts)
    a = np.array([1.0, 0.0, 0.0]) if abs(t[0, 0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    N[0] = _unit(a - np.dot(a, t[0]) * t[0])
    for i in range(len(pts) - 1):
        v1 = pts[i + 1] - pts[i]
        c1 = v1 @ v1
        rl = N[i] - (2.0 / c1) * (v1 @ N[i]) * v1
        tl = t[i] - (2.0 / c1) * (v1 @ t[i]) * v1
        v2 = t[i + 1] - tl
        c2 = v2 @ v2
        N[i + 1] = rl - (2.0 / c2) * (v2 @ rl) * v2 if c2 > 1e-18 else rl
    B = np.cross(t, N)
    th = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    cos, sin = np.cos(th), np.sin(th)

    frames = []
    for end, sign in ((0, -1.0), (-1, 1.0)):
        m = max(2, int(np.ceil(0.5 * np.pi * rad[end] / step)))
        # equator (the tube's ring) and pole excluded
        al = np.linspace(0.0, 0.5 * np.pi, m + 1)[1:-1]
        c = pts[end] + sign * t[end] * (rad[end] * np.sin(al))[:, None]
        r = rad[end] * np.cos(al)
        frames.append((c, r, N[end], B[end]))
    # rings in order: start cap (pole side first), tube, end cap (equator side first)
    c0, r0, n0, b0 = frames[0]
    c1, r1, n1, b1 = frames[1]
    ring_c = np.concatenate([c0[::-1], pts, c1])
    ring_r = np.concatenate([r0[::-1], rad, r1])
    ring_n = np.concatenate([np.repeat(n0[None], len(c0), 0), N, np.repeat(n1[None], len(c1), 0)])
    ring_b = np.concatenate([np.repeat(b0[None], len(c0), 0), B, np.repeat(b1[None], len(c1), 0)])
    rings = ring_c[:, None, :] + ring_r[:, None, None] * (
        cos[None, :, None] * ring_n[:, None, :] + sin[None, :, None] * ring_b[:, None, :]
    )
    nr = len(ring_c)
    poles = np.stack([pts[0] - t[0] * rad[0], pts[-1] + t[-1] * rad[-1]])
    V = np.vstack([rings.reshape(-1, 3), poles])
    idx = np.arange(nr * n_around).reshape(nr, n_around)
    a_, b_ = idx[:-1], np.roll(idx, -1, axis=1)[:-1]
    c_, d_ = idx[1:], np.roll(idx, -1, axis=1)[1:]
    quads = np.concatenate(
        [np.stack([a_, b_, c_], -1).reshape(-1, 3), np.stack([b_, d_, c_], -1).reshape(-1, 3)]
    )
    p0, p1 = nr * n_around, nr * n_around + 1
    fan0 = np.stack([np.full(n_around, p0), np.roll(idx[0], -1), idx[0]], -1)
    fan1 = np.stack([np.full(n_around, p1), idx[-1], np.roll(idx[-1], -1)], -1)
    F = np.vstack([quads, fan0, fan1]).astype(np.int32)
    v0, v1, v2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    if np.einsum("ij,ij->i", v0 - V.mean(0), np.cross(v1 - v0, v2 - v0)).sum() < 0:
        F = F[:, ::-1].copy()
    return V, F


def _radii(p: ArmParams) -> np.ndarray:
    return np.array(
        [p.shoulder_radius_mm, p.elbow_radius_mm, p.wrist_radius_mm, 0.62 * p.wrist_radius_mm]
    )


def _hanging(p: ArmParams, sign: float, shoulder: np.ndarray) -> np.ndarray:
    ab, fl = np.radians(p.abduction_deg), np.radians(p.flexion_deg)
    d = _unit(np.array([sign * np.tan(ab), -1.0, np.tan(fl)]))
    fwd = _unit(np.array([0.0, 0.0, 1.0]) - d[2] * d)  # forward, square to the upper arm
    eps = np.radians(p.elbow_flexion_deg)
    fore = d * np.cos(eps) + fwd * np.sin(eps)
    E = shoulder + p.upper_arm_mm * d
    W = E + p.forearm_mm * fore
    return np.stack([shoulder, E, W, W + p.hand_mm * fore])


#: Direction of a hand resting on the hip: forward, a little down.
_HIP_HAND = _unit(np.array([0.0, -0.3, 1.0]))


def _on_hip(p: ArmParams, sign: float, shoulder: np.ndarray, wrist: np.ndarray) -> np.ndarray:
    """Joints of an arm whose wrist is at ``wrist``, hand forward along the hip, elbow out."""
    hand = _HIP_HAND
    a, b = p.upper_arm_mm, p.forearm_mm
    sw = wrist - shoulder
    dist = float(np.linalg.norm(sw))
    if not (abs(a - b) < dist < a + b):
        raise InputError(
            f"arms.hand_on_hip: the hand cannot reach the hip ({dist:.0f} mm from the shoulder, "
            f"arm {a:.0f} + {b:.0f} mm); lengthen arms.upper_arm_mm or arms.forearm_mm"
        )
    u = sw / dist
    x = (a * a - b * b + dist * dist) / (2.0 * dist)
    h = np.sqrt(max(a * a - x * x, 0.0))
    out = np.array([sign, 0.0, -0.2])  # elbow out to the side, a little back
    n = _unit(out - np.dot(out, u) * u)
    E = shoulder + x * u + h * n
    return np.stack([shoulder, E, wrist, wrist + p.hand_mm * hand])


def _place(build, torso: _Torso, radii: np.ndarray, x0: float, gap: float, what: str):
    """Move ``build(x)`` sideways (x = lateral distance, mm) until its clearance is ``gap``."""
    x = x0
    for _ in range(30):
        joints = build(x)
        pts, rad = centre_line(joints, radii)
        c = torso.clearance(pts, rad)
        if abs(c - gap) < 0.02:
            break
        x += gap - c
    else:
        raise InputError(
            f"could not place the {what} {gap:.1f} mm from the torso; check the arms settings"
        )
    return joints, c


def make_arms(p: ArmParams, surf) -> list[Arm]:
    """Both arms of a torso.

    Parameters
    ----------
    p : ArmParams
    surf : TorsoSurface

    Returns
    -------
    list of Arm
        Left (+x) then right.
    """
    torso = _Torso(surf)
    H = surf.p.height_mm
    radii = _radii(p)
    arms = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        ys = SHOULDER_HEIGHT * H
        x0 = torso.half_width(ys) + p.shoulder_radius_mm + p.gap_mm
        joints, c = _place(
            lambda x, sign=sign, ys=ys: _hanging(p, sign, np.array([sign * x, ys, 0.0])),
            torso,
            radii,
            x0,
            p.gap_mm,
            f"{side} arm",
        )
        if p.hand_on_hip == side:
            S = joints[0]
            yw = HIP_WRIST_HEIGHT * H
            zw = -0.5 * p.hand_mm * _HIP_HAND[2]  # the hand's middle beside the hip's widest point
            xw0 = torso.half_width(yw) + p.wrist_radius_mm + HAND_REST_GAP_MM
            joints, c = _place(
                lambda x, sign=sign, S=S, yw=yw, zw=zw: _on_hip(
                    p, sign, S, np.array([sign * x, yw, zw])
                ),
                torso,
                radii,
                xw0,
                HAND_REST_GAP_MM,
                f"{side} hand on the hip",
            )
        pts, rad = centre_line(joints, radii)
        V, F = tube_mesh(pts, rad, p.n_around)
        arms.append(Arm(side, joints, c, V, F))
    return arms
