"""The result screen's measurements: breast volumes, their ratio, the distances, asymmetry, pBRA.

Shows what :func:`bctscan.assess.measure_torso` computed (``Measures.as_dict()``), sides named
as the patient's. Nothing is computed here.
"""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QGridLayout, QLabel, QVBoxLayout, QWidget

from bctscan.assess import not_seen_phrase

#: The distances shown, in the order of the clinical form.
DISTANCES = {
    "sternal_notch_to_nipple": "Sternal notch – nipple",
    "nipple_to_midline": "Nipple – midline",
    "nipple_to_fold": "Nipple – fold",
}


#: Landmark names as the panel's note says them.
LANDMARK_WORDS = {
    "sternal_notch": "the sternal notch",
    "nipple_left": "her left nipple",
    "nipple_right": "her right nipple",
    "imf_left": "her left fold",
    "imf_right": "her right fold",
}


class MeasuresPanel(QWidget):
    """A small table: one row per measure, her right and her left side by side.

    ``values`` holds the numbers on screen by name (``volume_left_ml``, ``volume_ratio``,
    ``asymmetry_p95_mm``, ``<distance>_<side>_mm``, ``pbra``), as the library gave them.
    """

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("measuresPanel")
        self.values: dict[str, float] = {}
        outer = QVBoxLayout(self)
        outer.setContentsMargins(8, 6, 8, 6)
        self.title = QLabel("<b>Measurements</b>")
        self.title.setObjectName("measuresTitle")
        outer.addWidget(self.title)
        self.grid = QGridLayout()
        self.grid.setHorizontalSpacing(14)
        self.grid.setVerticalSpacing(2)
        outer.addLayout(self.grid)
        self.note = QLabel("")
        self.note.setObjectName("measuresNote")
        self.note.setWordWrap(True)
        outer.addWidget(self.note)
        self.hide()

    def _clear_grid(self) -> None:
        while self.grid.count():
            item = self.grid.takeAt(0)
            w = item.widget() if item is not None else None
            if w is not None:
                w.deleteLater()

    def _row(self, r: int, name: str, right: str, left: str = "", bold: bool = False) -> None:
        for c, text in enumerate((name, right, left)):
            lab = QLabel(f"<b>{text}</b>" if bold and c else text)
            if c:
                lab.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
            lab.setObjectName("measureName" if c == 0 else "measureValue")
            self.grid.addWidget(lab, r, c)

    def set_waiting(self, text: str) -> None:
        """No numbers yet (they are being measured): say so."""
        self._clear_grid()
        self.values = {}
        self.note.setText(text)
        self.show()

    def show_measures(self, measures: dict[str, Any] | None, note: str = "") -> None:
        """Show ``Measures.as_dict()`` (None: hide the panel).

        ``note`` says where the landmarks came from (stored by whom, or proposed).
        """
        self._clear_grid()
        self.values = {}
        if measures is None:
            self.hide()
            return
        vol = measures["volume_ml"]
        self._row(0, "", "her right", "her left")
        self._row(1, "Breast volume", f"{vol['right']:.0f} ml", f"{vol['left']:.0f} ml", True)
        self.values["volume_right_ml"] = float(vol["right"])
        self.values["volume_left_ml"] = float(vol["left"])
        r = 2
        # a distance ending on a landmark the scan did not show is an estimate: marked
        estimated = set(measures.get("estimated_distances", []))
        for key, words in DISTANCES.items():
            d = measures.get("distances_mm", {}).get(key)
            if not d:
                continue
            cells = [
                f"≈{d[s]:.0f} mm*" if f"{key}.{s}" in estimated else f"{d[s]:.0f} mm"
                for s in ("right", "left")
            ]
            self._row(r, words, cells[0], cells[1])
            for side in ("left", "right"):
                self.values[f"{key}_{side}_mm"] = float(d[side])
            r += 1
        ratio = float(measures["volume_ratio"])
        asy = measures.get("asymmetry_mm", {})
        self.values["volume_ratio"] = ratio
        self._row(r, "Volume ratio left / right", f"{ratio:.2f}", "", True)
        if asy:
            self.values["asymmetry_mean_mm"] = float(asy["mean"])
            self.values["asymmetry_p95_mm"] = float(asy["p95"])
            self._row(r + 1, "Asymmetry (mean / 95 %)", f"{asy['mean']:.1f} / {asy['p95']:.1f} mm")
        if "pbra" in measures:
            self.values["pbra"] = float(measures["pbra"])
            star = "*" if "pbra" in estimated else ""
            self._row(r + 2, "pBRA", f"{float(measures['pbra']):.1f} %{star}")
        unsure = measures.get("unsure_landmarks") or {}
        if unsure:
            note = (
                f"* Estimated: {not_seen_phrase(unsure, LANDMARK_WORDS)}"
                ". Check it with Landmarks → Place by clicking." + (f"\n{note}" if note else "")
            )
        self.note.setText(note)
        self.show()
