"""Measure and follow-up on real reconstructions of half-size virtual captures (slow: renders)."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.assess import LANDMARK_NAMES, detect_landmarks, followup, measure_torso
from tests.fixtures_sim import cached_capture

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def visits(tmp_path_factory):
    pytest.importorskip("embreex")
    import bctscan.sim as sim
    from bctscan.recon import reconstruct_files
    from bctscan.sim import DefectParams, named_scene

    base = named_scene("default")
    pose = {"pose_yaw_deg": 2.0, "pose_offset_mm": (8.0, -5.0, 12.0)}

    def cfg(scale=1.0, depth=8.0, position=(30.0, 25.0), **p):
        dent = DefectParams(side="left", depth_mm=depth, radius_mm=28.0, position_mm=position)
        mp = base.mannequin.model_copy(
            update={
                "defect": dent if depth > 0 else None,
                "left": base.mannequin.left.model_copy(
                    update={"projection_mm": base.mannequin.left.projection_mm * scale}
                ),
            }
        )
        return base.model_copy(update={"mannequin": mp, **p})

    out = {}
    for name, c, seed in (
        ("first", cfg(), 3),
        ("same", cfg(**pose), 6),
        ("bigger", cfg(1.05, **pose), 5),
        ("deeper", cfg(depth=13.0, **pose), 7),
        ("no_dent", cfg(depth=0.0), 3),
        # upper inner quadrant: in view of both cameras (the default dent, upper outer, runs
        # into the breast's side, which a front pair does not see)
        ("dent_in", cfg(position=(-20.0, 20.0)), 3),
    ):
        cap = cached_capture(c, seed, 0.5, calibration=False)  # rendered once per renderer
        r = reconstruct_files(cap / "left.jpg", cap / "right.jpg", sim.true_calibration(cap))
        out[name] = (
            r.vertices,
            r.faces,
            sim.load_truth(cap),
            detect_landmarks(r.vertices, r.faces),
        )
    return out


def test_landmarks_and_measures_on_a_reconstruction(visits):
    v, f, truth, lm = visits["first"]
    err = {k: float(np.linalg.norm(lm[k] - truth.landmarks[k])) for k in LANDMARK_NAMES}
    assert err["sternal_notch"] < 6.0, err
    # the dark areola's hole, its centre put back on the dome (the 4 mm nipple is not seen)
    assert err["nipple_left"] < 5.5 and err["nipple_right"] < 5.5, err
    # the folds are hidden under the breasts: estimated below the middle of the breast's base
    # along the chest wall, in the middle of the band the cameras do not see (2.4 / 3.7 mm off
    # here; 5.6 / 6.8 mm with the middle across the image, 13-35 mm with the chest wall's
    # lowest top), and said so
    assert err["imf_left"] < 5.0 and err["imf_right"] < 5.0, err
    assert max(err.values()) < 6.0, err
    assert set(lm.unsure) == {"imf_left", "imf_right"}, lm.unsure
    assert "hidden under the breast" in lm.unsure["imf_left"]
    assert abs(lm.midline.height(truth.landmarks["sternal_notch"][None])[0]) < 4.0
    m = measure_torso(v, f, lm)
    # a front view misses the breasts' sides: less than the closed truth, but not by half
    mt = measure_torso(truth.vertices, truth.faces, detect_landmarks(truth.vertices, truth.faces))
    for s in ("left", "right"):
        # the front height field, its gaps filled: within 6 % of the truth mesh's (was 30-35 % low)
        assert m.volume_ml[s] == pytest.approx(mt.volume_ml[s], rel=0.06)
        assert m.coverage[s] > 0.5
    assert m.asymmetry_mean_mm < 3.0
    # along the skin, against a tape laid between the true landmarks on the true surface
    from bctscan.assess._measures import surface_distance

    for s in ("left", "right"):
        tape = surface_distance(
            truth.vertices,
            truth.faces,
            truth.landmarks["sternal_notch"],
            truth.landmarks[f"nipple_{s}"],
            lm.anterior_axis,
        )
        assert m.distances_mm["sternal_notch_to_nipple_surface"][s] == pytest.approx(tape, abs=8.0)
        assert (
            m.distances_mm["sternal_notch_to_nipple_surface"][s]
            > m.distances_mm["sternal_notch_to_nipple"][s]
        )
        tape = surface_distance(
            truth.vertices,
            truth.faces,
            truth.landmarks[f"nipple_{s}"],
            truth.landmarks[f"imf_{s}"],
            lm.anterior_axis,
        )
        assert m.distances_mm["nipple_to_fold_surface"][s] == pytest.approx(tape, abs=8.0)


def test_landmarks_on_every_visit(visits):
    """Bigger, dented, moved: each hidden fold within 6 mm of the generator's (5.5 mm at worst
    here; 8.6 mm with the base's middle taken across the image instead of along the chest),
    the notch within 5 mm (4.3 mm at worst)."""
    for name, (_, _, truth, lm) in visits.items():
        for s in ("left", "right"):
            err = float(np.linalg.norm(lm[f"imf_{s}"] - truth.landmarks[f"imf_{s}"]))
            assert err < 6.0, (name, s, err)
            assert f"imf_{s}" in lm.unsure
        err = float(np.linalg.norm(lm["sternal_notch"] - truth.landmarks["sternal_notch"]))
        assert err < 5.0, (name, err)


def test_volume_repeats_within_2_percent(visits):
    """The same torso captured twice (other noise, turned 2 degrees, moved 15 mm), each on its
    own landmarks."""
    a, same = visits["first"], visits["same"]
    ma, ms = measure_torso(a[0], a[1], a[3]), measure_torso(same[0], same[1], same[3])
    for s in ("left", "right"):
        assert ms.volume_ml[s] == pytest.approx(ma.volume_ml[s], rel=0.02), (
            s,
            ma.volume_ml,
            ms.volume_ml,
        )


def test_followup_on_reconstructions(visits):
    a, same, bigger = visits["first"], visits["same"], visits["bigger"]
    r0 = followup(
        a[0],
        a[1],
        same[0],
        same[1],
        landmarks_previous=a[3],
        landmarks_current=same[3],
        treated="left",
    )
    assert r0.stable_rms_mm < 0.3
    for s in ("left", "right"):
        assert r0.sides[s].volume_within_error and r0.sides[s].surface_within_error
    r1 = followup(
        a[0],
        a[1],
        bigger[0],
        bigger[1],
        landmarks_previous=a[3],
        landmarks_current=bigger[3],
        treated="left",
    )
    left = r1.sides["left"]
    true_ml = (bigger[2].trimesh().volume - a[2].trimesh().volume) / 1000.0  # +30 ml, closed meshes
    # the change cell by cell over the skin both visits show, the rest of the outline filled
    # from it: +31.0 ml for +30.3 ml (within 2 % of the breast volume: the target)
    assert not left.volume_within_error
    assert left.volume_change_ml == pytest.approx(true_ml, abs=0.02 * left.volume_previous_ml)
    assert left.volume_change_ml == pytest.approx(true_ml, rel=0.1)
    assert not left.surface_within_error and left.p99_mm > 2.0
    assert r1.sides["right"].volume_within_error and r1.sides["right"].surface_within_error


def test_defect_deepened_by_5mm_on_reconstructions(visits):
    a, deeper = visits["first"], visits["deeper"]
    r = followup(
        a[0],
        a[1],
        deeper[0],
        deeper[1],
        landmarks_previous=a[3],
        landmarks_current=deeper[3],
        treated="left",
    )
    left = r.sides["left"]
    true_ml = (
        deeper[2].trimesh().volume - a[2].trimesh().volume
    ) / 1000.0  # -7.1 ml, closed meshes
    assert left.volume_change_ml == pytest.approx(true_ml, abs=0.02 * left.volume_previous_ml)
    # measured -8.2 ml, but only -1.1 ml of it on skin both scans show: the dent's deepening
    # is mostly in the breast's side, which the front pair does not see (filled in there)
    assert left.estimated_share > 0.5
    # the deepening moves too little skin to lift the 95th percentile, but it is one patch:
    # a local change (2.5 cm2 measured; an unchanged torso's largest patch is 0.5 cm2)
    assert left.local_change and not left.surface_within_error
    assert left.p1_mm < -1.0  # unchanged: -0.5 mm
    right = r.sides["right"]
    assert right.volume_within_error and right.surface_within_error


def _dent_volume_change(visits, name):
    before, after = visits["no_dent"], visits[name]
    r = followup(
        before[0],
        before[1],
        after[0],
        after[1],
        landmarks_previous=before[3],
        landmarks_current=after[3],
        treated="left",
    )
    true_ml = (after[2].trimesh().volume - before[2].trimesh().volume) / 1000.0
    return r, r.sides["left"], true_ml


def test_lumpectomy_defect_in_view_within_10_percent(visits):
    """Before and after a lumpectomy (same pose): the defect's volume (-9.05 ml, closed meshes)
    from the follow-up, measured over skin both scans show."""
    _, left, true_ml = _dent_volume_change(visits, "dent_in")
    assert true_ml < -5.0
    assert left.volume_change_ml == pytest.approx(true_ml, rel=0.10)  # measured -9.15 ml
    assert not left.volume_estimated and left.estimated_share < 0.25
    assert "estimate" not in left.as_dict()["volume_verdict"]


def test_defect_running_into_unscanned_skin_is_called_an_estimate(visits):
    """The default dent (upper outer quadrant) lies mostly in the breast's side, which the
    front pair does not see: the volume change is filled in there, and the result says so
    rather than passing the fill off as a measurement."""
    r, left, true_ml = _dent_volume_change(visits, "first")
    assert left.volume_estimated and left.estimated_share > 0.5  # 73 % measured
    seen = left.volume_change_seen_ml
    assert seen is not None and true_ml < seen < 0.0  # the part seen: -4.8 of -11.7 ml
    d = left.as_dict()
    assert d["volume_verdict"] == "changed (estimate: partly in unscanned skin)"
    assert d["volume_change_seen_ml"] == pytest.approx(seen, abs=0.01)
    assert "left volume: an estimate" in r.format()
