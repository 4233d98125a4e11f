"""Patient and visit: find or create a patient by study ID, pick or create the visit, or open
an earlier visit's stored result from the patient's visit history."""

from __future__ import annotations

import datetime as _dt

from PySide6.QtCore import QDate, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDateEdit,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

VISIT_KINDS = [("pre-op", "Pre-op"), ("post-op", "Post-op"), ("follow-up", "Follow-up")]


class PatientPanel(QWidget):
    """Pick the patient and visit; emits :attr:`chosen` with (patient, visit) when ready, or
    :attr:`open_requested` (patient, visit) to show a visit's stored result.

    It talks to the study through a :class:`ui.study.StudyAdapter`; every store error becomes
    a plain message on this panel (and a dialog, through ``on_error``).
    """

    chosen = Signal(object, object)  # PatientInfo, VisitInfo
    #: A patient was found or created by study ID.
    found = Signal(object)
    #: The study ID box no longer names the patient found before.
    forgotten = Signal()
    #: Open this visit's stored result (patient, VisitInfo).
    open_requested = Signal(object, object)
    #: The visit list was (re)loaded: list of VisitInfo (their numbers are measured then).
    visits_loaded = Signal(list)

    def __init__(self, study_getter, on_error, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("patientPanel")
        self._study_getter = study_getter
        self._on_error = on_error
        self.patient = None
        self.visits: list = []

        outer = QVBoxLayout(self)
        outer.setContentsMargins(24, 16, 24, 16)
        title = QLabel("Who is being scanned?")
        title.setObjectName("pageTitle")
        outer.addWidget(title)

        find_box = QGroupBox("Patient")
        fl = QHBoxLayout(find_box)
        self.id_edit = QLineEdit()
        self.id_edit.setObjectName("studyIdEdit")
        self.id_edit.setPlaceholderText("Study ID, e.g. BCT-0042 (no names)")
        self.id_edit.returnPressed.connect(self.find_or_create)
        self.id_edit.textEdited.connect(self._id_edited)
        self.find_button = QPushButton("Find / create")
        self.find_button.setObjectName("findPatient")
        self.find_button.clicked.connect(self.find_or_create)
        fl.addWidget(QLabel("Study ID"))
        fl.addWidget(self.id_edit, 1)
        fl.addWidget(self.find_button)
        outer.addWidget(find_box)
        self.message = QLabel("")
        self.message.setObjectName("patientMessage")
        self.message.setWordWrap(True)
        outer.addWidget(self.message)

        self.visit_box = QGroupBox("Visits")
        vl = QVBoxLayout(self.visit_box)
        from .visit_table import VisitTable

        self.visit_list = VisitTable()
        self.visit_list.itemDoubleClicked.connect(lambda *_: self.start())
        vl.addWidget(self.visit_list, 1)
        new = QHBoxLayout()
        self.kind_combo = QComboBox()
        self.kind_combo.setObjectName("visitKind")
        for key, label in VISIT_KINDS:
            self.kind_combo.addItem(label, key)
        self.date_edit = QDateEdit(QDate.currentDate())
        self.date_edit.setObjectName("visitDate")
        self.date_edit.setCalendarPopup(True)
        self.date_edit.setDisplayFormat("yyyy-MM-dd")
        self.new_visit_button = QPushButton("New visit")
        self.new_visit_button.setObjectName("newVisit")
        self.new_visit_button.clicked.connect(self.create_visit)
        new.addWidget(QLabel("New:"))
        new.addWidget(self.kind_combo)
        new.addWidget(self.date_edit)
        new.addWidget(self.new_visit_button)
        new.addStretch(1)
        vl.addLayout(new)
        outer.addWidget(self.visit_box, 1)
        self.visit_box.setEnabled(False)

        self.start_button = QPushButton("Go to capture  ▶")
        self.start_button.setObjectName("startCapture")
        self.start_button.setProperty("primary", True)
        self.start_button.setMinimumHeight(56)
        self.start_button.setEnabled(False)
        self.start_button.clicked.connect(self.start)
        self.open_button = QPushButton("Open the result")
        self.open_button.setObjectName("openResult")
        self.open_button.setMinimumHeight(56)
        self.open_button.setEnabled(False)
        self.open_button.setToolTip("Show this visit's stored result (read only)")
        self.open_button.clicked.connect(self.open_result)
        self.visit_list.currentItemChanged.connect(lambda *_: self._update_buttons())
        buttons = QHBoxLayout()
        buttons.addWidget(self.open_button, 1)
        buttons.addWidget(self.start_button, 2)
        outer.addLayout(buttons)
        # ID -> Find -> New visit: a new visit is two Tabs away from the study ID
        for a, b in (
            (self.id_edit, self.find_button),
            (self.find_button, self.new_visit_button),
            (self.new_visit_button, self.kind_combo),
            (self.kind_combo, self.date_edit),
            (self.date_edit, self.visit_list),
            (self.visit_list, self.open_button),
            (self.open_button, self.start_button),
        ):
            QWidget.setTabOrder(a, b)

    # -------------------------------------------------------------------------------------
    def _study(self):
        return self._study_getter()

    def find_or_create(self) -> None:
        # the store's one study-ID rule, imported here: SQLAlchemy is not a start-up cost
        from bctscan.store import STUDY_ID_RE

        sid = self.id_edit.text().strip()
        if not STUDY_ID_RE.match(sid):
            self.message.setText(
                "Type the patient's study ID (letters, digits and dashes, no spaces "
                "and no names), then press Find / create."
            )
            return
        study = self._study()
        if study is None:
            self.message.setText(
                "Log in first (the button at the top right), then press Find / create."
            )
            return
        try:
            patient, created = study.find_or_create_patient(sid)
            self.patient = patient
            self.reload_visits()
        except Exception as exc:  # noqa: BLE001  the study's database may raise its own errors; all are shown
            self._on_error(exc, "Patient")
            return
        self.message.setText(
            f"New patient {sid} created: choose or add the visit."
            if created
            else f"Patient {sid} found: choose or add the visit."
        )
        self.visit_box.setEnabled(True)
        if not self.visits:
            self.kind_combo.setCurrentIndex(0)
        self.found.emit(patient)
        (self.start_button if self.start_button.isEnabled() else self.new_visit_button).setFocus()

    def _id_edited(self, text: str) -> None:
        """Typing another ID drops the patient found before (the header follows)."""
        if self.patient is not None and text.strip() != self.patient.study_id:
            self._forget()
            self.message.setText("Press Enter (or Find / create) to look up this study ID.")
            self.forgotten.emit()

    def _forget(self) -> None:
        self.patient = None
        self.visits = []
        self.visit_list.clear()
        self.visit_box.setEnabled(False)
        self.start_button.setEnabled(False)
        self.open_button.setEnabled(False)

    def clear(self, message: str = "") -> None:
        """Ready for the next patient: empty study ID box (focused), no visits."""
        self._forget()
        self.id_edit.clear()
        self.message.setText(message)
        self.id_edit.setFocus()

    def reload_visits(self) -> None:
        study = self._study()
        if study is None or self.patient is None:
            return
        self.visits = study.visits(self.patient)
        self.visit_list.set_visits(self.visits)
        today = _dt.date.today().isoformat()
        for i, v in enumerate(self.visits):
            if v.date == today:
                self.visit_list.setCurrentRow(i)
        self._update_buttons()
        self.visits_loaded.emit(list(self.visits))

    def create_visit(self) -> None:
        if self.patient is None:
            return
        kind = self.kind_combo.currentData()
        date = self.date_edit.date().toString("yyyy-MM-dd")
        study = self._study()
        if study is None:
            return
        try:
            visit = study.create_visit(self.patient, kind, date)
            self.reload_visits()
        except Exception as exc:  # noqa: BLE001  the study's database may raise its own errors; all are shown
            self._on_error(exc, "Visit")
            return
        for i in range(self.visit_list.count()):
            if self.visit_list.visit_at(i).id == visit.id:
                self.visit_list.setCurrentRow(i)
        self.message.setText(
            f"{visit.label} created for {self.patient.study_id}. Press Go to capture."
        )
        self.start_button.setFocus()

    def current_visit(self):
        return self.visit_list.current_visit()

    def _update_buttons(self) -> None:
        visit = self.current_visit()
        self.start_button.setEnabled(visit is not None)
        self.open_button.setEnabled(getattr(visit, "result", None) is not None)

    def start(self) -> None:
        visit = self.current_visit()
        if self.patient is not None and visit is not None:
            self.chosen.emit(self.patient, visit)

    def open_result(self) -> None:
        """Ask for the selected visit's stored result (only a visit with one)."""
        visit = self.current_visit()
        if self.patient is not None and getattr(visit, "result", None) is not None:
            self.open_requested.emit(self.patient, visit)
