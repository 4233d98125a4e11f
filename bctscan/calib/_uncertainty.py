"""How well the calibration's parameters are determined: standard deviations from the Jacobian.

The stereo calibration is a least-squares fit of all intrinsics, the left-to-right pose and
one board pose per view to the corners of both images. Near the solution the covariance of
the estimate is ``sigma^2 (J^T J)^-1``, with ``J`` the Jacobian of the reprojection residuals
(px) with respect to the free parameters and ``sigma^2`` the residual variance per coordinate
(``sum r^2 / (m - n)``, m residuals, n parameters). :func:`stereo_uncertainty` builds ``J``
analytically (``cv2.projectPoints``' Jacobians, chained through ``cv2.composeRT`` for the
right camera) for exactly the parameters the lens model leaves free, and reports one standard
deviation per parameter. Directions the data do not constrain at all (a singular ``J^T J``,
e.g. one fronto-parallel view) give an infinite deviation.

These deviations assume independent corner noise and a lens model that fits. On rendered
boards (independent noise) the scatter of bootstrap re-calibrations (views drawn with
replacement) is 0.7-1.3 times the reported deviation (``tests/calib/test_uncertainty.py``);
on OpenCV's 13 classic webcam pairs it is 1.7-3.4 times (focal 0.35 px reported vs 0.73 px
scatter, baseline 0.046 vs 0.079 mm), where corner errors are correlated within a view
(board not flat, lens model not exact). Read the deviations as a lower bound. There the left
camera's deviations are 0.75-1.07 times those of ``cv2.calibrateCameraExtended`` on the left
images alone (fx 0.35 vs 0.46 px), the stereo fit adding the right images.

A calibration is *under-determined* (:func:`undetermined`) when one of these is exceeded:

- :data:`MAX_FOCAL_REL_STD`: a focal length's std above 1% of itself. The reconstruction's
  scale along the viewing direction follows focal length x baseline, so 1% is 13 mm at the
  rig's 1.3 m standoff, an order of magnitude above the millimetre errors the scanner is
  assessed on; a well-shot 12-20 view calibration is at 0.1-0.3%.
- :data:`MAX_PRINCIPAL_STD_FRACTION`: a principal point's std above 2% of the image width
  (cx) or height (cy): 60 px on a 3008x2000 frame, a 0.6 degree uncertainty of the optical
  axis at the rig's 35 mm lens, which tilts the reconstructed torso by as much; good
  calibrations are at 0.1-0.5%.
- :data:`MAX_BASELINE_REL_STD`: the baseline's std above 1% of itself (the same scale
  argument as for the focal length).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import cv2
import numpy as np

#: A focal length whose standard deviation exceeds this fraction of it is not determined.
MAX_FOCAL_REL_STD = 0.01

#: A principal point coordinate whose std exceeds this fraction of the image width (cx) or
#: height (cy) is not determined.
MAX_PRINCIPAL_STD_FRACTION = 0.02

#: A baseline whose std exceeds this fraction of it is not determined.
MAX_BASELINE_REL_STD = 0.01

_DIST_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty")


def _free_layout(model: str, n_dist: int, K1: np.ndarray, K2: np.ndarray) -> np.ndarray:
    """Map from the free parameters to the full per-camera ones.

    Returns
    -------
    A : (2 * (4 + n_dist), n_free) float64
        Full intrinsics ``[fx fy cx cy d.. (left), fx fy cx cy d.. (right)]`` change by
        ``A @ delta_free``.
    """
    per = 4 + n_dist
    cols = []

    def unit(*pairs: tuple[int, float]) -> np.ndarray:
        c = np.zeros(2 * per)
        for i, v in pairs:
            c[i] = v
        return c

    if model == "opencv-sample":
        # CALIB_SAME_FOCAL_LENGTH | CALIB_FIX_ASPECT_RATIO: one focal scale for all four
        fx1 = K1[0, 0]
        cols.append(
            unit((0, 1.0), (1, K1[1, 1] / fx1), (per, K2[0, 0] / fx1), (per + 1, K2[1, 1] / fx1))
        )
        free_dist = [0, 1, 7]  # k1 k2 k6 (tangential zero, k3 k4 k5 fixed)
        for cam in (0, 1):
            cols.append(unit((cam * per + 2, 1.0)))
            cols.append(unit((cam * per + 3, 1.0)))
            for j in free_dist:
                if j < n_dist:
                    cols.append(unit((cam * per + 4 + j, 1.0)))
    else:
        for i in range(2 * per):
            cols.append(unit((i, 1.0)))
    return np.column_stack(cols)


def _jacobian(
    obj: Sequence[np.ndarray],
    ipl: Sequence[np.ndarray],
    ipr: Sequence[np.ndarray],
    K1: np.ndarray,
    D1: np.ndarray,
    K2: np.ndarray,
    D2: np.ndarray,
    rvec_lr: np.ndarray,
    T: np.ndarray,
    rvecs: Sequence[np.ndarray],
    tvecs: Sequence[np.ndarray],
    A: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (m,) px and Jacobian (m, n) with respect to [free intrinsics, R, T, poses]."""
    nv = len(obj)
    n_int = A.shape[1]
    n = n_int + 6 + 6 * nv
    res, rows = [], []
    per = 4 + len(D1)
    for v in range(nv):
        o = np.asarray(obj[v], np.float64).reshape(-1, 3)
        rb = np.asarray(rvecs[v], np.float64).reshape(3, 1)
        tb = np.asarray(tvecs[v], np.float64).reshape(3, 1)
        # left
        p, j = cv2.projectPoints(o, rb, tb, K1, D1)
        res.append((p.reshape(-1, 2) - np.asarray(ipl[v]).reshape(-1, 2)).ravel())
        blk = np.zeros((2 * len(o), n))
        full = np.zeros((2 * len(o), 2 * per))
        full[:, :per] = j[:, 6 : 6 + per]
        blk[:, :n_int] = full @ A
        blk[:, n_int + 6 + 6 * v : n_int + 12 + 6 * v] = j[:, :6]
        rows.append(blk)
        # right: pose composed with the left-to-right transform
        r3, t3, dr3dr1, dr3dt1, dr3dr2, dr3dt2, dt3dr1, dt3dt1, dt3dr2, dt3dt2 = cv2.composeRT(
            rb, tb, rvec_lr, T
        )
        p, j = cv2.projectPoints(o, r3, t3, K2, D2)
        res.append((p.reshape(-1, 2) - np.asarray(ipr[v]).reshape(-1, 2)).ravel())
        jr, jt = j[:, :3], j[:, 3:6]
        blk = np.zeros((2 * len(o), n))
        full = np.zeros((2 * len(o), 2 * per))
        full[:, per:] = j[:, 6 : 6 + per]
        blk[:, :n_int] = full @ A
        blk[:, n_int : n_int + 3] = jr @ dr3dr2 + jt @ dt3dr2
        blk[:, n_int + 3 : n_int + 6] = jr @ dr3dt2 + jt @ dt3dt2
        blk[:, n_int + 6 + 6 * v : n_int + 9 + 6 * v] = jr @ dr3dr1 + jt @ dt3dr1
        blk[:, n_int + 9 + 6 * v : n_int + 12 + 6 * v] = jr @ dr3dt1 + jt @ dt3dt1
        rows.append(blk)
    return np.concatenate(res), np.vstack(rows)


