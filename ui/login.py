"""Operator login for the study (and, on a new study, creating its first admin account)."""

from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QVBoxLayout,
    QWidget,
)


class LoginDialog(QDialog):
    """Emits :attr:`logged_in` with the Operator once the study accepted the password."""

    logged_in = Signal(object)

    def __init__(
        self, adapter, username: str = "", parent: QWidget | None = None, *, where: str = ""
    ) -> None:
        super().__init__(parent)
        self.setObjectName("loginDialog")
        self.adapter = adapter
        self.first = not adapter.has_operators()
        self.setWindowTitle("Set up the study" if self.first else "Log in")
        outer = QVBoxLayout(self)
        text = (
            (
                "This study has no accounts yet. Create the administrator account; nurses' "
                "accounts can be added afterwards (File > Accounts)."
            )
            if self.first
            else f"Log in to the study in {where or 'this computer'}."
        )
        intro = QLabel(text)
        intro.setWordWrap(True)
        outer.addWidget(intro)
        form = QFormLayout()
        self.user = QLineEdit(username or ("admin" if self.first else ""))
        self.user.setObjectName("loginUser")
        self.password = QLineEdit()
        self.password.setObjectName("loginPassword")
        self.password.setEchoMode(QLineEdit.EchoMode.Password)
        form.addRow("User name", self.user)
        form.addRow("Password", self.password)
        self.confirm = QLineEdit()
        self.confirm.setEchoMode(QLineEdit.EchoMode.Password)
        if self.first:
            form.addRow("Password again", self.confirm)
        outer.addLayout(form)
        self.message = QLabel("")
        self.message.setObjectName("loginMessage")
        self.message.setProperty("level", "bad")
        self.message.setWordWrap(True)
        outer.addWidget(self.message)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.try_login)
        buttons.rejected.connect(self.reject)
        outer.addWidget(buttons)
        (self.password if self.user.text() else self.user).setFocus()

    def try_login(self) -> None:
        from bctscan.errors import BctscanError

        user, pw = self.user.text().strip(), self.password.text()
        if not user or not pw:
            self.message.setText("Type your user name and password.")
            return
        try:
            if self.first:
                if pw != self.confirm.text():
                    self.message.setText("The two passwords differ; type them again.")
                    return
                op = self.adapter.create_first_admin(user, pw)
            else:
                op = self.adapter.login(user, pw)
        except BctscanError as exc:
            from .lock import refusal_text

            self.message.setText(refusal_text(exc))
            self.password.clear()
            return
        self.logged_in.emit(op)
        self.accept()
