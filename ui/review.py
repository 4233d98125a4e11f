"""After the shot: the two pictures, the quality checks in plain words, processing progress.

One click retakes. When every check passes, processing starts by itself; each stage gets its
own progress bar, and Cancel stops it at the next stage boundary.
"""

from __future__ import annotations

import time

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import (
    QFrame,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from .capture import array_to_pixmap

#: Plain names for the pipeline's stage keys; an unknown key becomes readable words
#: (:func:`stage_label`).
STAGE_NAMES = {
    "load": "Reading the pictures",
    "spectrum": "Measuring the stripes",
    "bias": "Evening out the lighting",
    "highpass": "Filtering the pictures",
    "gabor": "Finding the striped area",
    "rectify": "Aligning the two pictures",
    "mask": "Separating black and white stripes",
    "landmark": "Finding the landmark stripe",
    "labels": "Numbering the stripes",
    "edges": "Locating the stripe edges",
    "match": "Matching the two pictures",
    "pencil": "Checking against the projector",
    "centres": "Filling in between stripe edges",
    "gottlieb_shu": "Smoothing along the stripes",
    "triangulate": "Computing the 3D points",
    "islands": "Removing stray patches",
    "mesh": "Building the surface",
    "compare": "Comparing with the last visit",
    "assess": "Comparing with the reference",
    "corners": "Finding chessboard corners",
    "calibrate": "Calibrating",
    "simulate": "Simulating the capture",
    "shoot": "Taking the pictures",
    "save": "Saving the pictures",
    "check": "Checking the pictures",
}


def _pipeline_words() -> dict:
    """The pipeline's own words for its stages (:data:`bctscan.recon.STAGE_WORDS`), once the
    pipeline is loaded (it is not imported here: the start-up stays fast)."""
    import sys

    return dict(getattr(sys.modules.get("bctscan.recon"), "STAGE_WORDS", None) or {})


#: The surface's stages, in order (the pipeline's).
PIPELINE_STAGES = (
    "load",
    "spectrum",
    "bias",
    "highpass",
    "gabor",
    "rectify",
    "mask",
    "landmark",
    "labels",
    "edges",
    "match",
    "pencil",
    "gottlieb_shu",
    "triangulate",
    "mesh",
)
#: The comparisons after the surface (the last visit, then the reference / true surface).
COMPARE_STAGES = ("compare", "assess")
#: Stage bars per row (three keep the screen within 720 px high).
STAGE_COLUMNS = 3
#: Share of the overall bar the surface takes; the comparisons share the rest.
SURFACE_SHARE = 0.85

_WORDS = {
    "gottlieb": "Gottlieb",
    "shu": "Shu",
    "px": "pixels",
    "qa": "checks",
    "recon": "surface",
    "icp": "alignment",
    "roi": "breast region",
}


def stage_label(stage: str) -> str:
    """A readable name for a stage key ("some_new_stage" -> "Some new stage")."""
    words = _pipeline_words().get(stage)
    if words:
        return str(words)
    if stage in STAGE_NAMES:
        return STAGE_NAMES[stage]
    import re

    words = [w for w in re.split(r"[_\-\s.:/]+|(?<=[a-z])(?=[A-Z])", str(stage)) if w]
    words = [_WORDS.get(w.lower(), w.lower()) for w in words] or ["Working"]
    text = " ".join(words)
    return text[:1].upper() + text[1:]


def _clock_text(seconds: float) -> str:
    """12.3 -> '0:12'."""
    s = max(0, int(seconds))
    return f"{s // 60}:{s % 60:02d}"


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
        self.pipeline_stages: tuple = PIPELINE_STAGES
        self.compare_stages: tuple = ()

    def reset(self, stages=PIPELINE_STAGES + ("assess",), compare=("assess",)) -> None:
        """Clear, and lay out one row per expected stage up front: during processing only the
        bars' values change (adding widgets then would cost a relayout of the page).

        ``compare``: the comparison stages among ``stages``, which share the end of the bar."""
        self.pipeline_stages = tuple(st for st in stages if st not in COMPARE_STAGES)
        self.compare_stages = tuple(compare)
        while self.grid.count():
            item = self.grid.takeAt(0)
            w = item.widget() if item is not None else None
            if w is not None:
                w.deleteLater()
        self.bars.clear()
        self.order.clear()
        self.done = set()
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
        bar.setMinimumWidth(40)
        cols = STAGE_COLUMNS
        self.grid.addWidget(lab, row // cols, (row % cols) * 2)
        self.grid.addWidget(bar, row // cols, (row % cols) * 2 + 1)
        self.bars[stage] = bar
        return bar

    def update_stage(self, stage: str, fraction: float) -> None:
        """``progress(stage, fraction)`` from the library: a stage starting (or advancing).

        The pipeline reports each stage as it starts, with the overall fraction done; a new
        stage means the earlier ones are complete.
        """
        fraction = max(0.0, min(1.0, float(fraction)))
        if stage == "done":  # the surface is done; the comparisons follow (finish() = 100 %)
            self._advance(SURFACE_SHARE)
            return
        if stage in COMPARE_STAGES and self.compare_stages:
            i = self.compare_stages.index(stage) if stage in self.compare_stages else 0
            step = (1.0 - SURFACE_SHARE) / len(self.compare_stages)
            self._advance(SURFACE_SHARE + step * (i + fraction * 0.999))
        elif stage in self.pipeline_stages:
            self._advance(fraction * SURFACE_SHARE)
        else:  # calibration, simulation and other single jobs: their own fraction
            self._advance(fraction * (SURFACE_SHARE if self.compare_stages else 0.99))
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

    def _advance(self, overall: float) -> None:
        """Move the overall bar (never back, never to 100 % before :meth:`finish`)."""
        value = min(99, int(overall * 100))
        self.overall.setValue(max(self.overall.value(), value))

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
        self.title.setWordWrap(True)  # "Please retake: <why>" may be long
        outer.addWidget(self.title)
        thumbs = QHBoxLayout()
        self.left_thumb, self.right_thumb = QLabel(), QLabel()
        for t, name in ((self.left_thumb, "left"), (self.right_thumb, "right")):
            t.setObjectName(f"thumb_{name}")
            t.setMinimumSize(200, 100)
            t.setAlignment(Qt.AlignmentFlag.AlignCenter)
            t.setFrameShape(QFrame.Shape.StyledPanel)
            thumbs.addWidget(t, 1)
        outer.addLayout(thumbs, 2)

        body = QHBoxLayout()
        self.qa_box = QGroupBox("Quality checks")
        self.qa_layout = QVBoxLayout(self.qa_box)
        body.addWidget(self.qa_box, 2)
        self.proc_box = QGroupBox("Processing")
        pl = QVBoxLayout(self.proc_box)
        self.stages = StageProgress()
        pl.addWidget(self.stages)
        pl.addStretch(1)
        self.elapsed = QLabel("")
        self.elapsed.setObjectName("elapsed")
        pl.addWidget(self.elapsed)
        self.proc_message = QLabel("")
        self.proc_message.setWordWrap(True)
        self.proc_message.setObjectName("procMessage")
        pl.addWidget(self.proc_message)
        self._t0: float | None = None
        self._clock = QTimer(self)
        self._clock.setInterval(1000)
        self._clock.timeout.connect(self._tick)
        body.addWidget(self.proc_box, 3)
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
        self.cancel_button = QPushButton("Cancel processing (Esc)")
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
        self.elapsed.setText("")
        self._clock.stop()
        self.process_button.setText("Process anyway")
        self.process_button.hide()
        self.cancel_button.hide()

    def _clear_qa(self) -> None:
        while self.qa_layout.count():
            item = self.qa_layout.takeAt(0)
            w = item.widget() if item is not None else None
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
            self.title.setText("Pictures checked — computing the surface…")
        else:
            self.title.setText("Please retake: " + qa.failed()[0].text)
            self.process_button.show()
            self.retake_button.setFocus()

    def set_processing(self, running: bool, with_previous: bool = False) -> None:
        """Show (or stop showing) processing; ``with_previous``: the comparison with the last
        visit is one of the stages."""
        self.cancel_button.setVisible(running)
        self.process_button.hide()
        if running:
            self.lay_out_stages(with_previous)
            self.proc_message.setText("")
            if self.title.text() == "Processing cancelled" or self.title.text().startswith(
                "Please retake"
            ):
                self.title.setText("Computing the surface…")
            self._t0 = time.monotonic()
            self._tick()
            self._clock.start()
            self.cancel_button.setFocus()
        else:
            self._clock.stop()
            if self._t0 is not None:
                self.elapsed.setText(f"Took {_clock_text(time.monotonic() - self._t0)}.")
            self._t0 = None

    def lay_out_stages(self, with_previous: bool = False) -> None:
        """One bar per stage to come (only rebuilt when they differ, or after a run: building
        rows while processing would cost the event loop a relayout)."""
        compare = ("compare", "assess") if with_previous else ("assess",)
        wanted = PIPELINE_STAGES + compare
        if self.stages.order or tuple(self.stages.bars) != wanted:
            self.stages.reset(wanted, compare)

    def _tick(self) -> None:
        if self._t0 is not None:
            self.elapsed.setText(f"Elapsed {_clock_text(time.monotonic() - self._t0)}")

    def set_cancelled(self) -> None:
        """Processing was cancelled: say so, offer Process again and Retake."""
        self.title.setText("Processing cancelled")
        self.set_message("Processing cancelled. Retake (R), or process the same pictures again.")
        self.process_button.setText("Process again")
        self.process_button.show()
        self.retake_button.setFocus()

    def set_message(self, text: str) -> None:
        self.proc_message.setText(text)
