"""Settings that persist in the platform's config location (QSettings, INI format).

On Linux that is ``$XDG_CONFIG_HOME/bctscan/bctscan.ini``. Tests point ``QSettings.setPath``
and the XDG variables at a temporary folder.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSettings, QStandardPaths

ORG = "bctscan"
APP = "bctscan"


def _data_dir() -> Path:
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)
    return Path(base or Path.home() / ".bctscan")


class Settings:
    """Typed access to the app's persistent settings.

    Keys
    ----
    rig/profile : str
        Rig profile file (JSON/YAML); empty = detect cameras, else the virtual rig.
    rig/scene : str
        Virtual rig scene name.
    rig/scale : float
        Virtual rig image scale (1.0 = full DSLR size).
    projector/screen : int
        Qt screen index for the projector slide (-1 = last screen).
    projector/screen_name : str
        The projector's screen by name (``HDMI-1``); wins over the index while a screen of
        that name is connected (screens are renumbered when one is plugged in or out).
        Empty: by index.
    calibration/path : str
        Stereo calibration JSON in force.
    folders/captures : str
        Working folder for new captures before they are accepted into the study.
    folders/study : str
        The study store (path or database URL).
    session/operator : str
        The last operator's user name (filled into the login form).
    session/idle_lock_minutes : float
        Lock the window after this many minutes without use (default 10; 0 = never).
    """

    def __init__(self, qsettings: QSettings | None = None) -> None:
        self.q = qsettings or QSettings(
            QSettings.Format.IniFormat, QSettings.Scope.UserScope, ORG, APP
        )

    def _get(self, key: str, default):
        v = self.q.value(key, default)
        if v is None:
            return default
        try:
            return type(default)(v)
        except (TypeError, ValueError):
            return default

    def _set(self, key: str, value) -> None:
        self.q.setValue(key, value)
        self.q.sync()

    # rig -----------------------------------------------------------------------------------
    @property
    def rig_profile(self) -> str:
        return self._get("rig/profile", "")

    @rig_profile.setter
    def rig_profile(self, v: str) -> None:
        self._set("rig/profile", str(v))

    @property
    def scene(self) -> str:
        return self._get("rig/scene", "default")

    @scene.setter
    def scene(self, v: str) -> None:
        self._set("rig/scene", str(v))

    @property
    def scale(self) -> float:
        return self._get("rig/scale", 0.5)

    @scale.setter
    def scale(self, v: float) -> None:
        self._set("rig/scale", float(v))

    @property
    def projector_screen(self) -> int:
        return self._get("projector/screen", -1)

    @projector_screen.setter
    def projector_screen(self, v: int) -> None:
        self._set("projector/screen", int(v))

    @property
    def projector_screen_name(self) -> str:
        return self._get("projector/screen_name", "")

    @projector_screen_name.setter
    def projector_screen_name(self, v: str) -> None:
        self._set("projector/screen_name", str(v))

    @property
    def calibration(self) -> str:
        return self._get("calibration/path", "")

    @calibration.setter
    def calibration(self, v: str) -> None:
        self._set("calibration/path", str(v))

    # folders -------------------------------------------------------------------------------
    @property
    def captures_dir(self) -> str:
        return self._get("folders/captures", str(_data_dir() / "captures"))

    @captures_dir.setter
    def captures_dir(self, v: str) -> None:
        self._set("folders/captures", str(v))

    @property
    def study(self) -> str:
        return self._get("folders/study", "")  # empty: the store's default location

    @study.setter
    def study(self, v: str) -> None:
        self._set("folders/study", str(v))

    @property
    def operator(self) -> str:
        return self._get("session/operator", "")

    @operator.setter
    def operator(self, v: str) -> None:
        self._set("session/operator", str(v))

    @property
    def idle_lock_minutes(self) -> float:
        """Minutes without use after which the window locks (0: never)."""
        return self._get("session/idle_lock_minutes", 10.0)

    @idle_lock_minutes.setter
    def idle_lock_minutes(self, v: float) -> None:
        self._set("session/idle_lock_minutes", float(v))

    def path(self) -> str:
        """Where these settings are stored on disk."""
        return self.q.fileName()
