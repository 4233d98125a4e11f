"""Coverage from the contour error's valid rows, and snapping a picked point to a vertex."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.assess import ContourError, VertexSnap, breast_coverage, height_coverage
from bctscan.errors import InputError


def _error(valid, in_roi) -> ContourError:
    n = len(valid)
    z = np.zeros(n)
    return ContourError(
        "true surface",
        np.arange(n),
        z,
        z,
        z,
        z,
        z + 1.0,
        np.asarray(in_roi, bool),
        np.asarray(valid, bool),
        None,
        n,
        0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    )


def test_coverage_counts_valid_rows_overall_and_in_the_breast_region():
    err = _error([0, 1, 1, 1, 0, 1, 1, 0], [0, 0, 1, 1, 1, 1, 0, 0])
    assert height_coverage(err) == pytest.approx(5 / 8)
    assert breast_coverage(err) == pytest.approx(3 / 4)
    assert breast_coverage(_error([1, 1], [0, 0])) is None  # no breast region known
    assert breast_coverage(None) is None
    assert height_coverage(_error([], [])) == 0.0


def test_a_picked_point_snaps_to_the_closest_vertex():
    v = np.array([[0.0, 0.0, 500.0], [10.0, 0.0, 500.0], [0.0, 10.0, 505.0]])
    snap = VertexSnap(v)
    got = snap.snap([8.0, 1.0, 499.0])
    assert np.array_equal(got, v[1])
    got[0] = -1.0  # a copy: the surface is untouched
    assert v[1, 0] == 10.0
    with pytest.raises(InputError):
        VertexSnap(np.array([[0.0, np.nan, 1.0]]))
