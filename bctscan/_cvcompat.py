"""OpenCV calls whose Python signature changed between the 4.x and 5.x series.

The dependency floor is OpenCV 4.8; wheels of 5.x install by default. Call sites use these
wrappers instead of guessing the series.
"""

from __future__ import annotations

import cv2
import numpy as np


def undistort_points(
    points: np.ndarray,
    K: np.ndarray,
    D: np.ndarray,
    R: np.ndarray | None = None,
    P: np.ndarray | None = None,
    *,
    criteria: tuple | None = None,
) -> np.ndarray:
    """``cv2.undistortPoints`` with an optional iteration ``criteria``.

    Parameters
    ----------
    points : (N, 1, 2) float ndarray
        Distorted pixel coordinates.
    K, D : ndarray
        Camera matrix (3, 3) and distortion coefficients.
    R, P : ndarray, optional
        Rectification rotation (3, 3) and new projection (3, 3) or (3, 4); None: normalised
        coordinates.
    criteria : tuple, optional
        ``(type, max_iter, eps)`` of the iterative undistortion (OpenCV 4: ``undistortPointsIter``;
        OpenCV 5: the ``criteria`` argument).

    Returns
    -------
    (N, 1, 2) float ndarray
    """
    if criteria is None:
        return cv2.undistortPoints(points, K, D, None, R, P)
    iterative = getattr(cv2, "undistortPointsIter", None)
    if iterative is not None:  # OpenCV 4.x
        return iterative(points, K, D, R, P, criteria)
    return cv2.undistortPoints(points, K, D, None, R, P, criteria=criteria)
