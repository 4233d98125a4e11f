"""Corners of 16-bit (and 12-bit-in-16) chessboards are refined at their own precision, not
after being cut to 8 bits: a dim, low-contrast board keeps its sub-pixel accuracy."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan.calib import find_board
from bctscan.io import read_image


def _render(lo: float, hi: float, noise: float, size=(640, 480), ss=4, seed=0, encode=True):
    """A 9x6 chessboard in perspective, exact area sampling (ss x ss per pixel), sRGB-like
    encoded (or linear) between grey levels ``lo`` and ``hi``; returns (uint16 image, true
    corners (54, 2))."""
    cols, rows = 9, 6
    src = np.float32([[-1, -1], [cols + 2, -1], [cols + 2, rows + 2], [-1, rows + 2]])
    dst = np.float32([[60, 50], [560, 80], [590, 420], [40, 400]])
    H = cv2.getPerspectiveTransform(src, dst)
    Hi = np.linalg.inv(H)
    w, h = size
    X, Y = np.meshgrid((np.arange(w * ss) + 0.5) / ss - 0.5, (np.arange(h * ss) + 0.5) / ss - 0.5)
    d = Hi[2, 0] * X + Hi[2, 1] * Y + Hi[2, 2]
    u = (Hi[0, 0] * X + Hi[0, 1] * Y + Hi[0, 2]) / d
    v = (Hi[1, 0] * X + Hi[1, 1] * Y + Hi[1, 2]) / d
    inside = (u >= 0) & (u < cols + 1) & (v >= 0) & (v < rows + 1)
    dark = inside & ((np.floor(u) + np.floor(v)) % 2 == 0)
    lin = np.where(dark, 0.05, 0.9).astype(np.float32).reshape(h, ss, w, ss).mean(axis=(1, 3))
    enc = cv2.GaussianBlur(lin, (0, 0), 0.8) ** (1 / 2.2 if encode else 1.0)
    img = lo + (hi - lo) * enc + np.random.default_rng(seed).normal(0, noise, enc.shape)
    truth = cv2.perspectiveTransform(
        np.mgrid[1 : cols + 1, 1 : rows + 1].T.reshape(-1, 1, 2).astype(np.float64), H
    )
    return np.clip(np.round(img), 0, 65535).astype(np.uint16), truth.reshape(-1, 2)


def _rms(found, truth) -> float:
    c = found.corners
    if np.linalg.norm(c[0] - truth[0]) > np.linalg.norm(c[0] - truth[-1]):
        c = c[::-1]
    return float(np.sqrt(np.mean(np.sum((c - truth) ** 2, axis=1))))


@pytest.mark.parametrize(
    "lo, hi, noise",
    [
        (30000, 30400, 1.0),  # 16-bit, 400 levels of contrast (1.6 levels once cut to 8 bits)
        (3000, 3040, 0.3),  # 12-bit data in a 16-bit file, 40 levels of contrast (old: 0.35 px)
    ],
)
def test_low_contrast_16bit_board_keeps_subpixel_accuracy(tmp_path, lo, hi, noise):
    img, truth = _render(lo, hi, noise)
    p = tmp_path / "board.png"
    assert cv2.imwrite(str(p), img)
    found = find_board(read_image(p), 9, 6)
    assert found is not None
    # 0.053 px measured (the same as a full-contrast 16-bit board: 0.042-0.053 px); refining
    # on an 8-bit copy scaled to the 99.9th percentile gave 0.36 px on the first board
    assert _rms(found, truth) < 0.1


def test_full_contrast_board_same_in_8_and_16_bits():
    img, truth = _render(0, 65535, 20.0)
    e16 = _rms(find_board(img, 9, 6), truth)
    e8 = _rms(find_board((img >> 8).astype(np.uint8), 9, 6), truth)
    assert e16 < 0.08 and abs(e16 - e8) < 0.02


def test_raw_board_is_refined_as_linear(tmp_path):
    """A DNG is read in linear light and its corners refined without a second linearisation."""
    pytest.importorskip("rawpy")
    from bctscan.calib._stereo import _detect
    from tests.fixtures_raw import write_dng

    lin, truth = _render(100, 3900, 1.0, encode=False)
    p = tmp_path / "board.dng"
    write_dng(p, lin)  # a grey board: every Bayer site sees the same light
    found, size = _detect(p, 9, 6, None)
    assert size == (640, 480) and found is not None
    # 0.042 px; raising the linear values to 2.2 once more (as for a JPEG) gives 0.062 px
    again = find_board(read_image(p), 9, 6, encoded=True)
    assert _rms(found, truth) < 0.05 and _rms(found, truth) < 0.8 * _rms(again, truth)
