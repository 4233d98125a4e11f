"""The idle lock: after some minutes without a key press or click the window is covered and
the logged-in operator types the password again. Nothing of the scan in progress is lost."""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, QTimer, Signal
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)


def refusal_text(exc: BaseException) -> str:
    """A refused login in the words of the login screens (no command lines)."""
    import bctscan.errors as errors

    locked = getattr(errors, "AccountLockedError", None)
    throttled = getattr(errors, "LoginThrottledError", None)
    if locked is not None and isinstance(exc, locked):
        return (
            "This account is locked after too many wrong passwords. Ask an administrator to "
            "unlock it (File > Accounts)."
        )
    if throttled is not None and isinstance(exc, throttled):
        wait = getattr(exc, "retry_after_s", None)
        return (
            f"Too many wrong passwords: wait {wait} s, then try again."
            if wait
            else "Too many wrong passwords: wait a little, then try again."
        )
    login = getattr(errors, "LoginError", None)
    if login is not None and isinstance(exc, login):
        return "Wrong user name or password (or the account is disabled). Type them again."
    return str(exc)


def minutes_text(minutes: float) -> str:
    """10 -> '10 minutes'; 0.5 -> '30 seconds'."""
    if minutes < 1:
        s = max(1, round(minutes * 60))
        return f"{s} second{'s' if s != 1 else ''}"
    return f"{minutes:g} minute{'s' if minutes != 1 else ''}"


_INPUT_EVENTS = {
    QEvent.Type.KeyPress,
    QEvent.Type.MouseButtonPress,
    QEvent.Type.MouseMove,
    QEvent.Type.Wheel,
    QEvent.Type.TouchBegin,
}


class IdleWatcher(QObject):
    """Emits :attr:`idle` once no input reached the application for ``minutes``.

    Installed as an application-wide event filter; any key press, click, mouse move or wheel
    turn starts the count again.
    """

    idle = Signal()

    def __init__(self, minutes: float, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.timer = QTimer(self)
        self.timer.setSingleShot(True)
        self.timer.timeout.connect(self.idle)
        self.set_minutes(minutes)

    def set_minutes(self, minutes: float) -> None:
        """Lock after ``minutes`` without input (0 or less: never)."""
        self.minutes = float(minutes)
        self.timer.setInterval(max(1, int(self.minutes * 60_000)))
        self.restart()

    def restart(self) -> None:
        if self.minutes > 0:
            self.timer.start()
        else:
            self.timer.stop()

    def stop(self) -> None:
        self.timer.stop()

    def eventFilter(self, obj, event) -> bool:
        if event.type() in _INPUT_EVENTS and self.timer.isActive():
            self.timer.start()
        return False


class LockDialog(QDialog):
    """Covers the window until the operator's password is typed again.

    Emits :attr:`unlocked` on the right password and :attr:`switch_user` when someone else
    wants to log in (the window logs out then).
    """

    unlocked = Signal()
    switch_user = Signal()

    def __init__(
        self, adapter, username: str, minutes: float, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.setObjectName("lockDialog")
        self.setWindowTitle("Locked")
        self.setModal(True)
        self.adapter, self.username = adapter, username
        outer = QVBoxLayout(self)
        text = QLabel(
            f"The scanner locked itself after {minutes_text(minutes)} without use. "
            f"{username}, type your password to go on where you left off."
        )
        text.setWordWrap(True)
        outer.addWidget(text)
        form = QFormLayout()
        self.password = QLineEdit()
        self.password.setObjectName("unlockPassword")
        self.password.setEchoMode(QLineEdit.EchoMode.Password)
        self.password.returnPressed.connect(self.try_unlock)
        form.addRow("Password", self.password)
        outer.addLayout(form)
        self.message = QLabel("")
        self.message.setObjectName("unlockMessage")
        self.message.setProperty("level", "bad")
        self.message.setWordWrap(True)
        outer.addWidget(self.message)
        buttons = QDialogButtonBox()
        self.unlock_button = QPushButton("Unlock")
        self.unlock_button.setObjectName("unlockButton")
        self.unlock_button.setDefault(True)
        self.unlock_button.clicked.connect(self.try_unlock)
        self.other_button = QPushButton("Log in as someone else")
        self.other_button.setObjectName("switchUser")
        self.other_button.clicked.connect(self._switch)
        buttons.addButton(self.unlock_button, QDialogButtonBox.ButtonRole.AcceptRole)
        buttons.addButton(self.other_button, QDialogButtonBox.ButtonRole.ResetRole)
        outer.addWidget(buttons)
        self.password.setFocus()

    def try_unlock(self) -> None:
        from bctscan.errors import BctscanError

        try:
            self.adapter.login(self.username, self.password.text())
        except BctscanError as exc:
            self.message.setText(refusal_text(exc) + " Or log in as someone else.")
            self.password.clear()
            return
        self.unlocked.emit()
        self.accept()

    def reject(self) -> None:  # Esc does not unlock
        self.message.setText("Type your password to unlock.")

    def _switch(self) -> None:
        self.switch_user.emit()
        self.done(0)
