"""The side camera of the contour check: its pose and intrinsics, projection into its image,
and which image direction is the torso's front (see :mod:`bctscan.assess._contour` for the
frames and signs)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bctscan.errors import InputError


@dataclass(frozen=True)
class SideCamera:
    """The side camera: intrinsics ``K`` (3, 3), pose ``x_side = R x_left + T`` (mm), optional
    distortion ``D`` (OpenCV order) of the side photograph."""

    K: np.ndarray
    R: np.ndarray
    T: np.ndarray
    D: np.ndarray | None = None

    @classmethod
    def from_truth(cls, truth) -> SideCamera:
        """From a GroundTruth-like object's ``side_K``, ``side_R``, ``side_T`` (``side_D`` if any)."""
        try:
            K, R, T = truth.side_K, truth.side_R, truth.side_T
        except AttributeError:
            raise InputError("the ground truth has no side camera (side_K, side_R, side_T)") from None
        return cls.make(K, R, T, getattr(truth, "side_D", None))

    @classmethod
    def make(cls, K, R, T, D=None) -> SideCamera:
        K = np.asarray(K, dtype=np.float64)
        R = np.asarray(R, dtype=np.float64)
        T = np.asarray(T, dtype=np.float64).reshape(-1)
        if K.shape != (3, 3) or R.shape != (3, 3) or T.shape != (3,):
            raise InputError(f"side camera needs K (3, 3), R (3, 3), T (3,); got {K.shape}, {R.shape}, {T.shape}")
        if D is not None:
            D = np.asarray(D, dtype=np.float64).reshape(-1)
            if not np.any(D):
                D = None
        return cls(K, R, T, D)

    def to_side(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) left-frame points -> side-camera frame, mm."""
        return points @ self.R.T + self.T

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) left-frame points -> ((N, 2) ideal pixel (u=column, v=row), (N, 3) side frame)."""
        xs = self.to_side(points)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = xs @ self.K.T
            uv = h[:, :2] / h[:, 2:3]
        return uv, xs




def anterior_sign(camera: SideCamera, vertices: np.ndarray) -> int:
    """+1 when the torso's front (towards the left camera) is at larger image columns, else -1.

    Raises InputError when the side camera does not see the torso side-on and upright.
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
        raise InputError("the side camera looks along the stereo rig's axis; it must see the torso side-on")
    return 1 if du[0] > 0 else -1
