"""A parametric female torso (hips to neck base) as a closed triangle mesh, in mm.

Mannequin frame: origin on the vertical axis at the hip cut, ``y`` up, ``z`` forward (out of
the chest), ``x`` towards the anatomical left. The surface is built on a (column, row) grid
around the vertical axis:

1. a base torso (with a short neck stump above the neck base) whose horizontal sections are
   super-ellipses with half-width and front/back depths interpolated (monotone cubic) through
   control heights (hips, waist, under-bust, chest, shoulders, neck base), with a small
   sternal-notch dip;
2. two breasts added along the outward radial direction as domes
   ``h = P (1 - rho^2)^alpha`` whose exponent is < 1 at the bottom (a crease: the
   inframammary fold) and > 1 at the top (a gradual upper pole);
3. ptosis: each breast point drops by ``ptosis * (h / P)^1.5``; the lower pole then hangs over
   the fold, so the fold casts a shadow and hides the skin just under it;
4. a nipple bump at each apex and an optional lumpectomy dent;
5. optional arms (:mod:`bctscan.sim._arms`): one closed tube each, apart from the torso,
   appended after the torso's vertices and faces.

Rows are denser through the breasts and columns denser at the front, so the mesh (about
0.5 M faces by default) has facets far below the reconstruction's resolution. The tube is
closed with a fan at the hips and at the neck: the mesh is watertight.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from bctscan.sim._config import MannequinParams


@dataclass
class Mannequin:
    """A generated torso.

    Attributes
    ----------
    vertices : (V, 3) float64, mm, mannequin frame
    faces : (F, 3) int32, counter-clockwise seen from outside
    face_roi : (F,) bool
        Breast region: sternal notch down to 4 cm below the lower fold, across both breasts
        (never an arm).
    landmarks : dict of str -> (3,) float64
        ``sternal_notch``, ``nipple_left``, ``nipple_right``, ``imf_left``, ``imf_right``
        (lowest fold point under each breast), mm, mannequin frame.
    params : MannequinParams
    grid_shape : (rows, cols) of the tube part (vertices ``[:rows*cols]``)
    face_part : (F,) int8
        0 torso, 1 left arm, 2 right arm.
    arms : list of Arm
        The arms' joints and clearance (empty without arms).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_roi: np.ndarray
    landmarks: dict
    params: MannequinParams
    grid_shape: tuple[int, int]
    surface: TorsoSurface = field(repr=False)
    face_part: np.ndarray | None = field(repr=False, default=None)
    arms: list = field(default_factory=list)

    @property
    def n_torso_vertices(self) -> int:
        """Vertices ``[:n]`` are the torso's (the grid and the two fan centres).

        Returns
        -------
        int
        """
        return self.grid_shape[0] * self.grid_shape[1] + 2

    def trimesh(self):
        """The mesh as a ``trimesh.Trimesh`` (vertices and faces as they are, mm).

        Returns
        -------
        trimesh.Trimesh
        """
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


