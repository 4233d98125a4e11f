"""Debug images of a reconstruction: one picture per stage, uint8, ready to save."""

from __future__ import annotations

import cv2
import numpy as np

from bctscan.recon._image_stages import ImageRecords
from bctscan.recon._labels import NO_SLOT
from bctscan.recon._rectify import Rectification
from bctscan.recon._triangulate import Matches


def _u8(a: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    a = np.asarray(a, np.float32)
    fin = np.isfinite(a)
    if lo is None or hi is None:
        vals = a[fin]
        lo, hi = np.percentile(vals, [1, 99]) if vals.size else (0.0, 1.0)
    out = np.clip((a - lo) / max(hi - lo, 1e-9), 0, 1) * 255
    return np.where(fin, out, 0).astype(np.uint8)


def debug_images(
    images: tuple[ImageRecords, ImageRecords],
    rect: Rectification,
    m: Matches,
    xl_f: np.ndarray,
    d_f: np.ndarray,
) -> dict[str, np.ndarray]:
    """The stages' images by name (``1_bias_left``, ... ``7_depth_map``) from a debug run.

    Parameters
    ----------
    images : (ImageRecords, ImageRecords)
        The left and right image's records (kept whole in a debug run).
    rect : Rectification
        The run's rectification.
    m : Matches
        The matches kept.
    xl_f, d_f : (K,) float ndarray
        Their filtered rectified column and disparity, px.

    Returns
    -------
    dict of str to (H, W) or (H, W, 3) uint8 ndarray
        Each stage's image, ready to save.
    """
    out = {}
    for v in images:
        out[f"1_bias_{v.name}"] = _u8(v.bias.norm, 0.0, 1.0)
        if v.highpass.image is not None:
            out[f"2_highpass_{v.name}"] = _u8(v.highpass.image)
        if v.gabor.response is not None:
            out[f"3_gabor_{v.name}"] = _u8(v.gabor.response.real)
        out[f"3_modulation_{v.name}"] = _u8(v.gabor.modulation, 0.0, 1.2)
        out[f"3_mask_{v.name}"] = v.labels.white.astype(np.uint8) * 255
    # rectified pair with labelled stripes: colour by slot
    pair = []
    for v in images:
        lab_rec = v.labels
        g = _u8(v.rectify.norm, 0.0, 1.0)
        img = cv2.cvtColor(g, cv2.COLOR_GRAY2BGR)
        lab = lab_rec.slots != NO_SLOT
        hue = ((lab_rec.slots[lab].astype(np.int64) * 37) % 180).astype(np.uint8)
        col = cv2.cvtColor(
            np.stack([hue, np.full_like(hue, 255), np.full_like(hue, 255)], -1)[None],
            cv2.COLOR_HSV2BGR,
        )[0]
        r, s, e = lab_rec.runs.row[lab], lab_rec.runs.start[lab], lab_rec.runs.end[lab]
        paint = np.zeros(img.shape[:2], np.int32)
        np.add.at(paint, (r, s), 1)
        np.add.at(paint, (r, np.minimum(e, img.shape[1] - 1)), -1)
        inside = np.cumsum(paint, 1) > 0
        cmap = np.zeros_like(img)
        cmap[r, s] = col
        # propagate run colour along the run
        idx = np.where(cmap.any(-1), np.arange(img.shape[1])[None, :], 0)
        np.maximum.accumulate(idx, axis=1, out=idx)
        fill = np.take_along_axis(cmap, idx[..., None].repeat(3, -1), 1)
        img[inside] = (0.5 * img[inside] + 0.5 * fill[inside]).astype(np.uint8)
        if lab_rec.landmark.found:
            for rr, cc in zip(lab_rec.landmark.rows[::4], lab_rec.landmark.column[::4]):
                img[rr, max(0, int(cc) - 1) : int(cc) + 2] = (0, 0, 255)
        pair.append(img)
    out["5_rectified_pair_labelled"] = np.concatenate(pair, 1)
    # depth map on the rectified left grid (interpolated between edges along rows)
    h, w = images[0].rectify.norm.shape
    depth = np.full((h, w), np.nan, np.float32)
    Q = rect.Q
    z = Q[2, 3] / (Q[3, 2] * d_f + Q[3, 3])
    order = np.lexsort((xl_f, m.row))
    rows, xs, zs = m.row[order], xl_f[order], z[order]
    bounds = np.flatnonzero(np.diff(rows)) + 1
    for s, e in zip(np.concatenate([[0], bounds]), np.concatenate([bounds, [rows.size]])):
        if e - s < 2:
            continue
        r = rows[s]
        c0, c1 = int(np.ceil(xs[s])), int(np.floor(xs[e - 1]))
        if c1 <= c0:
            continue
        cc = np.arange(c0, c1 + 1)
        zz = np.interp(cc, xs[s:e], zs[s:e])
        gap = np.interp(cc, xs[s:e], np.concatenate([np.diff(xs[s:e]), [0]]))
        zz[gap > 60] = np.nan
        depth[r, cc] = zz
    u = _u8(depth)
    col = cv2.applyColorMap(u, cv2.COLORMAP_TURBO)
    col[~np.isfinite(depth)] = 0
    out["7_depth_map"] = col
    return out
