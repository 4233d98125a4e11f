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
    # 60 degrees between the camera axes, twice the convergence of any clinic rig: the far
    # sides of the breasts are seen at grazing angles (74% covered today)
    "toe-in-30": 0.65,
}


@pytest.mark.parametrize("name", list(CASES))
def test_case_has_no_wrong_surface(name):
    from tests.fixtures_sim import cached_capture

    cap = cached_capture(CASES[name], 0, 0.5, calibration=False)
    r = run_case(name, cap)
    print(f"\n{name}: {r}")
    if r.refused:
        assert name in MAY_REFUSE, f"{name} refused: {r.refused}"
        assert MAY_REFUSE[name] in r.refused
        return
    assert r.n_gross == 0, (
        f"{name}: {r.n_gross} vertices more than 5 mm off (max {r.max_mm:.1f} mm)"
    )
    floor = LOW_COVERAGE.get(name, 0.5)
    assert r.coverage > floor, (
        f"{name}: only {100 * r.coverage:.0f}% of the visible surface covered"
    )


def test_a_slide_made_by_another_tool():
    """A slide drawn with plain numpy, not ``bctscan pattern``: period 14 px, 43% white, the
    landmark a black gap of 36 px at 40% of the width (the rules of docs/slides.md).
    Projected by the virtual rig's sampled-slide path and reconstructed with no parameter
    changed: no vertex more than 5 mm off, the breast region covered."""
    import numpy as np

    from bctscan.assess import surface_accuracy
    from bctscan.recon import reconstruct
    from bctscan.sim import World, ground_truth, named_scene, true_calibration

    world = World(named_scene("default"), 0, 0.5)
    spec = world.rig.projector.spec
    cols = np.arange(spec.width)
    white = (cols % 14) < 6
    lm = int(0.4 * spec.width) // 14 * 14
    white[lm : lm + 14 + 6] = (
        False  # two white stripes left out: one black gap of 36 px (2.6 periods)
    )
    slide = np.repeat((white * 255).astype(np.uint8)[None, :], spec.height, axis=0)
    left, right = world.render("left", slide), world.render("right", slide)
    rec = reconstruct(left, right, true_calibration(world))
    acc = surface_accuracy(rec.vertices, ground_truth(world))
    print(
        f"\nanother tool's slide: ROI mean {acc.mean_roi:.3f} mm, max {acc.max:.2f} mm, "
        f"coverage {acc.coverage:.1%} (ROI {acc.coverage_roi:.1%})"
    )
    assert acc.n_gross == 0, f"{acc.n_gross} vertices more than 5 mm off"
    assert acc.coverage_roi > 0.8 and acc.mean_roi < 0.2