class TorsoSurface:
    """The torso surface as a function of (phi, y): evaluate any point of it.

    ``phi`` is the angle around the vertical axis (0 = front, +pi/2 = anatomical left side),
    ``y`` the height of the *base* grid point (before ptosis) in mm.

    Parameters
    ----------
    p : MannequinParams
        The torso's and the breasts' shape.
    """

    def __init__(self, p: MannequinParams) -> None:
        self.p = p
        H = p.height_mm
        s = H / 640.0
        hw, ww, cw, sw = (
            p.hip_half_width_mm,
            p.waist_half_width_mm,
            p.chest_half_width_mm,
            p.shoulder_half_width_mm,
        )
        cd, bd = p.chest_depth_mm, p.back_depth_mm
        # control heights; the last two form a short neck stump above the neck base (H)
        ys = np.array([0, 60, 130, 200, 250, 300, 360, 420, 470, 520, 560, 590, 615, 632, 640]) * s
        ys = np.concatenate([ys, [H + 0.5 * p.neck_mm, H + p.neck_mm]])
        a = [
            hw,
            hw,
            0.5 * (hw + ww) - 8,
            ww,
            0.5 * (ww + cw) + 4,
            cw - 4,
            cw,
            cw + 3,
            0.5 * (cw + sw) + 4,
            sw,
            sw - 2,
            sw - 22,
            0.62 * sw,
            0.45 * sw,
            0.37 * sw,
            0.34 * sw,
            0.33 * sw,
        ]
        f = [
            0.9 * cd,
            0.95 * cd,
            0.93 * cd,
            0.82 * cd,
            0.86 * cd,
            0.95 * cd,
            cd,
            0.97 * cd,
            0.9 * cd,
            0.8 * cd,
            0.7 * cd,
            0.6 * cd,
            0.54 * cd,
            0.5 * cd,
            0.48 * cd,
            0.46 * cd,
            0.45 * cd,
        ]
        b = [
            1.14 * bd,
            1.1 * bd,
            0.93 * bd,
            0.78 * bd,
            0.86 * bd,
            0.95 * bd,
            bd,
            bd,
            0.96 * bd,
            0.88 * bd,
            0.77 * bd,
            0.66 * bd,
            0.58 * bd,
            0.52 * bd,
            0.5 * bd,
            0.5 * bd,
            0.5 * bd,
        ]
        n = [2.5, 2.5, 2.4, 2.3, 2.4, 2.5, 2.5, 2.5, 2.6, 2.6, 2.5, 2.4, 2.2, 2.05, 2.0, 2.0, 2.0]
        self.top = H + p.neck_mm
        self._a = PchipInterpolator(ys, a)
        self._f = PchipInterpolator(ys, f)
        self._b = PchipInterpolator(ys, b)
        self._n = PchipInterpolator(ys, n)
        self.notch_y = H - 85.0 * s
        # breast apex angles: x = r(phi) sin(phi) = +-spacing/2 at the apex height
        self.breasts = {}
        for side, sign, bp in (("left", 1.0, p.left), ("right", -1.0, p.right)):
            yb = p.nipple_height_mm + bp.offset_mm[1]
            xb = 0.5 * p.nipple_spacing_mm + bp.offset_mm[0]
            phis = np.linspace(0.0, 1.4, 2801)
            rr = self.base_radius(phis, np.full_like(phis, yb))
            phib = float(np.interp(xb, rr * np.sin(phis), phis))
            rb = float(self.base_radius(np.array([phib]), np.array([yb]))[0])
            self.breasts[side] = (sign * phib, yb, rb, sign, bp)

    # -- base torso -------------------------------------------------------------------------
    def base_radius(self, phi: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance from the vertical axis of the base torso, mm.

        Parameters
        ----------
        phi : (...) float64
            Angle around the vertical axis, rad (0 = front).
        y : (...) float64
            Height, mm (clipped to the torso).

        Returns
        -------
        (...) float64
            Radius, mm.
        """
        y = np.clip(y, 0.0, self.top)
        a, fr, bk, n = self._a(y), self._f(y), self._b(y), self._n(y)
        c, s = np.cos(phi), np.sin(phi)
        depth = np.where(c >= 0, fr, bk)
        r = (np.abs(s / a) ** n + np.abs(c / depth) ** n) ** (-1.0 / n)
        # sternal notch: a shallow dip at the front centre, just above the notch height
        d = ((phi * r) / 18.0) ** 2 + ((y - self.notch_y - 8.0) / 14.0) ** 2
        return r - 5.0 * np.exp(-d) * (c > 0)

    # -- breasts ----------------------------------------------------------------------------
    def breast_fields(self, phi: np.ndarray, y: np.ndarray):
        """Per point: dome height h, ptosis drop, nipple height, defect depth, local coords.

        Parameters
        ----------
        phi : (...) float64
            Angle around the vertical axis, rad (0 = front).
        y : (...) float64
            Height of the base grid point, mm.

        Returns
        -------
        dict with ``h`` (outward mm), ``drop`` (downward mm), ``roi`` (bool), and per side
        the local (u, v) coordinates (mm from the apex, u lateral-positive).
        """
        h_tot = np.zeros_like(phi)
        drop = np.zeros_like(phi)
        extra = np.zeros_like(phi)
        out = {}
        for side, (phib, yb, rb, sign, bp) in self.breasts.items():
            u = (phi - phib) * rb * sign  # lateral-positive
            v = y - yb
            ru = np.where(u > 0, 1.08 * bp.radius_mm, 0.92 * bp.radius_mm)
            rv = np.where(v > 0, bp.upper_mm, bp.lower_mm)
            rho2 = (u / ru) ** 2 + (v / rv) ** 2
            rho = np.sqrt(rho2)
            t = np.divide(v / rv, rho, out=np.zeros_like(rho), where=rho > 1e-9)
            a_mid, a_up = 1.3, 2.2
            alpha = np.where(t > 0, a_mid + (a_up - a_mid) * t, a_mid + (a_mid - bp.fold_alpha) * t)
            inside = rho2 < 1.0
            base = np.clip(1.0 - rho2, 0.0, 1.0)
            h = np.where(inside, bp.projection_mm * base**alpha, 0.0)
            h_tot += h
            if bp.projection_mm > 0:
                drop += bp.ptosis_mm * (h / bp.projection_mm) ** 1.5
            d2 = u * u + v * v
            extra += self.p.nipple_mm * np.exp(-((d2 / 25.0) ** 2))
            out[side] = (u, v)
        dfc = self.p.defect
        if dfc is not None and dfc.depth_mm > 0:
            u, v = out[dfc.side]
            d2 = (u - dfc.position_mm[0]) ** 2 + (v - dfc.position_mm[1]) ** 2
            q = np.clip(1.0 - d2 / dfc.radius_mm**2, 0.0, 1.0)
            extra -= dfc.depth_mm * q * q
        return {"h": h_tot, "drop": drop, "extra": extra, "local": out}

    def points(self, phi: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Surface points, mm, mannequin frame, for grid coordinates (phi, y).

        Parameters
        ----------
        phi : (...) array_like
            Angle around the vertical axis, rad (0 = front).
        y : (...) array_like
            Height of the base grid point, mm.

        Returns
        -------
        (..., 3) float64
            Points, mm, mannequin frame.
        """
        phi = np.asarray(phi, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        r = self.base_radius(phi, y)
        fb = self.breast_fields(phi, y)
        x, z = r * np.sin(phi), r * np.cos(phi)
        # breasts grow along the base surface's horizontal normal, turned 35 % towards the front
        eps = 1e-4
        r2 = self.base_radius(phi + eps, y)
        tx = (r2 * np.sin(phi + eps) - x) / eps
        tz = (r2 * np.cos(phi + eps) - z) / eps
        nx, nz = -tz, tx
        nn = np.hypot(nx, nz)
        nx, nz = nx / nn, nz / nn
        nx, nz = 0.65 * nx, 0.65 * nz + 0.35 * np.sign(nz) * (nz > 0)
        nn = np.hypot(nx, nz)
        nx, nz = nx / nn, nz / nn
        h = fb["h"] + fb["extra"]
        return np.stack([x + h * nx, y - fb["drop"], z + h * nz], axis=-1)

    def imf_point(self, side: str) -> tuple[float, float]:
        """(phi, y) grid coordinates of the lowest point of the fold under one breast.

        Parameters
        ----------
        side : str
            ``"left"`` or ``"right"``.

        Returns
        -------
        phi : float
            Angle around the vertical axis, rad.
        y : float
            Height, mm.
        """
        phib, yb, rb, sign, bp = self.breasts[side]
        return phib, yb - bp.lower_mm


def _density_grid(
    n: int, lo: float, hi: float, dense: list[tuple[float, float, float]]
) -> np.ndarray:
    """``n`` samples on [lo, hi] with extra density ``k`` over each band ``(a, b, k)``."""
    x = np.linspace(lo, hi, 20001)
    w = np.ones_like(x)
    for a, b, k in dense:
        edge = 0.04 * (hi - lo)
        w += (k - 1.0) / ((1 + np.exp(-(x - a) / edge * 4)) * (1 + np.exp((x - b) / edge * 4)))
    c = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(x))])
    return np.interp(np.linspace(0.0, c[-1], n), c, x)


