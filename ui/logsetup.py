"""The app's log file, in the platform's state/log folder (details never go on screen)."""

from __future__ import annotations

import logging
import logging.handlers
from pathlib import Path

_PATH: Path | None = None


def log_dir() -> Path:
    """``$XDG_STATE_HOME/bctscan/log`` on Linux (Qt's StateLocation), its twin elsewhere."""
    from PySide6.QtCore import QStandardPaths

    loc = getattr(
        QStandardPaths.StandardLocation,
        "StateLocation",
        QStandardPaths.StandardLocation.AppLocalDataLocation,
    )
    base = QStandardPaths.writableLocation(loc) or str(Path.home() / ".bctscan")
    return Path(base) / "log"


def log_path() -> Path:
    return _PATH if _PATH is not None else log_dir() / "bctscan-gui.log"


def setup_logging(path: Path | None = None) -> Path:
    """Send the ``ui`` and ``bctscan`` loggers to a rotating log file; return its path."""
    global _PATH  # noqa: PLW0603  the app has one log file
    path = Path(path) if path else log_dir() / "bctscan-gui.log"
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.handlers.RotatingFileHandler(
        path, maxBytes=2_000_000, backupCount=3, encoding="utf-8"
    )
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    for name in ("bctscan_ui", "bctscan"):
        lg = logging.getLogger(name)
        for h in list(lg.handlers):
            if getattr(h, "_bctscan_gui", False):
                lg.removeHandler(h)
                h.close()
        handler._bctscan_gui = True  # type: ignore[attr-defined]
        lg.addHandler(handler)
        lg.setLevel(logging.INFO)
    _PATH = path
    return path
