"""Camera RAW test files written from known sensor values (no real RAW files here)."""

from __future__ import annotations

import numpy as np
import pytest


def write_dng(path, cfa: np.ndarray, white: int = 4095) -> None:
    """Write a minimal uncompressed Bayer (RGGB) DNG that LibRaw reads.

    ``cfa``: (H, W) uint16 sensor values (0..``white``), one per photosite; identity colour
    matrix, neutral white balance, black level 0. Skips the test without ``tifffile``.
    """
    tifffile = pytest.importorskip("tifffile")
    cm = [1, 1, 0, 1, 0, 1, 0, 1, 1, 1, 0, 1, 0, 1, 0, 1, 1, 1]  # identity ColorMatrix1
    tags = [
        (33421, "H", 2, (2, 2), False),
        (33422, "B", 4, (0, 1, 1, 2), False),
        (50706, "B", 4, (1, 4, 0, 0), False),
        (50707, "B", 4, (1, 1, 0, 0), False),
        (50708, "s", 0, "test camera", False),
        (50717, "I", 1, white, False),
        (50714, "H", 1, 0, False),
        (50721, "2i", 9, cm, False),
        (50778, "H", 1, 21, False),
        (50728, "2I", 3, (1, 1, 1, 1, 1, 1), False),
    ]
    tifffile.imwrite(path, cfa, photometric=32803, extratags=tags, subfiletype=0)
