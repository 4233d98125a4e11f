"""On the live result screen nothing is stored yet: landmarks corrected there and a visit
report asked for there wait for Accept, then are stored with the visit / written."""

from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = [pytest.mark.gui, pytest.mark.slow]


def test_landmarks_and_report_asked_before_accept_follow_the_saved_scan(
    app, qtbot, settings, calib_file, error_sink, tmp_path
):
    from bctscan.assess import detect_landmarks
    from bctscan.store import Study
    from bctscan_ui.main_window import MainWindow

    settings.calibration = str(calib_file)
    win = MainWindow(settings)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=120000)
    win.login("nurse.kim", "kim-pass-1")
    panel = win.patient_panel
    panel.id_edit.setText("BCT-0042")
    panel.find_button.click()
    panel.kind_combo.setCurrentIndex(panel.kind_combo.findData("follow-up"))
    panel.new_visit_button.click()
    panel.start_button.click()
    stages: list[str] = []
    win.stage_changed.connect(stages.append)
    qtbot.waitUntil(win.capture_page.capture_button.isEnabled, timeout=60000)
    win.capture_page.capture_button.click()
    qtbot.waitUntil(lambda: "result" in stages or "failed" in stages, timeout=300000)
    assert "failed" not in stages, error_sink.shown
    view = win.result_view
    assert view.study is None and view.study_id == "BCT-0042"  # a DICOM export names the study ID

    lm = detect_landmarks(win.recon.vertices, win.recon.faces).as_dict()
    view.landmark_panel.save_requested.emit(lm)  # Save landmarks, before the scan is stored
    assert "when you accept" in view.landmark_panel.status.text()
    report = tmp_path / "visit.pdf"
    view.write_report(str(report))
    assert "when you accept and save" in view.summary.text()
    assert not report.exists()
    with Study.open(settings.study) as st:  # nothing stored before Accept
        st.login("nurse.kim", "kim-pass-1")
        (v,) = st.visits(st.find_patient("BCT-0042"))
        assert st.captures(v) == [] and st.visit_landmarks(v) is None

    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    view.accept_button.click()
    qtbot.waitUntil(lambda: "saved" in stages or bool(error_sink.shown), timeout=120000)
    qtbot.waitUntil(lambda: report.exists() or bool(error_sink.shown), timeout=300000)
    assert error_sink.shown == []
    assert report.read_bytes().startswith(b"%PDF")
    qtbot.waitUntil(lambda: "Visit report written" in panel.message.text(), timeout=5000)
    win.close()
    with Study.open(settings.study) as st:
        st.login("nurse.kim", "kim-pass-1")
        (v,) = st.visits(st.find_patient("BCT-0042"))
        (c,) = st.captures(v)
        (r,) = st.reconstructions(c)
        stored = st.visit_landmarks(v)
        assert stored["placed_by"] == "nurse.kim" and stored["reconstruction_id"] == r.id
        assert Path(str(report)).stat().st_size > 10_000
