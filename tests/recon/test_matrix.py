"""The robustness matrix (rooms, rigs, slides, sensors, subjects) at half size: on every case,
no vertex more than 5 mm off the true surface, or a clear refusal.

The full-size table is ``.venv/bin/python bench/bench_matrix.py``; this runs the same cases at
1504x1000 (renders cached like the other scenes).
"""

from __future__ import annotations

import pytest

from bctscan.matrix import run_case
from bctscan.sim import matrix_cases

pytestmark = pytest.mark.slow

CASES = matrix_cases()

#: Cases the pipeline may refuse today, each with the words its refusal must contain.
#: Anything else refused is a failure, and so is a wrong surface anywhere.
MAY_REFUSE: dict[str, str] = {}

#: Cases known to cover less than half the visible surface today, with the share they must keep.
LOW_COVERAGE: dict[str, float] = {
    # 60 degrees between the camera axes on a 1.5 m baseline, twice the convergence of any
    # clinic rig: the stripes are found on a bit more than half of the surface
    "toe-in-30": 0.45,
}


@pytest.mark.parametrize("name", list(CASES))
def test_case_has_no_wrong_surface(name):
    from fixtures_sim import cached_capture

    cap = cached_capture(CASES[name], 0, 0.5, calibration=False)
    r = run_case(name, cap)
    print(f"\n{name}: {r}")
    if r.refused:
        assert name in MAY_REFUSE, f"{name} refused: {r.refused}"
        assert MAY_REFUSE[name] in r.refused
        return
    assert r.n_gross == 0, f"{name}: {r.n_gross} vertices more than 5 mm off (max {r.max_mm:.1f} mm)"
    floor = LOW_COVERAGE.get(name, 0.5)
    assert r.coverage > floor, f"{name}: only {100 * r.coverage:.0f}% of the visible surface covered"
