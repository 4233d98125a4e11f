"""The visit history: a patient's visits with their numbers, and an earlier visit's stored result
on the result screen, read only (Report and Export work, nothing to accept); a damaged or too
new result is a dialog, never a traceback. A real SQLite study, visits stored as the app
stores them (a virtual capture folder, a surface, landmarks saved with the visit)."""

from __future__ import annotations

import datetime as dt
import json
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tests.virtual_torso import camera_torso

pytestmark = pytest.mark.gui
NURSE, PASSWORD = "nurse.kim", "kim-pass-1"


def _no_rig(settings, projector):
    from bctscan_ui.rigs import RigHandle

    return RigHandle(None, "none", problems=["no rig in this test"])


def _capture_copy(src: Path, dest: Path, n: int) -> Path:
    """A copy of a capture folder that the study takes as another capture (its own meta)."""
    shutil.copytree(src, dest)
    meta = json.loads((dest / "capture.json").read_text())
    meta.setdefault("meta", {})["copy"] = n
    (dest / "capture.json").write_text(json.dumps(meta))
    return dest


def _scaled(v, lm_doc, s: float):
    """The torso and its landmarks scaled by ``s`` about the torso's centre (a smaller breast
    volume at the earlier visit)."""
    c = v.mean(axis=0)
    doc = json.loads(json.dumps(lm_doc))
    for d in doc["landmarks"].values():
        d["position_mm"] = (c + s * (np.asarray(d["position_mm"]) - c)).tolist()
    doc["midline"]["point_mm"] = (c + s * (np.asarray(doc["midline"]["point_mm"]) - c)).tolist()
    return c + s * (v - c), doc


def _store_visit(st, patient, kind, date, folder, v, f, lm_doc=None, *, code_version=None):
    from bctscan.recon import ply_bytes

    visit = st.add_visit(patient, kind, date)
    if code_version is None:
        result = SimpleNamespace(params={}, timings={}, qa={}, vertices=v, faces=f)
        rec = st.accept_result(visit, folder, ply_bytes(v, f), result).reconstruction
    else:  # a result as a later bctscan would have stored it
        cap = st.add_capture(visit, folder=folder)
        rec = st.add_reconstruction(cap, ply_bytes(v, f), params={}, code_version=code_version)
    if lm_doc is not None:
        st.save_visit_landmarks(visit, lm_doc, reconstruction=rec.id)
    return visit, rec


def _study(loc: Path):
    from tests.ui.conftest import new_study

    st = new_study(loc)
    st.add_operator("admin", "admin-pass-1", "admin")
    st.login("admin", "admin-pass-1")
    st.add_operator(NURSE, PASSWORD, "nurse")
    st.logout()
    st.login(NURSE, PASSWORD)
    return st


def _window(qtbot, settings, loc: Path, rig_opener=_no_rig):
    from bctscan_ui.main_window import MainWindow

    settings.study = str(loc)
    win = MainWindow(settings, rig_opener=rig_opener)
    qtbot.addWidget(win)
    win.resize(1280, 800)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=120000)
    win.login(NURSE, PASSWORD)
    panel = win.patient_panel
    panel.id_edit.setText("BCT-0042")
    panel.find_button.click()
    return win, panel


@pytest.fixture(scope="module")
def torsos():
    """Two visits' surfaces: the earlier one 4% smaller, each with its landmarks."""
    from bctscan.assess import detect_landmarks
    from bctscan.sim import named_scene

    v, f, _, _ = camera_torso(named_scene("default"), n_around=200, n_rows=120)
    lm = detect_landmarks(v, f).as_dict()
    v_old, lm_old = _scaled(v, lm, 0.96)
    return (v_old, f, lm_old), (v, f, lm)


