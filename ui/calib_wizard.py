"""The calibration wizard: add chessboard (or ChArUco) pairs, watch the good-pair count and
running RMS, get advice, and calibrate — a bad calibration is refused with what to re-shoot.

Pairs come from a folder (``left*`` / ``right*`` images, or a virtual capture folder's
``calib/`` views with its ``board.json``) or are taken with the rig. Each pair is searched in a
worker; the running RMS is recomputed there too.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from PySide6.QtCore import QStandardPaths, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from bctscan.errors import BctscanError

from . import errors
from .settings import Settings
from .workers import Job

log = logging.getLogger("bctscan_ui.calib")

IMAGE_GLOBS = ("*.jpg", "*.jpeg", "*.png", "*.tif", "*.tiff")

#: ArUco dictionaries offered for a ChArUco board (those boards are commonly printed with).
CHARUCO_DICTIONARIES = (
    "DICT_4X4_50",
    "DICT_4X4_100",
    "DICT_4X4_250",
    "DICT_4X4_1000",
    "DICT_5X5_50",
    "DICT_5X5_100",
    "DICT_5X5_250",
    "DICT_5X5_1000",
    "DICT_6X6_50",
    "DICT_6X6_100",
    "DICT_6X6_250",
    "DICT_6X6_1000",
    "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL",
)


def find_pairs(folder: Path) -> tuple[list[tuple[Path, Path]], dict | None]:
    """Left/right image pairs in ``folder`` (or its ``calib/``), and the board.json if present."""
    from bctscan.calib import pair_paths

    folder = Path(folder)
    if (folder / "calib").is_dir():
        folder = folder / "calib"
    board = None
    if (folder / "board.json").is_file():
        try:
            board = json.loads((folder / "board.json").read_text())
        except (OSError, json.JSONDecodeError):
            board = None
    files = [p for g in IMAGE_GLOBS for p in folder.glob(g)]
    left = [p for p in files if p.name.lower().startswith("left")]
    right = [p for p in files if p.name.lower().startswith("right")]
    if not left or not right:
        return [], board
    return pair_paths(left, right), board


def calibrations_dir() -> Path:
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
    return Path(base) / "calibrations"


class CalibrationWizard(QDialog):
    """Non-modal calibration window. Emits :attr:`saved` with the calibration file path."""

    saved = Signal(str)
    pair_added = Signal(object)  # PairResult
    finished_calibrating = Signal(bool)

    def __init__(self, settings: Settings, rig=None, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("calibrationWizard")
        self.setWindowTitle("Calibrate the cameras")
        self.resize(760, 620)
        self.settings = settings
        self.rig = rig
        self.session = None
        self.queue: list[tuple[Path, Path]] = []
        self.job: Job | None = None
        self.calibration = None

        outer = QVBoxLayout(self)
        self.intro = QLabel("")
        self.intro.setWordWrap(True)
        outer.addWidget(self.intro)
        form = QFormLayout()
        self.cols = QSpinBox()
        self.cols.setRange(3, 40)
        self.cols.setValue(9)
        self.rows = QSpinBox()
        self.rows.setRange(3, 40)
        self.rows.setValue(6)
        self.square = QDoubleSpinBox()
        self.square.setRange(1.0, 500.0)
        self.square.setValue(25.0)
        self.square.setSuffix(" mm")
        self.board_type = QComboBox()
        self.board_type.setObjectName("boardType")
        self.board_type.addItem("Chessboard", "chessboard")
        self.board_type.addItem("ChArUco", "charuco")
        self.count_words = QLabel("inner corners, square")
        board = QHBoxLayout()
        board.addWidget(self.board_type)
        board.addWidget(self.cols)
        board.addWidget(QLabel("x"))
        board.addWidget(self.rows)
        board.addWidget(self.count_words)
        board.addWidget(self.square)
        board.addStretch(1)
        form.addRow("Board", board)
        self.marker = QDoubleSpinBox()
        self.marker.setObjectName("markerSize")
        self.marker.setRange(0.5, 400.0)
        self.marker.setValue(18.0)
        self.marker.setSuffix(" mm")
        self.dictionary = QComboBox()
        self.dictionary.setObjectName("arucoDictionary")
        self.dictionary.addItems(CHARUCO_DICTIONARIES)
        self.dictionary.setCurrentText("DICT_5X5_1000")
        self.charuco_row = QWidget()
        charuco = QHBoxLayout(self.charuco_row)
        charuco.setContentsMargins(0, 0, 0, 0)
        charuco.addWidget(QLabel("marker"))
        charuco.addWidget(self.marker)
        charuco.addWidget(QLabel("dictionary it was printed with"))
        charuco.addWidget(self.dictionary)
        charuco.addStretch(1)
        form.addRow("", self.charuco_row)
        self.board_type.currentIndexChanged.connect(self._board_type_changed)
        outer.addLayout(form)
        self._board_type_changed()

        buttons = QHBoxLayout()
        self.add_folder = QPushButton("Add pairs from a folder…")
        self.add_folder.setObjectName("addFolder")
        self.add_folder.clicked.connect(self.pick_folder)
        self.take_pair = QPushButton("Take a pair with the rig")
        self.take_pair.setObjectName("takePair")
        self.take_pair.clicked.connect(self.take_with_rig)
        self.virtual = rig is not None and getattr(rig, "world", None) is not None
        self.take_pair.setEnabled(rig is not None)
        if self.virtual:
            self.take_pair.setText("Take the virtual rig's chessboard views")
        elif rig is None:
            self.take_pair.setToolTip("No rig is connected: add pairs from a folder instead.")
        buttons.addWidget(self.add_folder)
        buttons.addWidget(self.take_pair)
        buttons.addStretch(1)
        outer.addLayout(buttons)

        self.pairs = QListWidget()
        self.pairs.setObjectName("pairList")
        outer.addWidget(self.pairs, 1)
        self.count = QLabel("Good pairs: 0")
        self.count.setObjectName("goodPairs")
        self.rms = QLabel("Running RMS: — (needs 3 good pairs)")
        self.rms.setObjectName("runningRms")
        stats = QHBoxLayout()
        stats.addWidget(self.count)
        stats.addWidget(self.rms, 1)
        outer.addLayout(stats)
        self.advice = QLabel("")
        self.advice.setObjectName("advice")
        self.advice.setWordWrap(True)
        outer.addWidget(self.advice)
        self.verdict = QLabel("")
        self.verdict.setObjectName("verdict")
        self.verdict.setWordWrap(True)
        outer.addWidget(self.verdict)
        bottom = QHBoxLayout()
        bottom.addStretch(1)
        self.calibrate_button = QPushButton("Calibrate and save")
        self.calibrate_button.setObjectName("calibrateButton")
        self.calibrate_button.setProperty("primary", True)
        self.calibrate_button.setEnabled(False)
        self.calibrate_button.clicked.connect(self.calibrate)
        close = QPushButton("Close")
        close.clicked.connect(self.close)
        bottom.addWidget(self.calibrate_button)
        bottom.addWidget(close)
        outer.addLayout(bottom)

    # ----------------------------------------------------------------------------------
    @property
    def is_charuco(self) -> bool:
        """The board chosen is a ChArUco board (squares counted, markers, dictionary)."""
        return self.board_type.currentData() == "charuco"

    def _board_type_changed(self) -> None:
        charuco = self.is_charuco
        self.charuco_row.setVisible(charuco)
        self.count_words.setText("squares, square" if charuco else "inner corners, square")
        self.intro_text()

    def intro_text(self) -> None:
        self.intro.setText(
            "Hold the board in front of the cameras in 12-20 different positions: near the corners "
            "and edges of the pictures, tilted left, right, up and down. "
            + (
                "Each pair where both cameras see a good part of the board counts; the board may "
                "reach outside the pictures."
                if self.is_charuco
                else "Each pair where both cameras see the whole board counts."
            )
        )

    def set_board(self, board: dict) -> None:
        """Fill the board fields from a ``board.json`` / calibration ``board`` dict."""
        charuco = board.get("type") == "charuco"
        self.board_type.setCurrentIndex(1 if charuco else 0)
        self.cols.setValue(int(board["cols"]))
        self.rows.setValue(int(board["rows"]))
        self.square.setValue(float(board["square_mm"]))
        if charuco:
            self.marker.setValue(float(board["marker_mm"]))
            self.dictionary.setCurrentText(str(board["dictionary"]))

    def _session(self):
        if self.session is None:
            from bctscan.calib import CalibrationSession, parse_charuco

            if self.is_charuco:
                spec = parse_charuco(
                    f"charuco:{self.cols.value()}x{self.rows.value()}:{self.square.value():g}:"
                    f"{self.marker.value():g}:{self.dictionary.currentText()}"
                )
                self.session = CalibrationSession.for_charuco(spec)
            else:
                self.session = CalibrationSession(
                    self.cols.value(), self.rows.value(), self.square.value()
                )
            for w in (
                self.board_type,
                self.cols,
                self.rows,
                self.square,
                self.marker,
                self.dictionary,
            ):
                w.setEnabled(False)  # the board cannot change mid-calibration
        return self.session

    def pick_folder(self) -> None:
        folder = QFileDialog.getExistingDirectory(
            self, "Folder with left*/right* chessboard pictures"
        )
        if folder:
            self.add_from_folder(folder)

    def add_from_folder(self, folder) -> None:
        try:
            pairs, board = find_pairs(Path(folder))
        except (OSError, BctscanError) as exc:  # an unreadable folder, pairs that do not match
            errors.report(exc, title="Calibration pictures", parent=self)
            return
        if board and self.session is None:
            self.set_board(board)
        if not pairs:
            self.verdict.setText(f"No left*/right* pictures in {folder}.")
            return
        self.queue.extend(pairs)
        self._next()

    def add_images(self, left, right, name: str) -> None:
        """Add one pair of arrays (from the rig) through the same worker path."""
        self.queue.append((left, right, name))  # type: ignore[arg-type]
        self._next()

    def take_with_rig(self) -> None:
        rig = self.rig
        if rig is None or (self.job is not None and self.job.is_running()):
            return
        if self.virtual:
            self.take_virtual()
            return

        def work(progress, cancel):
            import numpy as np

            pat = rig.profile.pattern
            shot = rig.capture(np.full((pat.height, pat.width), 255, np.uint8))  # plain white light
            return shot.left.decode(), shot.right.decode()

        self.job = Job(work, "calib-shot", self)
        self.job.done.connect(
            lambda lr: self.add_images(lr[0], lr[1], f"rig{self.pairs.count() + 1:02d}")
        )
        self.job.failed.connect(
            lambda exc: errors.report(exc, title="Taking a calibration pair", parent=self)
        )
        self.job.start()

    def take_virtual(self) -> None:
        """Render the virtual rig's chessboard poses and add them all."""
        from .rigs import virtual_board, virtual_calibration_pairs

        rig = self.rig
        board = virtual_board(rig)
        if board and self.session is None:
            self.set_board(board)
        self.verdict.setText("Rendering the virtual chessboard views…")
        self.take_pair.setEnabled(False)

        def work(progress, cancel):
            return virtual_calibration_pairs(rig, progress)

        self.job = Job(work, "calib-virtual", self)
        self.job.done.connect(self._queue_pairs)
        self.job.failed.connect(
            lambda exc: errors.report(exc, title="Virtual chessboard views", parent=self)
        )
        self.job.finished.connect(self._pairs_taken)
        self.job.start()

    def _queue_pairs(self, pairs) -> None:
        self.verdict.setText("")
        self.queue.extend(pairs)

    def _pairs_taken(self) -> None:
        self.take_pair.setEnabled(True)
        self._next()

    def _busy(self) -> bool:
        return self.job is not None and self.job.is_running()

    def _next(self) -> None:
        if self._busy() or not self.queue:
            self.calibrate_button.setEnabled(
                not self.queue
                and not self._busy()
                and self.session is not None
                and len(self.session.good_pairs) > 0
            )
            return
        try:
            session = self._session()
        except BctscanError as exc:  # an impossible board (e.g. more markers than the dictionary)
            self.queue.clear()
            errors.report(exc, title="Calibration board", parent=self)
            return
        item = self.queue.pop(0)
        self.calibrate_button.setEnabled(False)

        def work(progress, cancel):
            from bctscan.io import read_image

            if len(item) == 3:
                left, right, name = item
            else:
                lp, rp = item
                left, right, name = read_image(lp), read_image(rp), Path(lp).stem
            res = session.add_pair(left, right, name)
            return res, list(session.good_pairs), session.running_rms(), session.advice()

        self.job = Job(work, "calib-pair", self)
        self.job.done.connect(self._pair_done)
        self.job.failed.connect(
            lambda exc: errors.report(exc, title="Calibration pair", parent=self)
        )
        self.job.finished.connect(self._next)
        self.job.start()

    def _pair_done(self, out) -> None:
        res, good, rms, advice = out
        item = QListWidgetItem(("✔ " if res.ok else "✘ ") + f"{res.name}: {res.message}")
        self.pairs.addItem(item)
        self.pairs.scrollToBottom()
        self.count.setText(f"Good pairs: {len(good)} of {self.pairs.count()}")
        self.rms.setText(
            "Running RMS: — (needs 3 good pairs)" if rms is None else f"Running RMS: {rms:.3f} px"
        )
        self.advice.setText("Next: " + "; ".join(advice))
        self.pair_added.emit(res)

    def calibrate(self) -> None:
        if self.session is None or self._busy():
            return
        session = self.session
        self.verdict.setText("Calibrating…")
        self.verdict.setProperty("level", "")
        self.calibrate_button.setEnabled(False)

        def work(progress, cancel):
            return session.calibrate()

        self.job = Job(work, "calibrate", self)
        self.job.done.connect(self._calibrated)
        self.job.failed.connect(self._refused)
        self.job.finished.connect(lambda: self.calibrate_button.setEnabled(True))
        self.job.start()

    def _set_verdict(self, text: str, level: str) -> None:
        self.verdict.setText(text)
        self.verdict.setProperty("level", level)
        self.verdict.style().unpolish(self.verdict)
        self.verdict.style().polish(self.verdict)

    def _refused(self, exc) -> None:
        from bctscan.errors import BctscanError

        if not isinstance(exc, BctscanError):
            errors.report(exc, title="Calibration", parent=self)
            self._set_verdict("The calibration could not be computed (details in the log).", "bad")
            self.finished_calibrating.emit(False)
            return
        log.info("calibration refused: %s", exc)
        self._set_verdict(
            f"Calibration refused: {exc}.\nFollow the advice above ('Next: …'), "
            "add the new pairs, and calibrate again.",
            "bad",
        )
        self.finished_calibrating.emit(False)

    def _calibrated(self, cal) -> None:
        self.calibration = cal
        try:
            out = calibrations_dir() / f"calibration-{cal.id}.json"
            out.parent.mkdir(parents=True, exist_ok=True)
            cal.save(out)
        except OSError as exc:
            errors.report(exc, title="Saving the calibration", parent=self)
            self.finished_calibrating.emit(False)
            return
        self.settings.calibration = str(out)
        self.advice.setText("")  # the advice was for getting here: done
        self._set_verdict(
            f"Calibration saved and in use: RMS {cal.rms_px:.3f} px from "
            f"{len(cal.views_used)} pairs ({len(cal.views_rejected)} not used).",
            "ok",
        )
        self.saved.emit(str(out))
        self.finished_calibrating.emit(True)
