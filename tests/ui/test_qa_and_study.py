"""The quality checks' plain words, and the study adapter's save / previous-visit lookup."""

from __future__ import annotations

import numpy as np
import pytest


def test_quality_checks_pass_on_a_good_virtual_shot(sim_small):
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder

    cf = CaptureFolder(sim_small)
    qa = check_pair(cf.read("left"), cf.read("right"), cf.skew_s)
    assert qa.ok, [(c.key, c.text) for c in qa.failed()]
    assert [c.key for c in qa.checks] == ["exposure", "stripes", "landmark", "timing", "framing"]


def test_quality_checks_say_what_is_wrong_in_plain_words(sim_small):
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder

    left = CaptureFolder(sim_small).read("left")
    dark = np.full_like(left, 6)
    qa = check_pair(dark, dark, 0.2)
    failed = {c.key: c for c in qa.failed()}
    assert set(failed) == {"exposure", "stripes", "landmark", "timing", "framing"}
    assert failed["exposure"].text == "Too dark (both pictures)."
    assert "200 ms apart" in failed["timing"].text
    assert all(c.fix for c in failed.values())
    white = np.full_like(left, 255)
    qa = check_pair(white, left, 0.0)
    failed = {c.key: c for c in qa.failed()}
    assert failed["exposure"].text.startswith("Too bright (left picture")
    assert "left picture" in failed["stripes"].text
    assert "timing" not in failed
    # the torso running off the side of the frame
    cut = np.roll(left, left.shape[1] // 2, axis=1)
    qa = check_pair(cut, cut, 0.0)
    framing = next(c for c in qa.checks if c.key == "framing")
    assert not framing.ok and "runs off the side" in framing.text, framing


@pytest.mark.slow
def test_study_adapter_saves_and_finds_the_previous_visits_surface(
    app, study_path, sim_small, calib_small
):
    from bctscan.rig import CaptureFolder
    from bctscan_ui.processing import compare, reconstruct_shot
    from bctscan_ui.study import StudyAdapter

    cf = CaptureFolder(sim_small)
    left, right = cf.read("left"), cf.read("right")
    out = reconstruct_shot(left, right, calib_small)
    st = StudyAdapter.open(str(study_path))
    try:
        st.login("nurse.kim", "kim-pass-1")
        p, created = st.find_or_create_patient("BCT-0100")
        assert created and st.find_or_create_patient("BCT-0100")[1] is False
        v1 = st.create_visit(p, "pre-op", "2026-01-10")
        assert st.previous_surface(p, v1) is None
        cal_path = study_path.parent / "cal.json"
        calib_small.save(cal_path)
        saved = st.save_result(
            p, v1, cf, {"ok": True}, out.recon, str(cal_path), metrics=out.metrics
        )
        assert saved.capture_id and saved.reconstruction_id
        v2 = st.create_visit(p, "post-op", "2026-03-01")
        assert [v.captures for v in st.visits(p)] == [1, 0]
        prev = st.previous_surface(p, v2)
        assert prev is not None and prev[2] == "Pre-op 2026-01-10"
        assert len(prev[0]) == len(out.recon.vertices)
        cmp = compare(out.recon.vertices, out.recon.faces, previous=prev)
        assert cmp.maps[0].name == "Change since Pre-op 2026-01-10"
        assert np.nanmax(np.abs(cmp.maps[0].values)) < 1.0  # same surface: no change
        assert "Change since" in cmp.summary
    finally:
        st.close()