@pytest.mark.slow
def test_an_earlier_visit_opens_read_only_with_its_numbers_and_its_report(
    app, qtbot, settings, calib_file, sim_small, torsos, tmp_path, error_sink, screenshot
):
    from bctscan.assess import Landmarks, measure_torso
    from bctscan.store import Study
    from bctscan_ui.study import mesh_from_ply
    from bctscan_ui.window_common import PATIENT, RESULT

    loc = tmp_path / "visits"
    (v_old, f, lm_old), (v_new, _, lm_new) = torsos
    with _study(loc) as st:
        p = st.find_or_create_patient("BCT-0042")
        old, rec_old = _store_visit(
            st,
            p,
            "pre-op",
            dt.date(2026, 3, 2),
            _capture_copy(sim_small, tmp_path / "c1", 1),
            v_old,
            f,
            lm_old,
        )
        _store_visit(
            st,
            p,
            "follow-up",
            dt.date(2026, 9, 14),
            _capture_copy(sim_small, tmp_path / "c2", 2),
            v_new,
            f,
            lm_new,
        )
        # what the study holds for the earlier visit, measured as the library measures it
        sv, sf = mesh_from_ply(st.mesh_bytes(rec_old))
        stored_lm = Landmarks.from_dict(st.visit_landmarks(old)["landmarks"])
    expected = measure_torso(sv, sf, stored_lm).as_dict()

    settings.calibration = str(calib_file)
    win, panel = _window(qtbot, settings, loc, rig_opener=None)  # the virtual rig, ready
    table = panel.visit_list
    assert table.count() == 2
    assert [table.topLevelItem(i).text(5) for i in range(2)] == [NURSE, NURSE]
    assert table.topLevelItem(0).text(6) == "scanned, result stored"
    # both rows get their numbers (measured in the background, newest first)
    qtbot.waitUntil(
        lambda: all(table.topLevelItem(i).text(4) for i in range(2)) or bool(error_sink.shown),
        timeout=600000,
    )
    assert error_sink.shown == []
    row = [table.topLevelItem(0).text(c) for c in (2, 3, 4)]
    assert row == [
        f"{expected['volume_ml']['right']:.0f} ml",
        f"{expected['volume_ml']['left']:.0f} ml",
        f"{expected['volume_ratio']:.2f}",
    ]
    assert table.topLevelItem(1).text(3) != row[1]  # the later, larger torso
    table.setCurrentRow(0)
    assert panel.open_button.isEnabled()
    screenshot(win, "visit-history")

    stages: list[str] = []
    win.stage_changed.connect(stages.append)
    panel.open_button.click()
    qtbot.waitUntil(lambda: "stored" in stages or bool(error_sink.shown), timeout=300000)
    assert error_sink.shown == []
    view = win.result_view
    assert win.stack.currentIndex() == RESULT and view.stored
    assert "Pre-op 2026-03-02" in view.title.text() and NURSE in view.summary.text()
    assert not view.accept_button.isVisible() and not view.retake_button.isVisible()
    assert view.back_button.isVisible()
    assert view.data.vertices.shape == sv.shape and np.allclose(view.data.vertices, sv)
    assert view.map_combo.count() >= 1 and view.contour.canvas is not None
    # the measures on screen are the stored result's (kept from the list: no second wait)
    qtbot.waitUntil(lambda: bool(view.measures.values), timeout=60000)
    shown = view.measures.values
    assert shown["volume_left_ml"] == expected["volume_ml"]["left"]
    assert shown["volume_right_ml"] == expected["volume_ml"]["right"]
    assert shown["volume_ratio"] == expected["volume_ratio"]
    assert shown["pbra"] == expected["pbra"]
    assert f"saved by {NURSE}" in view.measures.note.text()
    # landmarks: those saved with the visit, saved again straight into it
    assert view.landmark_panel._store[1] == old.id
    view.landmarks_button.setChecked(True)
    assert view.landmark_panel.editor.landmarks.source["nipple_left"] == "auto"
    screenshot(win, "visit-history-result")

    win.accept()  # Accept (and Enter) are not offered for a stored result
    report = tmp_path / "pre-op.pdf"
    with qtbot.waitSignal(view.report_written, timeout=600000) as sig:
        view.write_report(str(report))
    assert sig.args == [str(report)]
    assert report.read_bytes().startswith(b"%PDF") and report.stat().st_size > 10_000
    out = view.export_to(str(tmp_path / "pre-op.stl"))
    assert Path(out).stat().st_size > 1000
    assert error_sink.shown == []

    view.back_button.click()
    assert win.stack.currentIndex() == PATIENT and win.session.state == "visit"
    win.close()
    with Study.open(loc) as st:  # nothing was stored: one capture and one result per visit
        st.login(NURSE, PASSWORD)
        for v in st.visits(st.find_patient("BCT-0042")):
            (c,) = st.captures(v)
            assert len(st.reconstructions(c)) == 1


def test_a_damaged_or_newer_result_is_a_dialog(
    app, qtbot, settings, sim_small, tmp_path, error_sink
):
    from bctscan.sim import named_scene
    from bctscan_ui.window_common import PATIENT

    v, f, _, _ = camera_torso(named_scene("default"), n_around=40, n_rows=30)
    loc = tmp_path / "visits"
    with _study(loc) as st:
        p = st.find_or_create_patient("BCT-0042")
        _, damaged = _store_visit(
            st, p, "pre-op", dt.date(2026, 3, 2), _capture_copy(sim_small, tmp_path / "c1", 1), v, f
        )
        _store_visit(
            st,
            p,
            "follow-up",
            dt.date(2026, 9, 14),
            _capture_copy(sim_small, tmp_path / "c2", 2),
            v,
            f,
            code_version="99.0.0",
        )
    mesh = Path(damaged.mesh_path)
    os.chmod(mesh.parent, 0o755)
    os.chmod(mesh, 0o644)
    mesh.write_bytes(b"ply\nnot a mesh any more\n")

    win, panel = _window(qtbot, settings, loc)
    table = panel.visit_list
    # neither can be measured: said in its row
    qtbot.waitUntil(
        lambda: all(table.topLevelItem(i).text(2) == "not measured" for i in range(2)),
        timeout=120000,
    )
    for row, words in ((0, "checksum"), (1, "newer version")):
        error_sink.shown.clear()
        table.setCurrentRow(row)
        panel.open_button.click()
        qtbot.waitUntil(lambda: bool(error_sink.shown), timeout=60000)
        (shown,) = error_sink.shown
        assert shown.title == "The stored result could not be opened"
        assert words in shown.what, shown.what
        assert win.stack.currentIndex() == PATIENT and win.session.state == "visit"
        assert "could not be opened" in panel.message.text()
    win.close()
