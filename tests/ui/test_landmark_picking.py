"""Landmark correction on the result's 3D view: a real click on the VTK view places the chosen
landmark on the surface, Save stores it with the visit with who placed it; Export and Report."""

from __future__ import annotations

import numpy as np
import pytest

from tests.virtual_torso import camera_torso

pytestmark = pytest.mark.gui
PASSWORD = "correct horse battery"


@pytest.fixture(scope="module")
def torso():
    from bctscan.assess import detect_landmarks
    from bctscan.sim import named_scene

    v, f, truth, _ = camera_torso(named_scene("default"), n_around=200, n_rows=120)
    return v, f, truth, detect_landmarks(v, f)


def _screen_xy(plotter, point):
    """Display coordinates (VTK: origin bottom left, px) of a world point."""
    import vtk

    c = vtk.vtkCoordinate()
    c.SetCoordinateSystemToWorld()
    c.SetValue(*map(float, point))
    x, y = c.GetComputedDoubleDisplayValue(plotter.renderer)
    return x, y


def _view(qtbot, torso):
    from bctscan_ui.model import ResultData
    from bctscan_ui.result import ResultView

    v, f, _, lm = torso
    view = ResultView(with_buttons=False)
    qtbot.addWidget(view)
    view.resize(1000, 700)
    view.show()
    view.set_context(study_id="BCT-0042", landmarks=lm)
    view.set_result(ResultData(v, f, [], None, "", ""), "Result")
    qtbot.waitExposed(view)
    # the VTK widget takes its size once Qt has laid it out and painted it
    qtbot.waitUntil(lambda: view.mesh_view.plotter.window_size[0] > 100, timeout=5000)
    return view


def test_a_click_places_the_chosen_landmark_and_save_keeps_who(app, qtbot, torso, tmp_path):
    from bctscan.store import Study
    from bctscan.store._landmarks import visit_landmarks

    v, f, truth, lm = torso
    view = _view(qtbot, torso)
    view.landmarks_button.setChecked(True)
    panel = view.landmark_panel
    assert panel.isVisible() and panel.editor is not None
    assert panel.status.text() == "proposed from the surface"
    panel.which.setCurrentIndex(panel.which.findData("nipple_left"))
    panel.place_button.setChecked(True)
    pl = view.mesh_view.plotter
    pl.render()
    # aim at the true nipple, 12 mm off the proposed one's place if it were right
    target = truth["nipple_left"] + np.array([12.0, 0.0, 0.0])
    target = v[np.argmin(np.linalg.norm(v - target, axis=1))]
    x, y = _screen_xy(pl, target)
    pl.iren._mouse_left_button_click(int(round(x)), int(round(y)))
    qtbot.waitUntil(
        lambda: panel.editor.landmarks.source.get("nipple_left") == "manual", timeout=3000
    )
    got = panel.editor.landmarks["nipple_left"]
    # a pixel of the view is about 1.5 mm on the torso here; the landmark is a mesh vertex
    assert np.linalg.norm(got - target) < 4.0, (got, target)
    assert any(np.allclose(got, p) for p in v[np.linalg.norm(v - got, axis=1) < 1e-9])
    assert "N L" in panel.status.text()
    assert panel.which.currentData() == "nipple_right"  # the next click places the next one
    # stored with the visit, by who is logged in
    s = Study.create(tmp_path / "study")
    s.add_operator("admin", PASSWORD, "admin")
    s.login("admin", PASSWORD)
    s.add_operator("nurse1", PASSWORD, "nurse")
    s.logout()
    s.login("nurse1", PASSWORD)
    visit = s.add_visit(s.find_or_create_patient("BCT-0042"), "follow-up", "2026-12-20")
    view.set_context(study=s, study_id="BCT-0042", visit_id=visit.id, landmarks=lm)
    with qtbot.waitSignal(panel.saved, timeout=3000) as sig:
        panel.save_button.click()
    rec = visit_landmarks(s, visit.id)
    assert rec["placed_by"] == "nurse1" and sig.args[0]["placed_by"] == "nurse1"
    stored = rec["landmarks"]["landmarks"]["nipple_left"]
    assert stored["source"] == "manual" and np.allclose(stored["position_mm"], got)
    assert rec["landmarks"]["landmarks"]["sternal_notch"]["source"] == "auto"
    panel.place_button.setChecked(False)
    view.clear()
    s.close()


def test_export_and_report_buttons(app, qtbot, torso, tmp_path):
    import pydicom
    import trimesh

    v, f, _, _ = torso
    view = _view(qtbot, torso)
    out = view.export_to(str(tmp_path / "scan.stl"))
    m = trimesh.load(out, process=False)
    assert m.faces.shape == f.shape
    assert np.abs(m.bounds - np.array([v.min(axis=0), v.max(axis=0)])).max() < 0.01  # mm, as shown
    dcm = pydicom.dcmread(view.export_to(str(tmp_path / "scan.dcm")))
    assert dcm.PatientID == "BCT-0042" and dcm.SOPClassUID == "1.2.840.10008.5.1.4.1.1.104.3"
    # no study known to the screen: the window is asked to write the report
    with qtbot.waitSignal(view.report_requested, timeout=2000) as sig:
        view.write_report(str(tmp_path / "visit.pdf"))
    assert sig.args == [str(tmp_path / "visit.pdf")]
    view.clear()
    assert view.study_id is None  # a cleared screen forgets the patient
