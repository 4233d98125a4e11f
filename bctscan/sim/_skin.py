"""Skin albedo on the mannequin: tone, variation, areolae, birthmarks, a scar, tattoo dots.

Tone, low-frequency variation, areolae, birthmarks, a scar, radiotherapy tattoo dots.
Everything is a function of the 3-D surface point (mannequin frame), so both cameras see the
same skin at the same place.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from bctscan.sim._config import SkinParams
from bctscan.sim._mannequin import Mannequin

# linear-RGB albedo anchors from very light (tone 0) to very dark (tone 1) skin
_TONES = np.array(
    [
        [0.80, 0.60, 0.50],
        [0.66, 0.45, 0.34],
        [0.50, 0.31, 0.21],
        [0.32, 0.19, 0.12],
        [0.18, 0.10, 0.065],
    ]
)


def skin_rgb(tone: float) -> np.ndarray:
    """Linear-RGB albedo of a skin tone in [0, 1].

    Parameters
    ----------
    tone : float
        0 the lightest, 1 the darkest skin of the table.

    Returns
    -------
    (3,) float ndarray
        Linear red, green, blue albedo.
    """
    x = np.linspace(0.0, 1.0, len(_TONES))
    return np.array([np.interp(tone, x, _TONES[:, c]) for c in range(3)])


class SkinModel:
    """Albedo of every surface point of a mannequin.

    Parameters
    ----------
    params : SkinParams
    mannequin : Mannequin
    seed : int
        Places the birthmarks, sets the variation pattern.
    """

    def __init__(self, params: SkinParams, mannequin: Mannequin, seed: int) -> None:
        self.p = params
        rng = np.random.default_rng([int(seed), 7001])
        self.base = skin_rgb(params.tone)
        # low-frequency variation: random plane waves, wavelengths 40-250 mm
        nw = 10
        dirs = rng.normal(size=(nw, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        lam = rng.uniform(40.0, 250.0, nw)
        self.k = dirs * (2 * np.pi / lam)[:, None]
        self.ph = rng.uniform(0, 2 * np.pi, nw)
        self.amp = rng.uniform(0.5, 1.0, nw)
        self.amp /= np.sqrt((self.amp**2).sum() / 2)
        self.tint = rng.normal(0, 0.3, (nw, 3))  # slight colour variation per wave
        lm = mannequin.landmarks
        self.nipples = np.array([lm["nipple_left"], lm["nipple_right"]])
        surf = mannequin.surface
        v = mannequin.vertices[: mannequin.n_torso_vertices]
        # birthmarks on the front of the torso
        front = np.where((v[:, 2] > 0.35 * np.abs(v[:, 0])) & (v[:, 1] > 120) & (v[:, 1] < 600))[0]
        self.marks = []
        for _ in range(params.birthmarks):
            c = v[rng.choice(front)]
            r = rng.uniform(1.5, 5.5)
            subs = [(c + rng.normal(0, 0.5 * r, 3), r * rng.uniform(0.6, 1.0)) for _ in range(3)]
            self.marks.append((subs, rng.uniform(0.35, 0.65)))
        # radiotherapy tattoo dots: sternum, both flanks, above the treated breast
        side = mannequin.params.defect.side if mannequin.params.defect else "left"
        phib, yb = surf.breasts[side][0], surf.breasts[side][1]
        dots_g = [
            (0.0, yb - 10),
            (1.15, yb - 30),
            (-1.15, yb - 30),
            (phib, yb + 75),
            (phib * 0.5, yb - 90),
            (0.0, yb + 110),
            (phib * 1.4, yb + 40),
            (0.0, yb - 140),
            (-phib * 0.5, yb - 90),
            (phib * 0.8, yb - 100),
            (-1.0, yb + 60),
            (1.0, yb + 60),
        ]
        g = np.array(dots_g[: params.marker_dots])
        self.dots = surf.points(g[:, 0], g[:, 1]) if len(g) else np.zeros((0, 3))
        # the lumpectomy scar: an arc through the defect (or the upper outer quadrant)
        self.scar_tree = None
        if params.scar:
            phib, yb, rb, sign, bp = surf.breasts[side]
            d = mannequin.params.defect
            cu, cv = d.position_mm if d else (30.0, 25.0)
            rad = np.hypot(cu, cv) + 8.0
            half = 27.0 / rad  # a 54 mm incision along the arc
            ang = np.linspace(-half, half, 400)
            a0 = np.arctan2(cv, cu)
            uu, vv = rad * np.cos(a0 + ang), rad * np.sin(a0 + ang)
            phi = phib + sign * uu / rb
            pts = surf.points(phi, yb + vv)
            # resample at 0.2 mm
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            s = np.concatenate([[0], np.cumsum(seg)])
            ss = np.arange(0, s[-1], 0.2)
            pts = np.stack([np.interp(ss, s, pts[:, i]) for i in range(3)], axis=1)
            self.scar_pts = pts
            self.scar_tree = cKDTree(pts)
            self.scar_len = s[-1]

    def albedo(self, P: np.ndarray) -> np.ndarray:
        """(N, 3) linear-RGB albedo at mannequin-frame points ``P`` (N, 3), mm.

        Parameters
        ----------
        P : (N, 3) float ndarray
            Points in the mannequin's frame, mm.

        Returns
        -------
        (N, 3) float64 ndarray
            Linear-RGB albedo, marks included.
        """
        P = np.asarray(P, dtype=np.float64)
        return self.apply_marks(P, self.base_albedo(P))

    def base_albedo(self, P: np.ndarray) -> np.ndarray:
        """Tone and low-frequency variation only (smooth: may be interpolated over a mesh).

        Parameters
        ----------
        P : (N, 3) float ndarray
            Points in the mannequin's frame, mm.

        Returns
        -------
        (N, 3) float64 ndarray
            Linear-RGB albedo without the marks.
        """
        P = np.asarray(P, dtype=np.float64)
        alb = np.repeat(self.base[None, :], len(P), axis=0)
        if self.p.variation > 0 and len(P):
            phase = P @ self.k.T + self.ph  # (N, nw)
            s = np.sin(phase) * self.amp
            var = s.sum(axis=1) / np.sqrt(len(self.amp))
            col = s @ self.tint / np.sqrt(len(self.amp))
            alb *= 1.0 + self.p.variation * (var[:, None] + 0.3 * col)
        return alb

    def marked_vertices(self, P: np.ndarray, margin: float = 4.0) -> np.ndarray:
        """(N,) bool: points within ``margin`` mm of any mark's zone of influence.

        Parameters
        ----------
        P : (N, 3) float ndarray
            Points in the mannequin's frame, mm.
        margin : float
            Added to each mark's radius, mm.

        Returns
        -------
        (N,) bool ndarray
            True near a mark (nipple, birthmark, tattoo dot, scar).
        """
        P = np.asarray(P, dtype=np.float64)
        out = np.zeros(len(P), dtype=bool)
        zones = [(c, 30.0) for c in self.nipples]
        zones += [(subs[0][0], 12.0) for subs, _ in self.marks]
        zones += [(c, 4.0) for c in self.dots]
        for c, r in zones:
            out |= ((P - c) ** 2).sum(axis=1) < (r + margin) ** 2
        if self.scar_tree is not None:
            d, _ = self.scar_tree.query(P, distance_upper_bound=6.0 + margin)
            out |= np.isfinite(d)
        return out

    def apply_marks(self, P: np.ndarray, alb: np.ndarray) -> np.ndarray:
        """Areolae, birthmarks, tattoo dots and the scar on top of a base albedo (N, 3).

        Parameters
        ----------
        P : (N, 3) float ndarray
            Points in the mannequin's frame, mm.
        alb : (N, 3) float ndarray
            The base albedo at those points.

        Returns
        -------
        (N, 3) float64 ndarray
            A new albedo array with the marks painted on.
        """
        P = np.asarray(P, dtype=np.float64)
        alb = np.array(alb, dtype=np.float64)
        if len(P) == 0:
            return alb
        # areola and nipple
        for c in self.nipples:
            d2 = ((P - c) ** 2).sum(axis=1)
            near = d2 < 30.0**2
            if near.any():
                d = np.sqrt(d2[near])
                ar = 1.0 / (1.0 + np.exp((d - 19.0) / 1.2))
                nip = 1.0 / (1.0 + np.exp((d - 5.5) / 0.8))
                k = self.p.areola_darkening
                f = 1.0 - k * ar - 0.5 * k * nip
                tint = np.array([1.0, 0.85, 0.8])
                alb[near] *= f[:, None] * (1 - (1 - tint) * ar[:, None])
        # birthmarks
        for subs, strength in self.marks:
            c0 = subs[0][0]
            near = ((P - c0) ** 2).sum(axis=1) < 12.0**2
            if not near.any():
                continue
            m = np.zeros(int(near.sum()))
            for c, r in subs:
                d = np.linalg.norm(P[near] - c, axis=1)
                m = np.maximum(m, 1.0 / (1.0 + np.exp((d - r) / 0.4)))
            tint = np.array([0.75, 0.6, 0.5])
            alb[near] *= 1.0 - strength * m[:, None] * (1.0 - 0.5 * tint)[None, :] * 1.3
        # tattoo dots: blue-black ink
        for c in self.dots:
            near = ((P - c) ** 2).sum(axis=1) < 4.0**2
            if near.any():
                d = np.linalg.norm(P[near] - c, axis=1)
                m = 1.0 / (1.0 + np.exp((d - 1.1) / 0.25))
                ink = np.array([0.045, 0.05, 0.07])
                alb[near] = alb[near] * (1 - m[:, None]) + ink * m[:, None]
        if self.scar_tree is not None:
            lo, hi = self.scar_pts.min(axis=0) - 6, self.scar_pts.max(axis=0) + 6
            near = np.all((P >= lo) & (P <= hi), axis=1)  # noqa: SIM300 -- P: points, not a constant
            if near.any():
                d, i = self.scar_tree.query(P[near], distance_upper_bound=6.0)
                d = np.where(np.isfinite(d), d, 99.0)
                t = np.clip(i / max(len(self.scar_pts) - 1, 1), 0, 1)
                taper = np.clip(np.sin(np.pi * t) * 1.6, 0, 1)
                m = np.exp(-0.5 * (d / 1.4) ** 2) * taper
                halo = np.exp(-0.5 * (d / 3.0) ** 2) * taper
                if self.p.tone > 0.5:  # hyperpigmented line with a pale halo on dark skin
                    f = (1.0 - 0.6 * m)[:, None] * (1.0 + 0.35 * (halo - m)[:, None].clip(0, None))
                    alb[near] *= f
                else:  # pink-red line on light skin
                    tint = np.array([1.02, 0.72, 0.72])
                    alb[near] *= 1.0 - (1.0 - tint)[None, :] * (m[:, None] + 0.3 * halo[:, None])
        return np.clip(alb, 0.005, 0.95)
