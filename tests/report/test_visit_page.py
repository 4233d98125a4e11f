"""The visit report's page and the follow-up change map: what a surgeon files (fast: a
coarse virtual torso, no render)."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.assess import DISTANCE_REPEATABILITY_MM, detect_landmarks, measure_torso
from bctscan.assess._followup import followup
from bctscan.sim import DefectParams, named_scene
from tests.virtual_torso import camera_torso


@pytest.fixture(scope="module")
def visits():
    base = named_scene("default")
    v1, f1, _, _ = camera_torso(base, n_around=220, n_rows=130)
    deeper = base.model_copy(
        update={
            "mannequin": base.mannequin.model_copy(
                update={"defect": DefectParams(side="left", depth_mm=10.0, radius_mm=28.0)}
            )
        }
    )
    v2, f2, _, _ = camera_torso(deeper, n_around=220, n_rows=130)
    l1, l2 = detect_landmarks(v1, f1), detect_landmarks(v2, f2)
    fu = followup(v1, f1, v2, f2, landmarks_previous=l1, landmarks_current=l2, treated="left")
    return v2, f2, measure_torso(v2, f2, l2, treated="left"), fu


def test_change_within_measurement_error_is_not_coloured(visits):
    from bctscan.report import draw_surface_view, new_figure

    v, f, m, fu = visits
    ax = new_figure().add_subplot()
    art = draw_surface_view(
        ax,
        fu.current_vertices,
        fu.current_faces,
        fu.landmarks_previous,
        values=fu.signed,
        hide_below=DISTANCE_REPEATABILITY_MM,
    )
    coloured = np.asarray(art.get_array())
    assert len(coloured) and np.all(np.abs(coloured) >= DISTANCE_REPEATABILITY_MM)
    # the new dent is coloured (up to 10 mm inwards), the untreated breast is not
    assert coloured.min() < -5.0
    right = fu.sides["right"]
    assert right.surface_within_error and right.volume_within_error


def test_the_page(visits, tmp_path):
    from PIL import Image

    from bctscan.report import plot_change_map, write_visit_report

    v, f, m, fu = visits
    img = np.full((200, 150), 40, np.uint8)
    img[40:180, 30:120] = 200
    pdf = write_visit_report(
        tmp_path / "visit.pdf",
        png=tmp_path / "visit.png",
        study_id="BCT-0042",
        visit_date="2026-12-20",
        visit_kind="follow-up",
        operator="nurse1",
        vertices=v,
        faces=f,
        measures=m,
        front_image=img,
        followup=fu,
        previous_date="2026-06-20",
    )
    data = pdf.read_bytes()
    assert (
        data.startswith(b"%PDF-")
        and data.count(b"/Type /Page\n") + data.count(b"/Type /Page ") <= 2
    )
    with Image.open(tmp_path / "visit.png") as page:
        assert page.size == (827, 1169)  # A4 at 100 dpi
    fig = plot_change_map(fu, tmp_path / "change.png")
    assert (tmp_path / "change.png").read_bytes()[:4] == b"\x89PNG"
    texts = " ".join(t.get_text() for t in fig.axes[0].texts + [fig.axes[0].title])
    assert "within" in texts
    with pytest.raises(Exception, match="study ID"):
        write_visit_report(
            tmp_path / "x.pdf",
            study_id="",
            visit_date="2026-12-20",
            vertices=v,
            faces=f,
            measures=m,
        )
