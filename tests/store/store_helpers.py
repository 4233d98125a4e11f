"""Helpers shared by the store tests (imported via the folder conftest's sys.path entry)."""

from __future__ import annotations

import time
import uuid

from bctscan.rig._rig import StereoShot
from bctscan.rig.devices import Frame
from bctscan.rig.profile import RigProfile

PG_ENV = "BCTSCAN_TEST_POSTGRES_URL"
PASSWORD = "correct horse battery"
_PROFILE = RigProfile()


def fake_shot(i: int = 0, size: int = 3000, side: bool = False) -> StereoShot:
    """A stereo shot with small fake JPEG bytes (distinct per ``i``)."""
    now = time.time()

    def frame(tag: str, dt: float) -> Frame:
        body = (f"{tag}-{i}-{uuid.uuid4().hex}".encode() * (size // 40 + 1))[:size]
        return Frame(b"\xff\xd8" + body + b"\xff\xd9", ".jpg", now + dt, f"SER-{tag}", exposure_s=0.01, iso=200)

    return StereoShot(frame("L", 0.0), frame("R", 0.002), frame("S", 0.05) if side else None, 0.002)


