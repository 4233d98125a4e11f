"""The side camera of the contour check.

Its pose and intrinsics, projection into its image, and which image direction is the torso's
front (see :mod:`bctscan.assess._contour` for the frames and signs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.errors import InputError


@dataclass(frozen=True)
class SideCamera:
    """The side camera: intrinsics ``K`` (3, 3), pose ``x_side = R x_left + T`` (mm).

    ``D``: the side photograph's distortion (OpenCV order), optional.
    """

    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    D: np.ndarray | None = None

    @classmethod
    def from_truth(cls, truth: Any) -> SideCamera:
        """From a GroundTruth-like object's ``side_K``, ``side_R``, ``side_T`` (``side_D`` if any).

        Parameters
        ----------
        truth : GroundTruth-like
            An object with the side camera's attributes.

        Returns
        -------
        SideCamera
            The camera.

        Raises
        ------
        InputError
            When ``truth`` has no side camera.
        """
        try:
            K, R, T = truth.side_K, truth.side_R, truth.side_T
        except AttributeError:
            raise InputError(
                "the ground truth has no side camera (side_K, side_R, side_T)"
            ) from None
        return cls.make(K, R, T, getattr(truth, "side_D", None))

    @classmethod
    def make(
        cls, K: ArrayLike, R: ArrayLike, T: ArrayLike, D: ArrayLike | None = None
    ) -> SideCamera:
        """A side camera from array-likes, checked and converted.

        Parameters
        ----------
        K : (3, 3) array_like
            Intrinsics, pixels.
        R : (3, 3) array_like
            Rotation from the left camera's frame.
        T : (3,) array_like, mm
            Translation from the left camera's frame.
        D : array_like, optional
            Distortion (OpenCV order); all zeros counts as none.

        Returns
        -------
        SideCamera
            The camera.
        """
        K = np.asarray(K, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64).reshape(-1)
        if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
            raise InputError(
                f"side camera needs K (3, 3), R (3, 3), T (3,); got {K.shape}, {R.shape}, {T.shape}"
            )
        if D is not None:
            D = np.asarray(D, dtype=np.float64).reshape(-1)
            if not np.any(D):
                D = None
        return cls(K, R, T, D)

    def to_side(self, points: np.ndarray) -> np.ndarray:
        """Left-camera-frame points in the side camera's frame.

        Parameters
        ----------
        points : (N, 3) float ndarray, mm
            Points in the left camera's frame.

        Returns
        -------
        (N, 3) float ndarray, mm
            The points in the side camera's frame.
        """
        return cast(np.ndarray, points @ self.R.T + self.T)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project left-camera-frame points into the side image (no distortion).

        Parameters
        ----------
        points : (N, 3) float ndarray, mm
            Points in the left camera's frame.

        Returns
        -------
        uv : (N, 2) float ndarray, pixels
            Ideal pixel positions (u = column, v = row).
        side : (N, 3) float ndarray, mm
            The points in the side camera's frame.
        """
        xs = self.to_side(points)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = xs @ self.K.T
            uv = h[:, :2] / h[:, 2:3]
        return uv, xs


def anterior_sign(camera: SideCamera, vertices: np.ndarray) -> int:
    """+1 when the torso's front (towards the left camera) is at larger image columns, else -1.

    Parameters
    ----------
    camera : SideCamera
        The side camera.
    vertices : (V, 3) float ndarray, mm
        The torso's vertices, left camera frame.

    Returns
    -------
    int
        +1 or -1.

    Raises
    ------
    InputError
        When the side camera does not see the torso side-on and upright.
    """
    c = np.asarray(vertices, dtype=np.float64).mean(axis=0)
    towards = -c / max(np.linalg.norm(c), 1e-9)  # from the torso towards the left camera
    up = np.array([0.0, -1.0, 0.0])
    uv, xs = camera.project(np.stack([c, c + 100.0 * towards, c + 100.0 * up]))
    if xs[0, 2] <= 0:
        raise InputError("the torso is behind the side camera; check side_R / side_T")
    du = uv[1] - uv[0]
    dv = uv[2] - uv[0]
    if not dv[1] < -abs(dv[0]):
        raise InputError("the side camera is not upright (up in the torso is not up in its image)")
    if abs(du[0]) < 0.1 * abs(camera.K[0, 0]) * 100.0 / xs[0, 2]:
        raise InputError(
            "the side camera looks along the stereo rig's axis; it must see the torso side-on"
        )
    return 1 if du[0] > 0 else -1
