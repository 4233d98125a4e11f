"""The local-change verdict's patch area (cm^2) on a sheet of known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.assess._followup import LOCAL_AREA_CM2, SideChange, largest_patch_cm2


def _sheet(step=1.0, n=101):
    xs = np.arange(n) * step
    X, Y = np.meshgrid(xs, xs)
    v = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
    )
    return v, np.concatenate([np.stack([a, b, c], 1), np.stack([b, d, c], 1)])


def test_largest_patch_is_the_biggest_connected_one():
    v, f = _sheet()
    big = (v[:, 0] >= 10) & (v[:, 0] <= 30) & (v[:, 1] >= 10) & (v[:, 1] <= 30)  # 20 x 20 mm
    small = (v[:, 0] >= 60) & (v[:, 0] <= 65) & (v[:, 1] >= 60) & (v[:, 1] <= 65)  # 5 x 5 mm
    speckle = np.zeros(len(v), bool)
    speckle[::97] = True  # scattered single vertices: no patch
    got = largest_patch_cm2(v, f, big | small | speckle)
    # the vertex areas of a closed 20 x 20 mm block of the sheet: 4 cm^2 less half its rim
    assert got == pytest.approx(4.0, rel=0.06)
    assert largest_patch_cm2(v, f, small | speckle) == pytest.approx(0.25, rel=0.25)
    assert largest_patch_cm2(v, f, speckle) == 0.0


def test_a_local_change_is_a_change_even_with_a_small_95th_percentile():
    c = SideChange(
        "left", 650.0, 643.0, -0.05, -4.2, 0.3, -1.6, 0.25, 0.3, 7000, largest_patch_cm2=2.5
    )
    assert c.p95_abs_mm < 0.5 and c.local_change and not c.surface_within_error
    assert (
        c.as_dict()["local_verdict"] == "local change"
        and c.as_dict()["surface_verdict"] == "changed"
    )
    quiet = SideChange(
        "right", 690.0, 690.3, 0.0, -2.8, 2.9, -0.5, 0.3, 0.3, 7000, largest_patch_cm2=0.5
    )
    assert quiet.largest_patch_cm2 < LOCAL_AREA_CM2 and quiet.surface_within_error
