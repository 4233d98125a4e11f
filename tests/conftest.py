"""Shared fixtures. Data is built by the tests, never downloaded.

``tests`` is a package: the fixture modules beside this file (``fixtures_*.py``) are pytest
plugins (``pytest_plugins`` below), so their fixtures reach every test folder; their helper
functions are imported by name (``from tests.fixtures_calib import SyntheticRig``), as are the
folders' own helpers (``tests.recon.recon_synth``, ``tests.store.store_helpers``). The
repository root is on ``sys.path`` through pytest's ``pythonpath`` setting (pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["tests.fixtures_assess", "tests.fixtures_calib", "tests.fixtures_sim"]

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` when present; tests that need it skip cleanly otherwise."""
    d = SHARED / "data"
    if not d.is_dir():
        pytest.skip("../shared/data is not present")
    return d


@pytest.fixture(autouse=True)
def _identity_key_outside_home(monkeypatch, tmp_path_factory):
    """Studies made by any test keep their identity key file in a temporary folder, never
    in the user's ~/.config (``$BCTSCAN_IDENTITY_KEY``; subprocesses inherit it)."""
    monkeypatch.setenv(
        "BCTSCAN_IDENTITY_KEY", str(tmp_path_factory.mktemp("identity-key") / "identity.key")
    )


def _no_display_reason() -> str | None:
    """Why a Qt window cannot be opened here (None when it can)."""
    import ctypes.util
    import os
    import shutil

    if os.environ.get("QT_QPA_PLATFORM") == "offscreen":
        return None
    if not os.environ.get("DISPLAY") and shutil.which("Xvfb") is None:
        return "Xvfb is not installed"
    if _QT_GUI_ERROR:
        return f"Qt's GUI module does not load ({_QT_GUI_ERROR})"
    libs = {
        "xcb-cursor": "libxcb-cursor0",
        "xcb-icccm": "libxcb-icccm4",
        "xcb-keysyms": "libxcb-keysyms1",
        "xkbcommon-x11": "libxkbcommon-x11-0",
    }
    missing = [pkg for lib, pkg in libs.items() if ctypes.util.find_library(lib) is None]
    if missing:
        return f"Qt's xcb libraries are missing ({', '.join(missing)})"
    return None


def _qt_gui_error() -> str | None:
    """Why PySide6's GUI module cannot be imported (no libGL/libEGL, no PySide6), or None."""
    try:
        import PySide6.QtGui  # noqa: F401
    except ImportError as exc:
        return str(exc).splitlines()[0]
    return None


_QT_GUI_ERROR = _qt_gui_error()


def pytest_addhooks(pluginmanager):
    """Without a loadable Qt GUI module pytest-qt would stop the whole run while configuring
    (it imports QtGui): leave it out, and the Qt tests skip with the reason."""
    if _QT_GUI_ERROR:
        for name in ("pytestqt", "pytest-qt"):
            plugin = pluginmanager.get_plugin(name)
            if plugin is not None:
                pluginmanager.unregister(plugin)


def pytest_collection_modifyitems(config, items):
    """Skip the tests that open a Qt window where none can be opened, saying what to install
    (``make test`` installs it when run as root), instead of aborting the whole run."""
    ui_dir = REPO / "tests" / "ui"
    gui = [
        it
        for it in items
        if {"qapp", "qtbot"} & set(getattr(it, "fixturenames", ()))
        or it.get_closest_marker("gui") is not None
        or ui_dir in Path(str(it.fspath)).parents
    ]
    if not gui:
        return
    why = _no_display_reason()
    if why is None:
        return
    mark = pytest.mark.skip(
        reason=f"{why}: run 'bash .ci/system-deps.sh' as root (make test does) "
        "or install xvfb and Qt's xcb libraries"
    )
    for it in gui:
        it.add_marker(mark)