def _covariance(J: np.ndarray, sigma2: float) -> np.ndarray:
    """``sigma2 (J^T J)^-1`` with column scaling; unconstrained directions give inf."""
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    w, V = np.linalg.eigh(Js.T @ Js)
    null = w <= 1e-12 * max(float(w.max()), 1e-300)
    inv = np.where(null, 0.0, 1.0 / np.where(null, 1.0, w))
    cov: np.ndarray = (V * inv) @ V.T / np.outer(scale, scale) * sigma2
    if np.any(null):
        touched = np.linalg.norm(V[:, null], axis=1) > 1e-6
        cov[touched, :] = np.inf
        cov[:, touched] = np.inf
    return cov


def _sd(cov: np.ndarray, i: int) -> float:
    v = cov[i, i]
    return float(np.sqrt(v)) if np.isfinite(v) and v >= 0 else float("inf")


def stereo_uncertainty(
    obj: Sequence[np.ndarray],
    ipl: Sequence[np.ndarray],
    ipr: Sequence[np.ndarray],
    K1: np.ndarray,
    D1: np.ndarray,
    K2: np.ndarray,
    D2: np.ndarray,
    R: np.ndarray,
    T: np.ndarray,
    rvecs: Sequence[np.ndarray],
    tvecs: Sequence[np.ndarray],
    *,
    model: str = "standard",
) -> dict[str, Any]:
    """Standard deviations of a stereo calibration's parameters.

    Parameters
    ----------
    obj : list of (N_v, 3) float32
        Board points of each view, mm.
    ipl, ipr : list of (N_v, 1, 2) float32
        Their left / right image positions, px.
    K1, K2 : (3, 3) float64, px
    D1, D2 : (n,) float64
        Distortion as estimated (same length for both).
    R : (3, 3) float64
        Left-to-right rotation as estimated.
    T : (3,) float64
        Left-to-right translation as estimated, mm.
    rvecs, tvecs : list of (3, 1) float64
        Board-to-left-camera pose of each view, as estimated with them (mm).
    model : {"standard", "opencv-sample"}
        Which parameters were free (see :mod:`bctscan.calib._stereo`).

    Returns
    -------
    dict
        ``{"left": {"fx", "fy", "cx", "cy"} px and {"k1", "k2", ...} (unitless),
        "right": the same, "baseline_mm", "T_mm": [3], "rotation_deg": [3] (of the
        rotation vector), "residual_std_px", "dof"}``. A parameter the lens model holds fixed
        has std 0; one the data do not constrain has ``inf`` (written as ``null`` in JSON).
    """
    D1 = np.asarray(D1, np.float64).ravel()
    D2 = np.asarray(D2, np.float64).ravel()
    if len(D2) != len(D1):
        n = max(len(D1), len(D2))
        D1, D2 = (np.concatenate([d, np.zeros(n - len(d))]) for d in (D1, D2))
    K1 = np.asarray(K1, np.float64)
    K2 = np.asarray(K2, np.float64)
    T = np.asarray(T, np.float64).reshape(3, 1)
    rvec_lr = cv2.Rodrigues(np.asarray(R, np.float64))[0]
    A = _free_layout(model, len(D1), K1, K2)
    r, J = _jacobian(obj, ipl, ipr, K1, D1, K2, D2, rvec_lr, T, rvecs, tvecs, A)
    m, n = J.shape
    dof = m - n
    sigma2 = float(r @ r) / dof if dof > 0 else float("inf")
    cov = _covariance(J, sigma2) if np.isfinite(sigma2) else np.full((n, n), np.inf)
    n_int = A.shape[1]
    # back to the full intrinsic parameters: cov_full = A cov A^T (inf stays inf)
    ci = cov[:n_int, :n_int]
    if np.all(np.isfinite(ci)):
        cfull = A @ ci @ A.T
    else:
        bad = ~np.isfinite(np.diag(ci))
        cfull = A @ np.where(np.isfinite(ci), ci, 0.0) @ A.T
        reach = np.abs(A[:, bad]).sum(axis=1) > 0
        cfull[reach, reach] = np.inf
    per = 4 + len(D1)
    out: dict[str, Any] = {}
    for cam, name in ((0, "left"), (1, "right")):
        base = cam * per
        d = {k: _sd(cfull, base + i) for i, k in enumerate(("fx", "fy", "cx", "cy"))}
        for j in range(len(D1)):
            d[_DIST_NAMES[j]] = _sd(cfull, base + 4 + j)
        out[name] = d
    crot = cov[n_int : n_int + 3, n_int : n_int + 3]
    ct = cov[n_int + 3 : n_int + 6, n_int + 3 : n_int + 6]
    out["rotation_deg"] = [float(np.degrees(_sd(crot, i))) for i in range(3)]
    out["T_mm"] = [_sd(ct, i) for i in range(3)]
    g = T.ravel() / max(float(np.linalg.norm(T)), 1e-300)
    var_b = float(g @ ct @ g) if np.all(np.isfinite(ct)) else float("inf")
    out["baseline_mm"] = (
        float(np.sqrt(var_b)) if np.isfinite(var_b) and var_b >= 0 else float("inf")
    )
    out["residual_std_px"] = float(np.sqrt(sigma2)) if np.isfinite(sigma2) else float("inf")
    out["dof"] = int(dof)
    return out