def make_mannequin(params: MannequinParams | None = None) -> Mannequin:
    """Generate the torso mesh.

    Parameters
    ----------
    params : MannequinParams, optional

    Returns
    -------
    Mannequin
        Closed (watertight) mesh in mm, mannequin frame, with ROI faces and landmarks.

    Examples
    --------
    >>> m = make_mannequin(MannequinParams(n_around=128, n_rows=96))
    >>> m.trimesh().is_watertight
    True
    """
    p = params or MannequinParams()
    surf = TorsoSurface(p)
    yb = p.nipple_height_mm
    lower = max(p.left.lower_mm, p.right.lower_mm) + max(p.left.ptosis_mm, p.right.ptosis_mm)
    ys = _density_grid(p.n_rows, 0.0, surf.top, [(yb - lower - 45.0, yb + 60.0, 2.6)])
    phis = _density_grid(p.n_around + 1, -np.pi, np.pi, [(-1.25, 1.25, 2.4)])[:-1]
    PHI, Y = np.meshgrid(phis, ys)  # (rows, cols)
    pts = surf.points(PHI.ravel(), Y.ravel())
    rows, cols = PHI.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a = idx[:-1, :]
    b = np.roll(idx, -1, axis=1)[:-1, :]
    c = idx[1:, :]
    d = np.roll(idx, -1, axis=1)[1:, :]
    # outward orientation: phi increases towards +x (anatomical left), y up
    tri1 = np.stack([a, c, b], axis=-1).reshape(-1, 3)
    tri2 = np.stack([b, c, d], axis=-1).reshape(-1, 3)
    bottom_c = rows * cols
    top_c = bottom_c + 1
    ring0 = idx[0]
    ringN = idx[-1]
    bottom = np.stack([np.full(cols, bottom_c), ring0, np.roll(ring0, -1)], axis=-1)
    top = np.stack([np.full(cols, top_c), np.roll(ringN, -1), ringN], axis=-1)
    verts = np.vstack([pts, [pts[ring0].mean(axis=0)], [pts[ringN].mean(axis=0)]])
    faces = np.vstack([tri1, tri2, bottom, top]).astype(np.int32)
    # orientation check (signed volume must be positive)
    v0, v1, v2 = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    if np.einsum("ij,ij->i", v0, np.cross(v1, v2)).sum() < 0:
        faces = faces[:, ::-1].copy()

    # breast ROI on the base grid: notch down to 4 cm below the lowest fold, across both breasts
    roi_v = np.zeros(len(verts), dtype=bool)
    imf_y = min(surf.imf_point("left")[1], surf.imf_point("right")[1])
    x_extent = 0.0
    for phib, _ybs, rb, _sign, bp in surf.breasts.values():
        x_extent = max(x_extent, abs(np.sin(phib)) * rb + 1.08 * bp.radius_mm + 15.0)
    base_x = np.sin(PHI.ravel()) * surf.base_radius(PHI.ravel(), Y.ravel())
    roi_v[: rows * cols] = (
        (Y.ravel() <= surf.notch_y)
        & (Y.ravel() >= imf_y - 40.0)
        & (np.abs(base_x) <= x_extent)
        & (np.cos(PHI.ravel()) > 0.0)
    )
    face_roi = np.asarray(roi_v[faces].all(axis=1))

    lm = {"sternal_notch": surf.points(np.array([0.0]), np.array([surf.notch_y]))[0]}
    for side in ("left", "right"):
        phib, ybs = surf.breasts[side][0], surf.breasts[side][1]
        lm[f"nipple_{side}"] = surf.points(np.array([phib]), np.array([ybs]))[0]
        ph, yy = surf.imf_point(side)
        lm[f"imf_{side}"] = surf.points(np.array([ph]), np.array([yy]))[0]
    face_part = np.zeros(len(faces), dtype=np.int8)
    arms = []
    if p.arms is not None:
        from bctscan.sim._arms import make_arms

        arms = make_arms(p.arms, surf)
        parts_v, parts_f = [verts], [faces]
        n = len(verts)
        for arm in arms:
            parts_v.append(arm.vertices)
            parts_f.append(arm.faces + n)
            n += len(arm.vertices)
        face_part = np.concatenate(
            [face_part]
            + [np.full(len(a.faces), 1 if a.side == "left" else 2, np.int8) for a in arms]
        )
        face_roi = np.concatenate([face_roi, np.zeros(len(face_part) - len(faces), dtype=bool)])
        verts = np.vstack(parts_v)
        faces = np.vstack(parts_f).astype(np.int32)
    return Mannequin(verts, faces, face_roi, lm, p, (rows, cols), surf, face_part, arms)
