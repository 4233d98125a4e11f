"""Helpers shared by the store tests (``from tests.store.store_helpers import ...``)."""

from __future__ import annotations

import time
import uuid

from bctscan.rig._devices import Frame
from bctscan.rig._profile import RigProfile
from bctscan.rig._rig import StereoShot

PG_ENV = "BCTSCAN_TEST_POSTGRES_URL"
PASSWORD = "correct horse battery"
_PROFILE = RigProfile()


def _small_jpeg(text: bytes, size: int) -> bytes:
    """A real 8 x 8 noise JPEG (distinct every call), padded to about ``size`` bytes with a
    comment segment holding ``text``."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(int.from_bytes(uuid.uuid4().bytes[:8], "little"))
    ok, enc = cv2.imencode(".jpg", rng.integers(0, 256, (8, 8), dtype=np.uint8))
    data = enc.tobytes()
    pad = (text * (size // max(len(text), 1) + 1))[: min(max(size - len(data) - 4, 0), 65533)]
    com = b"\xff\xfe" + (len(pad) + 2).to_bytes(2, "big") + pad if pad else b""
    return data[:2] + com + data[2:]


def fake_shot(i: int = 0, size: int = 3000, side: bool = False) -> StereoShot:
    """A stereo shot with small JPEGs (distinct per call), about ``size`` bytes each."""
    now = time.time()

    def frame(tag: str, dt: float) -> Frame:
        data = _small_jpeg(f"{tag}-{i}-{uuid.uuid4().hex}".encode(), size)
        return Frame(data, ".jpg", now + dt, f"SER-{tag}", exposure_s=0.01, iso=200)

    return StereoShot(frame("L", 0.0), frame("R", 0.002), frame("S", 0.05) if side else None, 0.002)


def tiny_calibration(rms_px: float = 0.3):
    """A valid, made-up stereo calibration (640 x 480, 400 mm baseline) for store records."""
    import numpy as np

    from bctscan.calib import StereoCalibration

    eye = np.eye(3)
    return StereoCalibration(
        image_size=(640, 480),
        rms_px=rms_px,
        K1=eye * 500,
        D1=np.zeros(5),
        K2=eye * 500,
        D2=np.zeros(5),
        R=eye,
        T=np.array([-400.0, 0, 0]),
        R1=eye,
        R2=eye,
        P1=np.zeros((3, 4)),
        P2=np.zeros((3, 4)),
        Q=np.zeros((4, 4)),
    )
