"""The visit report from the study store: ``bctscan report --store S --visit ID`` on two virtual
visits (half-size captures: renders and reconstructions, slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.cli import main
from tests.fixtures_sim import cached_capture

pytestmark = pytest.mark.slow
PASSWORD = "correct horse battery"


@pytest.fixture(scope="module")
def visits(tmp_path_factory):
    pytest.importorskip("embreex")
    import bctscan.sim as sim
    from bctscan.sim import named_scene
    from bctscan.store import Study

    base = named_scene("default")
    first = cached_capture(base, seed=3, scale=0.5, calibration=False)
    moved = base.model_copy(update={"pose_yaw_deg": 2.0, "pose_offset_mm": (8.0, -5.0, 12.0)})
    second = cached_capture(moved, seed=6, scale=0.5, calibration=False)
    root = tmp_path_factory.mktemp("report")
    cal = root / "calibration.json"
    cal.write_text(json.dumps(sim.true_calibration(first).to_dict()))
    loc = root / "study"
    with Study.create(loc) as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        s.add_operator("nurse1", PASSWORD, "nurse")
        s.logout()
        s.login("nurse1", PASSWORD)
        p = s.find_or_create_patient("BCT-0042")
        v1 = s.add_visit(p, "post-op", "2026-06-20")
        v2 = s.add_visit(p, "follow-up", "2026-12-20")
        s.add_capture(v1, folder=first)
        s.add_capture(v2, folder=second)
        empty = s.add_visit(s.find_or_create_patient("BCT-0043"), "pre-op", "2026-12-01")
    return {
        "store": str(loc),
        "cal": str(cal),
        "v1": v1.id,
        "v2": v2.id,
        "empty": empty.id,
        "root": root,
    }


def _report(visits, monkeypatch, capsys, visit, *extra):
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    out = visits["root"] / f"{visit}.pdf"
    rc = main(
        [
            "report",
            "--store",
            visits["store"],
            "--user",
            "nurse1",
            "--visit",
            visit,
            "-o",
            str(out),
            "--json",
            *extra,
        ]
    )
    cap = capsys.readouterr()
    return rc, out, (json.loads(cap.out) if rc == 0 else cap.err)


def test_report_reconstructs_stores_and_compares(visits, monkeypatch, capsys):
    # first visit: no result yet -> reconstructed with the given calibration and stored
    rc, out, doc = _report(
        visits, monkeypatch, capsys, visits["v1"], "--calibration", visits["cal"]
    )
    assert rc == 0
    assert doc["reconstructed_now"] and doc["previous_visit"] is None and doc["change"] is None
    assert out.read_bytes()[:5] == b"%PDF-"
    vol = doc["measures"]["volume_ml"]
    # the default torso's breasts hold 660-700 ml on its closed truth mesh (front height field)
    for s in ("left", "right"):
        assert 600.0 < vol[s] < 720.0, vol
    # second visit (moved, other noise, unchanged torso): change against the first, within error
    png = visits["root"] / "v2.png"
    rc, out2, doc2 = _report(
        visits, monkeypatch, capsys, visits["v2"], "--calibration", visits["cal"], "--png", str(png)
    )
    assert rc == 0 and doc2["reconstructed_now"] and doc2["previous_visit"] == visits["v1"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    ch = doc2["change"]
    for s in ("left", "right"):
        assert ch[s]["volume_verdict"] == "within measurement error", ch[s]
        assert abs(ch[s]["distance_mm"]["mean_signed"]) < 0.5
    v2 = doc2["measures"]["volume_ml"]
    for s in ("left", "right"):
        assert v2[s] == pytest.approx(vol[s], rel=0.02)  # repeatability target
    # a second report reuses the stored result
    rc, _, doc3 = _report(visits, monkeypatch, capsys, visits["v2"])
    assert (
        rc == 0
        and not doc3["reconstructed_now"]
        and doc3["reconstruction"] == doc2["reconstruction"]
    )
    assert doc3["measures"]["volume_ml"] == v2


def test_report_uses_landmarks_stored_with_the_visit(visits, monkeypatch, capsys):
    from bctscan.assess import detect_landmarks
    from bctscan.clinic import stored_mesh
    from bctscan.store import Study
    from bctscan.store._landmarks import save_visit_landmarks, visit_landmarks

    with Study.open(visits["store"]) as s:
        s.login("nurse1", PASSWORD)
        cap = s.captures(visits["v1"])[-1]
        rec = s.reconstructions(cap)
        if not rec:
            pytest.skip("the first test stores the result")
        v, f = stored_mesh(s, rec[-1])
        lm = detect_landmarks(v, f)
        moved = lm.with_overrides({"nipple_left": lm["nipple_left"] + np.array([10.0, 0.0, 0.0])})
        save_visit_landmarks(s, visits["v1"], moved.as_dict(), reconstruction=rec[-1])
        got = visit_landmarks(s, visits["v1"])
        assert got["placed_by"] == "nurse1" and got["reconstruction_id"] == rec[-1].id
        s.logout()
        s.login("admin", PASSWORD)  # the audit log is the admins'
        events = [e for e in s.audit(entity_id=visits["v1"]) if e.action == "update"]
        assert (
            events
            and events[0].username == "nurse1"
            and events[0].detail.get("manual") == ["nipple_left"]
        )
    rc, _, doc = _report(visits, monkeypatch, capsys, visits["v1"])
    assert rc == 0 and doc["landmarks"] == "stored (placed by nurse1)"
    got_n = np.array(doc["measures"]["landmarks"]["nipple_left"])
    assert np.linalg.norm(got_n - (lm["nipple_left"] + [10.0, 0.0, 0.0])) < 1e-3
    # 10 mm further from the midline: the nipple-to-midline distance says so (mm)
    assert doc["measures"]["distances_mm"]["nipple_to_midline"]["left"] == pytest.approx(
        abs(moved.midline.height(moved["nipple_left"][None])[0]), abs=0.01
    )


def test_a_retake_without_a_result_leaves_the_visit_s_result(visits, monkeypatch, capsys):
    """The report shows what the app shows: a newer capture of the visit with no result yet
    (not reconstructed, or refused: here an 8 x 8 px pair) does not take the result's place."""
    from bctscan.rig._profile import RigProfile
    from bctscan.store import Study
    from tests.store.store_helpers import fake_shot

    with Study.open(visits["store"]) as s:
        s.login("nurse1", PASSWORD)
        shown = s.visit_result(visits["v2"])
        if shown is None:
            pytest.skip("the first test stores the result")
        retake = s.add_capture(visits["v2"], fake_shot(), RigProfile())
        assert s.captures(visits["v2"])[-1].id == retake.id and not s.reconstructions(retake)
        assert s.visit_result(visits["v2"])[1].id == shown[1].id
    rc, _, doc = _report(visits, monkeypatch, capsys, visits["v2"])
    assert rc == 0, doc
    assert doc["reconstruction"] == shown[1].id and not doc["reconstructed_now"]


def test_report_refusals(visits, monkeypatch, capsys):
    rc, _, err = _report(visits, monkeypatch, capsys, visits["empty"])
    assert rc == 3 and "no capture" in err
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    rc = main(
        [
            "report",
            "--store",
            visits["store"],
            "--user",
            "nurse1",
            "--visit",
            visits["v1"],
            "-o",
            "x.txt",
        ]
    )
    assert rc == 3 and ".pdf" in capsys.readouterr().err
