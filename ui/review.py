"""After the shot: the two pictures, the quality checks in plain words, processing progress.

One click retakes. When every check passes, processing starts by itself; each stage gets its
own progress bar, and Cancel stops it at the next stage boundary.
"""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QFrame, QGridLayout, QGroupBox, QHBoxLayout, QLabel, QProgressBar, QPushButton, QVBoxLayout,
    QWidget,
)

from ui.capture import array_to_pixmap

#: Plain names for the pipeline's stage keys; unknown keys are shown as they come.
STAGE_NAMES = {
    "load": "Reading the pictures", "spectrum": "Measuring the stripes", "bias": "Evening out the light",
    "highpass": "Removing shading", "gabor": "Finding the stripes", "rectify": "Aligning the two cameras",
    "mask": "Outlining the torso", "landmark": "Finding the wide reference stripe",
    "labels": "Numbering the stripes", "edges": "Tracing stripe edges", "match": "Matching left and right",
    "gottlieb_shu": "Smoothing along the stripes", "triangulate": "Computing 3D points",
    "mesh": "Building the surface", "compare": "Comparing with the last visit",
    "assess": "Measuring against the reference", "corners": "Finding chessboard corners",
    "calibrate": "Calibrating", "simulate": "Simulating the capture",
}


#: The stages the clinic flow expects, in order (the pipeline's, then the comparisons).
PIPELINE_STAGES = ("load", "spectrum", "bias", "highpass", "gabor", "rectify", "mask", "landmark",
                   "labels", "edges", "match", "gottlieb_shu", "triangulate", "mesh", "assess")


def stage_label(stage: str) -> str:
    return STAGE_NAMES.get(stage, stage.replace("_", " ").capitalize())


