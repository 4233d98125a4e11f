"""The result screen's measurements mark what the scan did not show: a distance ending on an
unsure landmark (a fold hidden under the breast) is shown as an estimate, with what to do."""

from __future__ import annotations


def _measures(**extra):
    d = {
        "volume_ml": {"left": 602.0, "right": 614.0},
        "volume_ratio": 0.98,
        "distances_mm": {
            "sternal_notch_to_nipple": {"left": 226.0, "right": 229.0},
            "nipple_to_midline": {"left": 94.0, "right": 95.0},
            "nipple_to_fold": {"left": 75.4, "right": 77.0},
        },
        "asymmetry_mm": {"mean": 1.4, "p95": 3.8},
        "pbra": 1.0,
    }
    d.update(extra)
    return d


def _texts(panel):
    from PySide6.QtWidgets import QLabel

    return [w.text() for w in panel.findChildren(QLabel) if w.isVisibleTo(panel)]


def test_estimated_distances_are_marked(app, qtbot):
    from ui.measures_panel import MeasuresPanel

    panel = MeasuresPanel()
    qtbot.addWidget(panel)
    panel.show_measures(
        _measures(
            unsure_landmarks={"imf_left": "the fold is hidden under the breast"},
            estimated_distances=["nipple_to_fold.left"],
        ),
        "Landmarks proposed from the surface.",
    )
    texts = _texts(panel)
    assert "≈75 mm*" in texts and "77 mm" in texts  # her right fold was seen
    assert "Estimated: her left fold not seen in this scan (hidden under the breast)" in (
        panel.note.text()
    )
    assert "Place by clicking" in panel.note.text()
    assert "Landmarks proposed from the surface." in panel.note.text()
    assert panel.values["nipple_to_fold_left_mm"] == 75.4


def test_a_pbra_from_an_unsure_nipple_is_marked(app, qtbot):
    from ui.measures_panel import MeasuresPanel

    panel = MeasuresPanel()
    qtbot.addWidget(panel)
    panel.show_measures(
        _measures(
            unsure_landmarks={"nipple_left": "no nipple stands out on this breast"},
            estimated_distances=["nipple_to_midline.left", "pbra"],
        ),
        "",
    )
    pbra = [t for t in _texts(panel) if t.endswith("%*")]
    assert len(pbra) == 1 and "her left nipple not seen in this scan" in panel.note.text()


def test_nothing_is_marked_when_every_landmark_was_seen(app, qtbot):
    from ui.measures_panel import MeasuresPanel

    panel = MeasuresPanel()
    qtbot.addWidget(panel)
    panel.show_measures(_measures(), "")
    assert not any("*" in t or "≈" in t for t in _texts(panel))
    assert "Estimated" not in panel.note.text()
