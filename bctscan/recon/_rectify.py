"""Stage 4 — rectification from the stereo calibration (OpenCV), so matches share a row.

The rectifying rotations and projections are recomputed from the calibration's intrinsics,
distortion and extrinsics with ``cv2.stereoRectify`` *without* ``CALIB_ZERO_DISPARITY``: with
toed-in cameras a shared principal point would push the torso out of the rectified frames,
while separate principal points keep each camera's view centred (the offset goes into ``Q``).
Maps are cached per calibration and size.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from bctscan.calib._format import StereoCalibration


@dataclass(frozen=True)
class Rectification:
    """Rectifying geometry of one stereo calibration.

    Attributes
    ----------
    size : (width, height)
    R1, R2 : (3, 3) rotations, original camera frame -> rectified frame.
    P1, P2 : (3, 4) rectified projections (``P2[0, 3] = f * Tx``).
    Q : (4, 4) disparity-to-depth matrix; ``[x, y, xl - xr, 1] -> X`` in the rectified left frame.
    maps : (left_x, left_y, right_x, right_y) float32 remap tables.
    """

    size: tuple[int, int]
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    maps: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

    @property
    def focal_px(self) -> float:
        """The rectified cameras' focal length, px.

        Returns
        -------
        float
            ``P1[0, 0]``.
        """
        return float(self.P1[0, 0])

    @property
    def baseline_mm(self) -> float:
        """The distance between the rectified cameras' centres, mm.

        Returns
        -------
        float
            ``-P2[0, 3] / P2[0, 0]``.
        """
        return float(-self.P2[0, 3] / self.P2[0, 0])

    def to_original_left(self, points_rect: np.ndarray) -> np.ndarray:
        """Rotate points from the rectified left frame back to the original left camera frame.

        Parameters
        ----------
        points_rect : (P, 3) float ndarray
            Points in the rectified left frame, mm.

        Returns
        -------
        (P, 3) float ndarray
            The same points in the original left camera frame.
        """
        out: np.ndarray = points_rect @ self.R1  # == (R1.T @ p.T).T
        return out

    def triangulate(
        self, x_left: np.ndarray, rows: np.ndarray, disparity: np.ndarray
    ) -> np.ndarray:
        """Triangulate rectified matches into the ORIGINAL left camera frame.

        Parameters
        ----------
        x_left : (P,) float ndarray
            Rectified left column, px.
        rows : (P,) ndarray
            Rectified row, px.
        disparity : (P,) float ndarray
            Left column minus right column, px.

        Returns
        -------
        (P, 3) float64 ndarray
            Points, mm, original left camera frame.
        """
        Q = self.Q
        x = np.asarray(x_left, np.float64)
        y = np.asarray(rows, np.float64)
        d = np.asarray(disparity, np.float64)
        X = Q[0, 0] * x + Q[0, 3]
        Y = Q[1, 1] * y + Q[1, 3]
        Z = np.full_like(x, Q[2, 3])
        W = Q[3, 2] * d + Q[3, 3]
        pr = np.stack([X / W, Y / W, Z / W], axis=-1)
        return self.to_original_left(pr)


def _key(calib: StereoCalibration, alpha: float) -> tuple[str, tuple[int, ...], float]:
    return (calib.id, tuple(calib.image_size), float(alpha))


_CACHE: dict[tuple[str, tuple[int, ...], float], Rectification] = {}


def rectification(calib: StereoCalibration, *, alpha: float = -1.0) -> Rectification:
    """Compute (or fetch from cache) the rectification of ``calib``.

    Parameters
    ----------
    calib : StereoCalibration
    alpha : float
        ``cv2.stereoRectify`` free-scaling parameter (-1 = OpenCV's default).

    Returns
    -------
    Rectification
    """
    key = _key(calib, alpha)
    if key in _CACHE:
        return _CACHE[key]
    size = (int(calib.image_size[0]), int(calib.image_size[1]))
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        calib.K1,
        calib.D1,
        calib.K2,
        calib.D2,
        size,
        calib.R,
        np.asarray(calib.T, np.float64).reshape(3, 1),
        flags=0,
        alpha=alpha,
    )
    m1 = cv2.initUndistortRectifyMap(calib.K1, calib.D1, R1, P1, size, cv2.CV_16SC2)
    m2 = cv2.initUndistortRectifyMap(calib.K2, calib.D2, R2, P2, size, cv2.CV_16SC2)
    rect = Rectification(
        size=size, R1=R1, R2=R2, P1=P1, P2=P2, Q=Q, maps=(m1[0], m1[1], m2[0], m2[1])
    )
    if len(_CACHE) > 4:
        _CACHE.clear()
    _CACHE[key] = rect
    return rect


def rectify(
    image: np.ndarray,
    rect: Rectification,
    which: str,
    *,
    interpolation: int = cv2.INTER_CUBIC,
    border: float = 0.0,
) -> np.ndarray:
    """Resample one image into its rectified frame.

    Parameters
    ----------
    image : (M, N) ndarray
    rect : Rectification
    which : {"left", "right"}
    interpolation : cv2 interpolation flag (cubic keeps edges sub-pixel exact).
    border : value outside the original image.

    Returns
    -------
    (M, N) ndarray, same dtype
    """
    if which == "left":
        mx, my = rect.maps[0], rect.maps[1]
    elif which == "right":
        mx, my = rect.maps[2], rect.maps[3]
    else:
        raise ValueError(f"which must be 'left' or 'right', not {which!r}")
    return cv2.remap(
        image, mx, my, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=border
    )
