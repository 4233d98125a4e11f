"""Mannequin validation: the engineer's screen.

A capture of the rigid mannequin (from the rig, or simulated on the virtual rig), a
calibration (or calibrate from the capture's own chessboard views), and a reference: the
virtual capture's true surface, or another scanner's mesh (PLY/STL/OBJ, same frame or aligned
by ICP). Shows the surface coloured by distance to the reference, the side-view contour-error
plot, and the numbers (accuracy, coverage, contour error).
"""

from __future__ import annotations

import logging
from pathlib import Path

from PySide6.QtCore import QStandardPaths
from PySide6.QtWidgets import QCheckBox, QComboBox, QHBoxLayout, QPushButton, QWidget

from . import errors
from .offline import OfflineWindow, PathField
from .settings import Settings
from .workers import Job

log = logging.getLogger("bctscan_ui.validation")

MESHES = "Meshes (*.ply *.stl *.obj)"


class ValidationWindow(OfflineWindow):
    def __init__(self, settings: Settings, parent: QWidget | None = None) -> None:
        super().__init__("Mannequin validation", parent)
        self.setObjectName("validationWindow")
        self.settings = settings
        self.capture = PathField(
            folder=True, placeholder="capture folder of the mannequin", name="validationCapture"
        )
        sim_row = QWidget()
        sl = QHBoxLayout(sim_row)
        sl.setContentsMargins(0, 0, 0, 0)
        self.scene = QComboBox()
        self.scene.setObjectName("simScene")
        from .settings_dialog import scene_names

        self.scene.addItems(scene_names())
        self.sim_button = QPushButton("Simulate a mannequin capture")
        self.sim_button.setObjectName("simulateButton")
        self.sim_button.clicked.connect(self.simulate)
        sl.addWidget(self.scene)
        sl.addWidget(self.sim_button)
        sl.addStretch(1)
        self.calib = PathField(
            settings.calibration, filt="Calibration (*.json)", name="validationCalib"
        )
        self.own_calib = QCheckBox("calibrate from the capture's own chessboard views (calib/)")
        self.own_calib.setObjectName("ownCalib")
        self.own_calib.setChecked(True)
        self.reference = PathField(
            filt=MESHES,
            placeholder="empty: the virtual capture's true surface",
            name="validationReference",
        )
        self.icp = QCheckBox("align the reference to the scan (ICP) first")
        self.form.addRow("Capture", self.capture)
        self.form.addRow("", sim_row)
        self.form.addRow("Calibration", self.calib)
        self.form.addRow("", self.own_calib)
        self.form.addRow("Reference mesh", self.reference)
        self.form.addRow("", self.icp)
        try:
            import bctscan.sim

            self.sim_available = hasattr(bctscan.sim, "simulate")
        except ImportError:
            self.sim_available = False
        if not self.sim_available:
            self.sim_button.setEnabled(False)
            self.sim_button.setToolTip("the virtual rig is not installed")

    def simulate(self) -> None:
        base = Path(
            QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
        )
        scene = self.scene.currentText()
        scale = self.settings.scale
        n = (
            len(list((base / "mannequin").glob(f"{scene}-*")))
            if (base / "mannequin").is_dir()
            else 0
        )
        out = base / "mannequin" / f"{scene}-{n + 1:03d}"

        def fn(progress, cancel):
            from .procworker import shared

            progress("simulate", 0.0)
            return shared().call(
                "bctscan_ui.processing:simulate_capture",
                scene,
                str(out),
                scale,
                progress=progress,
                cancel=cancel,
            )

        self.message.setText(f"Simulating the '{scene}' mannequin (scale {scale})…")
        self.sim_button.setEnabled(False)
        job = Job(fn, "simulate", self)
        job.done.connect(self._simulated)
        job.failed.connect(lambda exc: errors.report(exc, title="Simulation", parent=self))
        job.finished.connect(lambda: self.sim_button.setEnabled(True))
        job.start()
        self._sim_job = job

    def _simulated(self, cf) -> None:
        self.capture.setText(str(cf.path))
        self.message.setText(f"Simulated capture in {cf.path}. Press Process.")

    def work(self):
        cap = self.capture.text()
        if not cap:
            self.message.setText("Choose the mannequin's capture folder (or simulate one).")
            return None
        capture_dir = Path(cap)
        own = self.own_calib.isChecked()
        calib_path, ref_path, icp = self.calib.text(), self.reference.text(), self.icp.isChecked()
        if not own and not calib_path:
            self.message.setText("Choose a calibration, or tick 'calibrate from the capture'.")
            return None

        def fn(progress, cancel):
            from .procworker import shared

            return shared().call(
                "bctscan_ui.processing:validate_capture",
                str(capture_dir),
                None if own else calib_path,
                ref_path or None,
                icp,
                progress=progress,
                cancel=cancel,
            )

        return fn

    def show_numbers(self, out) -> None:
        m = out.metrics
        lines = []
        run = m.get("run") or {}
        if run:
            size = f"{run['width_px']} x {run['height_px']} px"
            if "scale" in run:
                scene = f", virtual scene '{run['scene']}'" if run.get("scene") else ""
                lines.append(
                    f"Ran at scale {run['scale']:g} of the full image size ({size}{scene})."
                )
            else:
                lines.append(f"Ran on the images as captured ({size}).")
        if "accuracy" in m:
            a = {k: v for k, v in m["accuracy"].items()}

            def f(k, unit=" mm", pct=False):
                v = a.get(k)
                if v is None:
                    return "n/a"
                return f"{v:.1%}" if pct else f"{v:.3f}{unit}"

            lines.append(
                f"Surface: mean {f('mean')}, median {f('median')}, 95% {f('p95')}, max {f('max')}, "
                f"max in breast ROI {f('max_roi')}, gross errors (>5 mm) {a.get('n_gross')}, "
                f"coverage {f('coverage', pct=True)} (ROI {f('coverage_roi', pct=True)})."
            )
        if "contour" in m:
            c = m["contour"]
            fmt = lambda v: "n/a" if v is None else f"{v:.3f} mm"  # noqa: E731
            lines.append(
                f"Contour vs {c['source']}: ROI max {fmt(c['max_roi'])}, "
                f"ROI mean {fmt(c['mean_roi'])}, "
                f"all rows max {fmt(c['max'])}, rms {fmt(c['rms'])} over {c['n_rows']} rows "
                f"({c.get('n_uncovered', 0)} not covered by the scan, left out)."
            )
        self.numbers.setText("\n".join(lines))
