"""The rig status bar: always visible, green when ready, red with what to do when not."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QFrame, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

# The checks live in the library (``bctscan rig check`` prints the same lights).
from bctscan.rig._check import (  # noqa: F401  (re-exported for the app and its tests)
    BAD,
    CALIBRATION_RMS_WARN_PX,
    CALIBRATION_STALE_DAYS,
    OK,
    WARN,
    Item,
    RigState,
    calibration_item,
    collect_state,
)
from bctscan.rig._check import camera_item as _camera_item  # noqa: F401


class RigStatusBar(QFrame):
    """Coloured lights for each device, and a red line saying what to do."""

    recheck = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("rigStatus")
        self.state = RigState()
        outer = QVBoxLayout(self)
        outer.setContentsMargins(8, 4, 8, 4)
        outer.setSpacing(2)
        from .flow import FlowLayout

        top = QHBoxLayout()
        items = QWidget()
        self._row = FlowLayout(items)
        self._row.setContentsMargins(0, 0, 0, 0)
        top.addWidget(items, 1)
        outer.addLayout(top)
        self.todo_label = QLabel()
        self.todo_label.setObjectName("rigTodo")
        self.todo_label.setWordWrap(True)
        self.todo_label.hide()
        outer.addWidget(self.todo_label)
        self._labels: list[QLabel] = []
        self.check_button = QPushButton("Check again")
        self.check_button.setObjectName("checkAgain")
        self.check_button.clicked.connect(self.recheck)
        top.addWidget(self.check_button, 0, Qt.AlignmentFlag.AlignTop)
        self.set_checking()

    def set_checking(self) -> None:
        self._set_items([Item("rig", WARN, "Checking the rig…")])
        self.todo_label.hide()

    def _set_items(self, items: list[Item]) -> None:
        for lab in self._labels:
            self._row.removeWidget(lab)
            lab.deleteLater()
        self._labels = []
        for it in items:
            lab = QLabel(f"<span style='font-size:14pt'>●</span> {it.text}")
            lab.setObjectName(f"status_{it.key}")
            lab.setToolTip(it.detail or it.text)
            lab.setProperty("level", it.level)
            lab.setTextFormat(Qt.TextFormat.RichText)
            self._row.addWidget(lab)
            self._labels.append(lab)

    def set_state(self, state: RigState) -> None:
        self.state = state
        self._set_items(state.items)
        self.setProperty("level", state.level)
        self.style().unpolish(self)
        self.style().polish(self)
        if state.todo:
            self.todo_label.setText("<br>".join("• " + t for t in state.todo))
            self.todo_label.setProperty("level", state.level)
            self.todo_label.style().unpolish(self.todo_label)
            self.todo_label.style().polish(self.todo_label)
            self.todo_label.show()
        else:
            self.todo_label.hide()

    def label(self, key: str) -> QLabel | None:
        return next((lab for lab in self._labels if lab.objectName() == f"status_{key}"), None)
