"""ChArUco corners of a dim 16-bit (or 12-bit-in-16) photograph are refined at the image's own
precision, not on the 8-bit copy the ArUco detector searches."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan.calib import find_charuco, parse_charuco

SPEC = parse_charuco("charuco:9x7:40:28:DICT_5X5_100")


def _render(lo: float, hi: float, noise: float, seed: int = 0):
    """The board in perspective, 4x4 supersampled, sRGB-like encoded between ``lo`` and
    ``hi``; returns (uint16 image, {id: true corner (2,)})."""
    board = SPEC.board()
    tpm = 4.0  # board texels per mm
    bw, bh = SPEC.cols * SPEC.square_mm, SPEC.rows * SPEC.square_mm
    tex = board.generateImage((int(bw * tpm), int(bh * tpm)), marginSize=0, borderBits=1)
    tex = np.where(tex > 127, 0.9, 0.05).astype(np.float32)
    w, h, ss = 800, 600, 4
    src = np.float32([[0, 0], [bw, 0], [bw, bh], [0, bh]])
    dst = np.float32([[120, 90], [690, 120], [720, 520], [90, 490]])
    H = cv2.getPerspectiveTransform(src, dst)  # board mm -> image px
    S = np.diag([ss, ss, 1.0]) @ np.array(
        [[1, 0, 0.5 * (1 - 1 / ss)], [0, 1, 0.5 * (1 - 1 / ss)], [0, 0, 1]]
    )
    T = np.diag([tpm, tpm, 1.0])  # mm -> texel (texel centres at (i + 0.5) / tpm)
    M = np.array([[1, 0, -0.5], [0, 1, -0.5], [0, 0, 1]]) @ T
    big = cv2.warpPerspective(
        tex,
        S @ H @ np.linalg.inv(M),
        (w * ss, h * ss),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.5,
    )
    lin = big.reshape(h, ss, w, ss).mean(axis=(1, 3))
    enc = cv2.GaussianBlur(lin, (0, 0), 0.8) ** (1 / 2.2)
    img = lo + (hi - lo) * enc + np.random.default_rng(seed).normal(0, noise, enc.shape)
    corners = board.getChessboardCorners()[:, :2].astype(np.float64)
    truth = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), H).reshape(-1, 2)
    return np.clip(np.round(img), 0, 65535).astype(np.uint16), truth


def _rms(view, truth) -> float:
    return float(np.sqrt(np.mean(np.sum((view.corners - truth[view.ids]) ** 2, axis=1))))


@pytest.mark.parametrize(
    "lo, hi, noise",
    [
        (30000, 30500, 1.0),  # 16-bit, 500 levels of contrast (2 levels once cut to 8 bits)
        (3000, 3050, 0.3),  # 12-bit data in a 16-bit file, 50 levels
    ],
)
def test_dim_16bit_charuco_corners_keep_subpixel_accuracy(lo, hi, noise):
    img, truth = _render(lo, hi, noise)
    view = find_charuco(img, SPEC)[False]
    assert view is not None and len(view.ids) >= 40
    rms16 = _rms(view, truth)
    # the detector alone, on the 8-bit copy it searched
    from bctscan.calib._corners import to_grey8

    det = cv2.aruco.CharucoDetector(SPEC.board())
    cc, ci, _, _ = det.detectBoard(to_grey8(img))
    rms8 = float(np.sqrt(np.mean(np.sum((cc.reshape(-1, 2) - truth[ci.ravel()]) ** 2, axis=1))))
    assert rms16 < 0.1, (rms16, rms8)
    assert rms16 < 0.7 * rms8, (rms16, rms8)


def test_8bit_charuco_keeps_the_detectors_corners():
    img, _ = _render(0, 65535, 20.0)
    img8 = (img >> 8).astype(np.uint8)
    view = find_charuco(img8, SPEC)[False]
    det = cv2.aruco.CharucoDetector(SPEC.board())
    cc, ci, _, _ = det.detectBoard(img8)
    np.testing.assert_array_equal(view.ids, ci.ravel())
    np.testing.assert_allclose(view.corners, cc.reshape(-1, 2), atol=1e-6)