def undetermined(
    unc: dict[str, Any],
    K1: np.ndarray,
    K2: np.ndarray,
    baseline_mm: float,
    image_size: tuple[int, int],
) -> list[str]:
    """What the data leave undetermined, one phrase per parameter.

    E.g. "left focal std 3.1%, limit 1%".

    Parameters
    ----------
    unc : dict
        From :func:`stereo_uncertainty`.
    K1, K2 : (3, 3) float64, px
    baseline_mm : float
    image_size : (int, int)
        Width, height, px.

    Returns
    -------
    list of str
        Empty when focal lengths, principal points and baseline are all within the limits
        (:data:`MAX_FOCAL_REL_STD`, :data:`MAX_PRINCIPAL_STD_FRACTION`,
        :data:`MAX_BASELINE_REL_STD`).
    """
    w, h = image_size
    out = []

    def pct(v: float) -> str:
        return "unbounded" if not np.isfinite(v) else f"{100 * v:.2g}%"

    for name, K in (("left", K1), ("right", K2)):
        u = unc[name]
        rel = max(u["fx"] / K[0, 0], u["fy"] / K[1, 1])
        if not rel <= MAX_FOCAL_REL_STD:
            out.append(f"{name} focal length std {pct(rel)} (limit {100 * MAX_FOCAL_REL_STD:g}%)")
        pp = max(u["cx"] / w, u["cy"] / h)
        if not pp <= MAX_PRINCIPAL_STD_FRACTION:
            out.append(
                f"{name} principal point std {pct(pp)} of the image size "
                f"(limit {100 * MAX_PRINCIPAL_STD_FRACTION:g}%)"
            )
    rel_b = unc["baseline_mm"] / baseline_mm if baseline_mm > 0 else float("inf")
    if not rel_b <= MAX_BASELINE_REL_STD:
        out.append(f"baseline std {pct(rel_b)} (limit {100 * MAX_BASELINE_REL_STD:g}%)")
    return out


def json_safe(unc: dict[str, Any]) -> dict[str, Any]:
    """The uncertainty record with ``inf`` as ``None`` (JSON has no infinity).

    Parameters
    ----------
    unc : dict
        From :func:`stereo_uncertainty`.

    Returns
    -------
    dict
        The same nesting, infinite deviations as ``None``, arrays as lists.
    """

    def conv(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, list):
            return [conv(x) for x in v]
        if isinstance(v, float) and not np.isfinite(v):
            return None
        return v

    return cast(dict[str, Any], conv(unc))
