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
    parser.addoption("--screenshots", default=None, metavar="DIR",
                     help="save screenshots of the main screens into DIR")


@pytest.fixture(autouse=True)
def isolated_home(tmp_path, monkeypatch):
    """Point HOME, the XDG folders and QSettings at a temporary folder."""
    home = tmp_path / "home"
    dirs = {"HOME": home, "XDG_CONFIG_HOME": home / ".config", "XDG_DATA_HOME": home / ".local/share",
            "XDG_STATE_HOME": home / ".local/state", "XDG_CACHE_HOME": home / ".cache",
            "XDG_RUNTIME_DIR": tmp_path / "run"}
    for k, v in dirs.items():
        v.mkdir(parents=True, exist_ok=True)
        monkeypatch.setenv(k, str(v))
    os.chmod(dirs["XDG_RUNTIME_DIR"], 0o700)
    from PySide6.QtCore import QSettings

    QSettings.setPath(QSettings.Format.IniFormat, QSettings.Scope.UserScope, str(dirs["XDG_CONFIG_HOME"]))
    return home


@pytest.fixture
def app(qapp, isolated_home):
    """The QApplication configured like the real app (names, style sheet, log file)."""
    from ui.app import icon, load_style
    from ui.logsetup import setup_logging

    qapp.setOrganizationName("bctscan")
    qapp.setApplicationName("bctscan")
    qapp.setWindowIcon(icon("bctscan"))
    qapp.setStyleSheet(load_style())
    setup_logging()
    return qapp


@pytest.fixture
def error_sink(app):
    """Errors are recorded here instead of opening a dialog."""
    from ui.errors import ErrorSink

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
