"""``bctscan-gui`` / ``bctscan gui``: start the clinic app.

Start-up stays under 3 s by importing only Qt and the light parts of the library here; the
virtual rig's renderer, the pipeline, the store (SQLAlchemy) and the 3D view (VTK) are
imported when first used, in worker threads where they can be.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import cast

_T0 = time.perf_counter()


#: Keyboard focus must be plain to see: a thick amber frame on whatever has it.
FOCUS_STYLE = """
QPushButton:focus, QLineEdit:focus, QComboBox:focus, QDateEdit:focus, QDoubleSpinBox:focus,
QListWidget:focus, QCheckBox:focus { border: 3px solid #e8a317; }
QWidget#header QPushButton:focus { border: 3px solid #e8a317; }
"""


def load_style() -> str:
    """The app's Qt style sheet, shipped as ``bctscan.assets/style.qss``, plus the focus frame."""
    from importlib.resources import files

    try:
        base = files("bctscan.assets").joinpath("style.qss").read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError, OSError):
        base = ""
    return base + FOCUS_STYLE


def icon(name: str):
    """A QIcon from ``bctscan.assets/icons/<name>.svg`` (empty icon if absent)."""
    from importlib.resources import files

    from PySide6.QtGui import QIcon, QPixmap

    try:
        data = files("bctscan.assets").joinpath("icons", f"{name}.svg").read_bytes()
    except (FileNotFoundError, ModuleNotFoundError, OSError):
        return QIcon()
    pm = QPixmap()
    pm.loadFromData(data, "SVG")
    return QIcon(pm)


def make_app(argv: list[str] | None = None):
    """The QApplication, configured (names for QSettings/QStandardPaths, style, log, hooks)."""
    from PySide6.QtWidgets import QApplication

    from .errors import install_excepthook
    from .logsetup import setup_logging

    app = cast(QApplication | None, QApplication.instance())
    if app is None:
        app = QApplication(list(argv) if argv is not None else sys.argv[:1])
    app.setOrganizationName("bctscan")
    app.setApplicationName("bctscan")
    app.setApplicationDisplayName("bctscan")
    app.setWindowIcon(icon("bctscan"))
    app.setStyleSheet(load_style())
    setup_logging()
    install_excepthook()
    return app


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bctscan-gui", description="The bctscan clinic app.")
    p.add_argument("--scene", help="virtual rig scene to use when no cameras are connected")
    p.add_argument("--profile", help="rig profile file (JSON/YAML) to use this time")
    p.add_argument(
        "--startup-check",
        action="store_true",
        help="start, print the start-up time once the window is up, and quit",
    )
    # for installers: --startup-check, then one call in the processing helper process, the 3D
    # view's libraries and the camera list, each reported on one line (exit 1 if one fails)
    p.add_argument("--self-check", action="store_true", help=argparse.SUPPRESS)
    return p


def self_check() -> list[tuple[bool, str]]:
    """``--self-check``: (ok, line) for the helper process, the 3D view and the cameras."""
    out = []
    t = time.perf_counter()
    try:
        from .procworker import shared

        shared().warm(("bctscan.recon", "bctscan.store"))
        out.append((True, f"processing helper process answered in {time.perf_counter() - t:.1f} s"))
    except Exception as exc:  # noqa: BLE001  the startup check reports every failure as a line
        out.append((False, f"processing helper process failed: {type(exc).__name__}: {exc}"))
    try:
        import pyvista
        import pyvistaqt  # noqa: F401

        plotter = pyvista.Plotter(off_screen=True, window_size=[64, 64])
        sphere = (
            pyvista.Sphere()
        )  # drawn as the result view draws a surface: a colour map and its bar
        plotter.add_mesh(sphere, scalars=sphere.points[:, 2], cmap="viridis", show_scalar_bar=True)
        image = plotter.screenshot(return_img=True)
        plotter.close()
        if image is None or image.std() == 0:
            raise RuntimeError("the test render came out blank")
        vtk = ".".join(map(str, pyvista.vtk_version_info))
        out.append(
            (
                True,
                f"3D view: pyvista {pyvista.__version__}, VTK {vtk}, test render "
                f"{image.shape[1]}x{image.shape[0]} px",
            )
        )
    except Exception as exc:  # noqa: BLE001  the startup check reports every failure as a line
        out.append((False, f"3D view failed: {type(exc).__name__}: {exc}"))
    try:
        from bctscan.rig import list_cameras

        cams = list_cameras()
        out.append(
            (True, f"cameras on USB: {len(cams)}" + "".join(f"; {m} at {p}" for m, p in cams))
        )
    except Exception as exc:  # noqa: BLE001  the startup check reports every failure as a line
        out.append((False, f"camera listing failed: {type(exc).__name__}: {exc}"))
    return out


def main(argv: list[str] | None = None) -> int:
    import os

    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if (
        sys.platform.startswith("linux")
        and not os.environ.get("QT_QPA_PLATFORM")
        and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    ):
        print(
            "bctscan-gui: error: no display found (DISPLAY is not set); start it from the "
            "desktop, or over ssh with -X",
            file=sys.stderr,
        )
        return 2
    app = make_app()
    from PySide6.QtCore import QTimer

    from .main_window import MainWindow
    from .settings import Settings

    settings = Settings()
    if args.scene:
        settings.scene = args.scene
    if args.profile:
        settings.rig_profile = args.profile
    win = MainWindow(settings)
    win.show()
    failed = []
    if args.startup_check or args.self_check:

        def done() -> None:
            import os

            launched = os.environ.get("BCTSCAN_LAUNCH_TIME")  # time.time() when the command was run
            since = (
                f"{time.time() - float(launched):.2f} s after launch"
                if launched
                else f"{time.perf_counter() - _T0:.2f} s after ui.app was imported"
            )
            print(f"bctscan-gui: window shown and event loop running {since}", flush=True)
            if args.self_check:
                for ok, line in self_check():
                    print(f"bctscan-gui: {line}", flush=True)
                    failed.extend([] if ok else [line])
            win.close()
            app.quit()

        QTimer.singleShot(0, done)
    rc = app.exec()
    from .procworker import stop_shared
    from .workers import cancel_all

    stop_shared()
    cancel_all(wait_ms=60000)  # no worker thread may outlive the app
    return 1 if failed else rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
