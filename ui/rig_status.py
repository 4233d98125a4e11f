"""The rig status bar: always visible, green when ready, red with what to do when not."""

from __future__ import annotations

import datetime as _dt
import sys
from dataclasses import dataclass, field

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QFrame, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

OK, WARN, BAD = "ok", "warn", "bad"

#: A calibration older than this gets an amber light (days).
CALIBRATION_STALE_DAYS = 30
#: A calibration whose RMS is above this gets an amber light (px).
CALIBRATION_RMS_WARN_PX = 1.0


@dataclass
class Item:
    key: str
    level: str
    text: str
    detail: str = ""


@dataclass
class RigState:
    """What the bar shows; built off the GUI thread by :func:`collect_state`."""

    items: list[Item] = field(default_factory=list)
    todo: list[str] = field(default_factory=list)

    @property
    def level(self) -> str:
        levels = {i.level for i in self.items}
        return BAD if BAD in levels else WARN if WARN in levels else OK

    @property
    def ready(self) -> bool:
        return self.level != BAD


def _camera_item(key: str, label: str, cam) -> tuple[Item, str | None]:
    if cam is None:
        return (Item(key, BAD, f"{label}: not found"),
                f"{label} not found: switch it on and check its USB cable, then press Check again.")
    try:
        st = cam.status()
    except Exception as exc:  # a camera that cannot even report is as good as absent
        return (Item(key, BAD, f"{label}: not responding"),
                f"{label} is not responding ({exc}): switch it off and on again.")
    if not st.connected:
        return (Item(key, BAD, f"{label}: disconnected"),
                f"{label} is disconnected{': ' + st.message if st.message else ''}; reconnect it.")
    bits = []
    level, todo = OK, None
    if st.battery_percent is not None:
        bits.append(f"battery {st.battery_percent}%")
        if st.battery_percent < 20:
            level, todo = WARN, f"{label} battery is low ({st.battery_percent}%): change it soon."
    if st.card_free_mb is not None:
        gb = st.card_free_mb / 1024
        bits.append(f"card {gb:.0f} GB free" if gb >= 10 else f"card {gb:.1f} GB free")
        if st.card_free_mb < 200:
            level, todo = WARN, f"{label} card is almost full: empty it or insert another."
    detail = f"{st.model or 'camera'} {st.serial}".strip()
    text = f"{label}: " + (", ".join(bits) if bits else "ready")
    return Item(key, level, text, detail), todo


def calibration_item(path: str, rig=None, now: _dt.datetime | None = None) -> tuple[Item, str | None, object]:
    """Status of the calibration file in force: (item, what to do, StereoCalibration or None)."""
    from bctscan.calib import StereoCalibration
    from bctscan.errors import BctscanError

    if not path:
        return (Item("calib", BAD, "Calibration: none loaded"),
                "No calibration: run Tools > Calibrate, or choose a calibration file in Settings.", None)
    try:
        cal = StereoCalibration.load(path)
    except BctscanError as exc:
        return Item("calib", BAD, "Calibration: cannot be read"), f"{exc}", None
    now = now or _dt.datetime.now(_dt.timezone.utc)
    age_txt, level, todo = "age unknown", OK, None
    try:
        created = _dt.datetime.fromisoformat(cal.created)
        if created.tzinfo is None:
            created = created.replace(tzinfo=_dt.timezone.utc)
        days = (now - created).total_seconds() / 86400
        age_txt = "today" if days < 1 else f"{int(days)} day{'s' if int(days) != 1 else ''} old"
        if days > CALIBRATION_STALE_DAYS:
            level, todo = WARN, f"The calibration is {int(days)} days old: recalibrate (Tools > Calibrate)."
    except (TypeError, ValueError):
        pass
    if cal.rms_px > CALIBRATION_RMS_WARN_PX:
        level, todo = WARN, f"The calibration error is high ({cal.rms_px:.2f} px): recalibrate (Tools > Calibrate)."
    if rig is not None:
        spec = rig.profile.left
        if (spec.width, spec.height) != tuple(cal.image_size):
            return (Item("calib", BAD, f"Calibration: for {cal.image_size[0]}x{cal.image_size[1]} images"),
                    f"The calibration is for {cal.image_size[0]}x{cal.image_size[1]} images but the "
                    f"cameras give {spec.width}x{spec.height}: calibrate this rig (Tools > Calibrate).", cal)
    return Item("calib", level, f"Calibration: {age_txt}, error {cal.rms_px:.2f} px"), todo, cal


def collect_state(handle, calibration_path: str, projector_note: str) -> RigState:
    """Ask every device for its status (may block on USB: call it off the GUI thread)."""
    state = RigState()
    rig = handle.rig if handle is not None else None
    if handle is not None and handle.kind == "virtual" and rig is not None:
        # libgphoto2 has no Windows build: there the virtual rig is all there is, not a fallback
        note = (f"no DSLR support on this platform yet ({handle.note})" if sys.platform == "win32"
                else handle.note)
        state.items.append(Item("rig", OK, "Virtual rig", note))
    for key, label in (("left", "Left camera"), ("right", "Right camera")):
        item, todo = _camera_item(key, label, getattr(rig, key, None) if rig is not None else None)
        state.items.append(item)
        if todo:
            state.todo.append(todo)
    if rig is not None and getattr(rig, "side", None) is not None:
        item, todo = _camera_item("side", "Side camera", rig.side)
        if item.level == BAD:  # the side view is optional: never blocks a capture
            item.level = WARN
        item.text = item.text.replace("Side camera", "Side")
        state.items.append(item)
        if todo:
            state.todo.append(todo)
    virtual = handle is not None and handle.kind == "virtual"
    if rig is not None and rig.projector is None:
        state.items.append(Item("projector", BAD, "Projector: not available"))
        state.todo.append("The projector is not available: switch it on and choose its screen in Settings.")
    elif projector_note.startswith("only one screen"):
        if virtual:
            state.items.append(Item("projector", OK, "Projector: virtual", "the slide is also shown in a window"))
        else:
            state.items.append(Item("projector", WARN, "Projector: no second screen"))
            state.todo.append("Only one screen is connected, so the slide is shown in a window: connect "
                              "the projector and choose its screen in Settings.")
    else:
        state.items.append(Item("projector", OK, "Projector: " + projector_note))
    item, todo, _ = calibration_item(calibration_path, rig)
    state.items.append(item)
    if todo:
        state.todo.append(todo)
    if handle is not None:
        for p in handle.problems:
            if not any(p.split(":")[0].lower() in t.lower() for t in state.todo):
                state.todo.append(p[0].upper() + p[1:] + ".")
    return state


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
        from bctscan_ui.flow import FlowLayout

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
