"""The patient's visits as a table: date, operator, whether a scan and a result are stored, and
the result's main numbers (breast volumes, their ratio), filled in as they are measured."""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTreeWidget, QTreeWidgetItem

from .study import KIND_LABELS

#: The columns, left to right (the numbers beside the date; who and what fill the rest).
COLUMNS = ("Visit", "Date", "Volume right", "Volume left", "Left / right", "Operator", "Scan")
_NUMBERS = (2, 3, 4)
_OPERATOR, _SCAN = 5, 6
#: As the visit list it replaced (the app's style sheet), with room around each cell.
STYLE = """
QTreeWidget#visitList { font-size: 13pt; background: white; }
QTreeWidget#visitList::item { padding: 6px 10px; }
QTreeWidget#visitList QHeaderView::section { font-size: 11pt; padding: 4px 10px; }
"""
_RIGHT = Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter


def scan_words(visit) -> str:
    """What is stored of a visit, in a few words ("no scan yet", "scanned, result stored", ...)."""
    n = getattr(visit, "captures", 0) or 0
    if not n:
        return "no scan yet"
    scans = f"{n} scans" if n > 1 else "scanned"
    has_result = getattr(visit, "result", None) is not None
    return f"{scans}, result stored" if has_result else f"{scans}, no result"


class VisitTable(QTreeWidget):
    """One row per visit (oldest first), the :class:`ui.study.VisitInfo` in column 0's data.

    ``count``, ``setCurrentRow`` and ``current_visit`` read like the list it replaced.
    """

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("visitList")
        self.setStyleSheet(STYLE)
        self.setColumnCount(len(COLUMNS))
        self.setHeaderLabels(list(COLUMNS))
        self.setRootIsDecorated(False)
        self.setUniformRowHeights(True)
        self.setAlternatingRowColors(True)
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.setAllColumnsShowFocus(True)
        head = self.header()
        head.setStretchLastSection(True)
        head.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        head.setSectionResizeMode(_SCAN, QHeaderView.ResizeMode.Stretch)
        for c in _NUMBERS:
            self.headerItem().setTextAlignment(c, _RIGHT)

    # -- the list's words ---------------------------------------------------------------
    def count(self) -> int:
        """How many visits are listed."""
        return self.topLevelItemCount()

    def setCurrentRow(self, row: int) -> None:
        """Select the visit in ``row``."""
        item = self.topLevelItem(row)
        if item is not None:
            self.setCurrentItem(item)

    def visit_at(self, row: int):
        """The :class:`ui.study.VisitInfo` in ``row`` (None past the end)."""
        item = self.topLevelItem(row)
        return item.data(0, Qt.ItemDataRole.UserRole) if item is not None else None

    def current_visit(self):
        """The selected visit's :class:`ui.study.VisitInfo`, or None."""
        item = self.currentItem()
        return item.data(0, Qt.ItemDataRole.UserRole) if item is not None else None

    # -- contents -----------------------------------------------------------------------
    def set_visits(self, visits: list) -> None:
        """List ``visits``; a visit with a result shows "…" until :meth:`set_measures`."""
        self.clear()
        for v in visits:
            waiting = "…" if getattr(v, "result", None) is not None else ""
            item = QTreeWidgetItem(
                [
                    KIND_LABELS.get(v.kind, v.kind),
                    v.date,
                    waiting,
                    waiting,
                    "",
                    getattr(v, "operator", None) or "—",
                    scan_words(v),
                ]
            )
            item.setData(0, Qt.ItemDataRole.UserRole, v)
            for c in _NUMBERS:
                item.setTextAlignment(
                    c, Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter
                )
            self.addTopLevelItem(item)

    def set_measures(self, visit_id: str, measures: dict[str, Any] | None, words: str = "") -> None:
        """The numbers of a visit's result (``Measures.as_dict()``), or ``words`` instead
        ("not measured") when None."""
        for i in range(self.count()):
            item = self.topLevelItem(i)
            if item is None or item.data(0, Qt.ItemDataRole.UserRole).id != visit_id:
                continue
            right, left, ratio = _NUMBERS
            if measures is None:
                item.setText(right, words)
                item.setText(left, "")
                item.setText(ratio, "")
                return
            vol = measures["volume_ml"]
            item.setText(right, f"{vol['right']:.0f} ml")
            item.setText(left, f"{vol['left']:.0f} ml")
            item.setText(ratio, f"{float(measures['volume_ratio']):.2f}")
            return