class StageProgress(QWidget):
    """One progress bar per pipeline stage, added as the stages report in."""

    def __init__(self, parent: QWidget | None = None, *, compact: bool = False) -> None:
        super().__init__(parent)
        self.compact = compact
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        self.current = QLabel("")
        self.current.setObjectName("currentStage")
        self.current.setVisible(compact)
        outer.addWidget(self.current)
        self.overall = QProgressBar()
        self.overall.setObjectName("overallProgress")
        self.overall.setRange(0, 100)
        self.overall.setFormat("%p%")
        outer.addWidget(self.overall)
        self.grid = QGridLayout()
        self.grid_host = QWidget()
        self.grid_host.setLayout(self.grid)
        self.grid_host.setVisible(not compact)  # compact: one bar and the stage's name
        outer.addWidget(self.grid_host)
        self.bars: dict[str, QProgressBar] = {}
        self.order: list[str] = []
        self.done: set[str] = set()

    def reset(self, stages=PIPELINE_STAGES) -> None:
        """Clear, and lay out one row per expected stage up front: during processing only the
        bars' values change (adding widgets then would cost a relayout of the page)."""
        while self.grid.count():
            w = self.grid.takeAt(0).widget()
            if w is not None:
                w.deleteLater()
        self.bars.clear()
        self.order.clear()
        self.done: set[str] = set()
        self.overall.setValue(0)
        self.current.setText("")
        for st in stages:
            self._add_row(st)

    def _add_row(self, stage: str) -> QProgressBar:
        row = len(self.bars)
        lab = QLabel(stage_label(stage))
        lab.setObjectName(f"stageLabel_{stage}")
        bar = QProgressBar()
        bar.setObjectName(f"stage_{stage}")
        bar.setRange(0, 100)
        bar.setTextVisible(False)
        bar.setMaximumHeight(12)
        self.grid.addWidget(lab, row // 2, (row % 2) * 2)
        self.grid.addWidget(bar, row // 2, (row % 2) * 2 + 1)
        self.bars[stage] = bar
        return bar

    def update_stage(self, stage: str, fraction: float) -> None:
        """``progress(stage, fraction)`` from the library: a stage starting (or advancing).

        The pipeline reports each stage as it starts, with the overall fraction done; a new
        stage means the earlier ones are complete.
        """
        if stage == "done":
            self.finish()
            return
        self.overall.setValue(max(self.overall.value(), int(round(max(0.0, min(1.0, fraction)) * 100))))
        if stage not in self.bars:
            self._add_row(stage)
        if stage not in self.order:
            for prev in self.order:  # a new stage means the earlier ones are done
                if prev not in self.done:
                    self.bars[prev].setValue(100)
                    self.done.add(prev)
            self.order.append(stage)
            self.bars[stage].setValue(30)  # running
            if self.compact:
                self.current.setText(stage_label(stage) + "…")

    def finish(self) -> None:
        for st in self.order:
            self.bars[st].setValue(100)
            self.done.add(st)
        self.overall.setValue(100)
        if self.compact:
            self.current.setText("")


class ReviewPage(QWidget):
    """Thumbnails + QA checklist + processing progress with Cancel / Retake."""

    retake_requested = Signal()
    process_requested = Signal()
    cancel_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("reviewPage")
        outer = QVBoxLayout(self)
        outer.setContentsMargins(16, 8, 16, 8)
        self.title = QLabel("Checking the pictures…")
        self.title.setObjectName("pageTitle")
        outer.addWidget(self.title)
        thumbs = QHBoxLayout()
        self.left_thumb, self.right_thumb = QLabel(), QLabel()
        for t, name in ((self.left_thumb, "left"), (self.right_thumb, "right")):
            t.setObjectName(f"thumb_{name}")
            t.setMinimumSize(240, 160)
            t.setAlignment(Qt.AlignmentFlag.AlignCenter)
            t.setFrameShape(QFrame.Shape.StyledPanel)
            thumbs.addWidget(t, 1)
        outer.addLayout(thumbs, 2)

        body = QHBoxLayout()
        self.qa_box = QGroupBox("Quality checks")
        self.qa_layout = QVBoxLayout(self.qa_box)
        body.addWidget(self.qa_box, 1)
        self.proc_box = QGroupBox("Processing")
        pl = QVBoxLayout(self.proc_box)
        self.stages = StageProgress()
        pl.addWidget(self.stages)
        pl.addStretch(1)
        self.proc_message = QLabel("")
        self.proc_message.setWordWrap(True)
        self.proc_message.setObjectName("procMessage")
        pl.addWidget(self.proc_message)
        body.addWidget(self.proc_box, 1)
        outer.addLayout(body, 2)

        buttons = QHBoxLayout()
        self.retake_button = QPushButton("Retake")
        self.retake_button.setObjectName("retakeButton")
        self.retake_button.setMinimumHeight(56)
        self.retake_button.clicked.connect(self.retake_requested)
        self.process_button = QPushButton("Process anyway")
        self.process_button.setObjectName("processButton")
        self.process_button.setMinimumHeight(56)
        self.process_button.clicked.connect(self.process_requested)
        self.cancel_button = QPushButton("Cancel processing")
        self.cancel_button.setObjectName("cancelButton")
        self.cancel_button.setMinimumHeight(56)
        self.cancel_button.clicked.connect(self.cancel_requested)
        buttons.addWidget(self.retake_button, 1)
        buttons.addWidget(self.process_button, 1)
        buttons.addWidget(self.cancel_button, 1)
        outer.addLayout(buttons)
        self.qa_rows: dict[str, QLabel] = {}
        self.reset()

    def reset(self) -> None:
        self.title.setText("Checking the pictures…")
        self.left_thumb.clear()
        self.right_thumb.clear()
        self._clear_qa()
        self.stages.reset()
        self.proc_message.setText("")
        self.process_button.hide()
        self.cancel_button.hide()

    def _clear_qa(self) -> None:
        while self.qa_layout.count():
            w = self.qa_layout.takeAt(0).widget()
            if w is not None:
                w.deleteLater()
        self.qa_rows.clear()

    def set_images(self, left, right) -> None:
        for lab, img in ((self.left_thumb, left), (self.right_thumb, right)):
            pm = array_to_pixmap(img)
            h = max(120, lab.height() - 4)
            if pm.height() > h:
                pm = pm.scaledToHeight(h, Qt.TransformationMode.FastTransformation)
            lab.setPixmap(pm)

    def set_qa(self, qa) -> None:
        self._clear_qa()
        for c in qa.checks:
            mark = "✔" if c.ok else "✘"
            text = f"<b>{mark}</b> {c.text}" + ("" if c.ok else f"<br><i>{c.fix}</i>")
            lab = QLabel(text)
            lab.setWordWrap(True)
            lab.setObjectName(f"qa_{c.key}")
            lab.setProperty("level", "ok" if c.ok else "bad")
            self.qa_layout.addWidget(lab)
            self.qa_rows[c.key] = lab
        self.qa_layout.addStretch(1)
        if qa.ok:
            self.title.setText("The pictures look good — processing…")
        else:
            self.title.setText("Please retake: " + qa.failed()[0].text)
            self.process_button.show()
            self.retake_button.setFocus()

    def set_processing(self, running: bool) -> None:
        self.cancel_button.setVisible(running)
        self.process_button.hide()
        if running:
            if self.stages.order:  # processing again: fresh bars
                self.stages.reset()
            self.proc_message.setText("")

    def set_message(self, text: str) -> None:
        self.proc_message.setText(text)
