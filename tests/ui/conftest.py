"""Fixtures for the desktop-app tests (pytest-qt, real widgets, under Xvfb via pytest-xvfb).

Every test gets its own HOME / XDG folders and QSettings path, so nothing touches the real
user's settings, log or study. Error dialogs are routed to an observable sink instead of
blocking. ``--screenshots DIR`` saves the main screens (``make screenshots``).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--screenshots",
        default=None,
        metavar="DIR",
        help="save screenshots of the main screens into DIR",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "screenshot: saves screenshots of a main screen (make screenshots)"
    )


def pytest_collection_modifyitems(config, items) -> None:
    """Tests using the ``screenshot`` fixture are marked, so ``-k screenshot`` selects them."""
    for item in items:
        if "screenshot" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.screenshot)


@pytest.fixture(autouse=True)
def isolated_home(tmp_path, monkeypatch):
    """Point HOME, the XDG folders and QSettings at a temporary folder."""
    home = tmp_path / "home"
    dirs = {
        "HOME": home,
        "XDG_CONFIG_HOME": home / ".config",
        "XDG_DATA_HOME": home / ".local/share",
        "XDG_STATE_HOME": home / ".local/state",
        "XDG_CACHE_HOME": home / ".cache",
        "XDG_RUNTIME_DIR": tmp_path / "run",
    }
    for k, v in dirs.items():
        v.mkdir(parents=True, exist_ok=True)
        monkeypatch.setenv(k, str(v))
    os.chmod(dirs["XDG_RUNTIME_DIR"], 0o700)
    from PySide6.QtCore import QSettings

    QSettings.setPath(
        QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(dirs["XDG_CONFIG_HOME"])
    )
    return home


@pytest.fixture
def app(qapp, isolated_home):
    """The QApplication configured like the real app (names, style sheet, log file)."""
    from bctscan_ui.app import icon, load_style
    from bctscan_ui.logsetup import setup_logging

    qapp.setOrganizationName("bctscan")
    qapp.setApplicationName("bctscan")
    qapp.setWindowIcon(icon("bctscan"))
    qapp.setStyleSheet(load_style())
    setup_logging()
    return qapp


@pytest.fixture
def error_sink(app):
    """Errors are recorded here instead of opening a dialog."""
    from bctscan_ui.errors import ErrorSink

    sink = ErrorSink.instance()
    sink.show_dialogs = False
    sink.shown.clear()
    yield sink
    sink.show_dialogs = True


@pytest.fixture
def screenshot(request):
    """``screenshot(widget, name)`` saves ``widget`` as DIR/name.png when --screenshots is given."""
    out = request.config.getoption("--screenshots")

    def save(widget, name: str) -> Path | None:
        if not out:
            return None
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{name}.png"
        from PySide6.QtWidgets import QApplication

        for _ in range(3):  # let pending layouts and repaints settle
            QApplication.processEvents()
        assert widget.grab().save(str(path)), f"could not save {path}"
        return path

    return save


class Heartbeat:
    """A QTimer ticking every ``interval_ms`` on the GUI thread; the longest gap between ticks
    is the longest the event loop stalled."""

    def __init__(self, interval_ms: int = 5) -> None:
        import time

        from PySide6.QtCore import QTimer

        self._time = time.perf_counter
        self.timer = QTimer()
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self._tick)
        self.gaps: list[float] = []
        self.when: list[float] = []
        self.last: float | None = None
        self.t0: float | None = None

    def _tick(self) -> None:
        now = self._time()
        if self.last is not None:
            self.gaps.append((now - self.last) * 1000.0)
            self.when.append(self.last - self.t0)
        self.last = now

    def worst(self, n: int = 5) -> list[tuple[float, float]]:
        """The ``n`` longest gaps as (seconds after start when it began, gap ms)."""
        order = sorted(range(len(self.gaps)), key=lambda i: -self.gaps[i])[:n]
        return [(round(self.when[i], 2), round(self.gaps[i], 1)) for i in order]

    def start(self) -> None:
        self.last = self.t0 = self._time()
        self.timer.start()
        import os

        if os.environ.get("BCTSCAN_STALL_STACKS"):
            import sys
            import threading
            import traceback

            main = threading.main_thread().ident
            self.stacks = getattr(self, "stacks", [])

            def watch():
                seen = None
                while self.timer.isActive() or seen is None:
                    import time

                    time.sleep(0.05)
                    if (
                        self.last is not None
                        and self._time() - self.last > 0.09
                        and seen != self.last
                    ):
                        seen = self.last
                        fr = sys._current_frames().get(main)
                        self.stacks.append(
                            (
                                round(self.last - self.t0, 2),
                                "".join(traceback.format_stack(fr)[-4:]),
                            )
                        )
                    if seen is None:
                        seen = 0

            self._dog = threading.Thread(target=watch, daemon=True)
            self._dog.start()

    def stop(self) -> None:
        self.timer.stop()
        self._tick()

    def pause(self) -> None:
        """Stop counting (e.g. while the test itself grabs a screenshot)."""
        self._tick()
        self.timer.stop()

    def resume(self) -> None:
        self.last = self._time()
        self.timer.start()

    @property
    def max_gap_ms(self) -> float:
        return max(self.gaps) if self.gaps else 0.0


@pytest.fixture
def heartbeat(app):
    hb = Heartbeat()
    yield hb
    hb.timer.stop()


def new_study(location):
    """Create a new, empty study (``Study.create``; older stores create on ``open``)."""
    from bctscan.store import Study

    return Study.create(location) if hasattr(Study, "create") else Study.open(location, create=True)


@pytest.fixture
def study_path(tmp_path, app):
    """A study with a nurse account (the admin creates it, as on a real first run)."""

    loc = tmp_path / "study"
    with new_study(loc) as st:
        st.add_operator("admin", "admin-pass-1", "admin")
        st.login("admin", "admin-pass-1")
        st.add_operator("nurse.kim", "kim-pass-1", "nurse")
    return loc


@pytest.fixture
def calib_file(calib_small, tmp_path) -> Path:
    """The virtual rig's calibration (estimated from its rendered chessboards) as a file."""
    p = tmp_path / "calibration.json"
    calib_small.save(p)
    return p


@pytest.fixture
def settings(app, study_path, tmp_path):
    from bctscan_ui.settings import Settings

    s = Settings()
    s.study = str(study_path)
    s.captures_dir = str(tmp_path / "captures")
    s.scale = 0.5
    s.scene = "default"
    return s


@pytest.fixture
def activate(qtbot):
    """``activate(window)``: make it the active window (Xvfb has no window manager to do it),
    so that its keyboard shortcuts and focus frame work as on a desktop."""
    return lambda window: _activate(qtbot, window)


def _activate(qtbot, window) -> None:
    from PySide6.QtWidgets import QApplication

    qtbot.waitExposed(window)
    window.windowHandle().requestActivate()
    try:
        qtbot.waitUntil(lambda: QApplication.activeWindow() is window, timeout=1000)
    except qtbot.TimeoutError:
        import warnings

        window.activateWindow()
        if QApplication.activeWindow() is not window:
            with warnings.catch_warnings():  # the only way to do a window manager's job here
                warnings.simplefilter("ignore", DeprecationWarning)
                QApplication.setActiveWindow(window)
        qtbot.waitUntil(lambda: QApplication.activeWindow() is window, timeout=2000)
