"""Accounts (admins only): add nurse, researcher and admin accounts, reset a password,
disable an account. Every change is a call of the study store, which records it in the audit
log against the admin who made it."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

ROLE_LABELS = {"nurse": "Nurse", "researcher": "Researcher", "admin": "Administrator"}


class AccountsDialog(QDialog):
    """The admin's account screen.

    Parameters
    ----------
    study : bctscan.store.Study
        Open, with an admin logged in.
    """

    def __init__(self, study, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("accountsDialog")
        self.setWindowTitle("Accounts")
        self.study = study
        outer = QVBoxLayout(self)
        self.list = QListWidget()
        self.list.setObjectName("accountList")
        self.list.currentItemChanged.connect(lambda *_: self._selected())
        outer.addWidget(QLabel("Accounts of this study:"))
        outer.addWidget(self.list, 1)

        chosen = QGroupBox("The chosen account")
        cl = QFormLayout(chosen)
        self.new_password = QLineEdit()
        self.new_password.setObjectName("resetPassword")
        self.new_password.setEchoMode(QLineEdit.EchoMode.Password)
        self.new_password.setPlaceholderText("new password, at least 8 characters")
        self.reset_button = QPushButton("Reset password")
        self.reset_button.setObjectName("resetButton")
        self.reset_button.clicked.connect(self.reset_password)
        row = QHBoxLayout()
        row.addWidget(self.new_password, 1)
        row.addWidget(self.reset_button)
        cl.addRow("New password", row)
        self.disable_button = QPushButton("Disable this account")
        self.disable_button.setObjectName("disableButton")
        self.disable_button.clicked.connect(self.disable)
        self.enable_button = QPushButton("Enable this account again")
        self.enable_button.setObjectName("enableButton")
        self.enable_button.clicked.connect(self.enable)
        self.unlock_button = QPushButton("Unlock (after wrong passwords)")
        self.unlock_button.setObjectName("unlockAccount")
        self.unlock_button.clicked.connect(self.unlock)
        row2 = QHBoxLayout()
        for b in (self.disable_button, self.enable_button, self.unlock_button):
            row2.addWidget(b)
        cl.addRow("", row2)
        outer.addWidget(chosen)
        self._store_can("set_password", self.reset_button, self.new_password)
        self._store_can("disable_operator", self.disable_button)
        self._store_can("enable_operator", self.enable_button)
        self._store_can("unlock_operator", self.unlock_button)

        add = QGroupBox("Add an account")
        al = QFormLayout(add)
        self.username = QLineEdit()
        self.username.setObjectName("newUsername")
        self.username.setPlaceholderText("e.g. nurse.kim (letters, digits, . _ @ -)")
        self.role = QComboBox()
        self.role.setObjectName("newRole")
        for key, label in ROLE_LABELS.items():
            self.role.addItem(label, key)
        self.password = QLineEdit()
        self.password.setObjectName("newPassword")
        self.password.setEchoMode(QLineEdit.EchoMode.Password)
        self.confirm = QLineEdit()
        self.confirm.setObjectName("newPasswordAgain")
        self.confirm.setEchoMode(QLineEdit.EchoMode.Password)
        self.add_button = QPushButton("Add account")
        self.add_button.setObjectName("addAccount")
        self.add_button.clicked.connect(self.add)
        al.addRow("User name", self.username)
        al.addRow("Role", self.role)
        al.addRow("Password", self.password)
        al.addRow("Password again", self.confirm)
        al.addRow("", self.add_button)
        outer.addWidget(add)
        self.message = QLabel("")
        self.message.setObjectName("accountsMessage")
        self.message.setWordWrap(True)
        outer.addWidget(self.message)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(self.reject)
        outer.addWidget(buttons)
        self.reload()

    def _store_can(self, name: str, *widgets) -> None:
        if not hasattr(self.study, name):
            for w in widgets:
                w.setEnabled(False)
                w.setToolTip("This version of the study store cannot do this yet.")

    def _say(self, text: str, level: str = "ok") -> None:
        self.message.setText(text)
        self.message.setProperty("level", level)
        self.message.style().unpolish(self.message)
        self.message.style().polish(self.message)

    def reload(self, select: str | None = None) -> None:
        from bctscan.errors import BctscanError

        self.list.clear()
        try:
            ops = self.study.operators()
        except BctscanError as exc:
            self._say(str(exc), "bad")
            return
        for op in ops:
            state = "" if op.active else " (disabled)"
            if getattr(op, "locked", False):
                state += " (locked after wrong passwords)"
            elif getattr(op, "failed_logins", 0):
                state += (
                    f" ({op.failed_logins} wrong password{'s' if op.failed_logins != 1 else ''})"
                )
            item = QListWidgetItem(f"{op.username} · {ROLE_LABELS.get(op.role, op.role)}{state}")
            item.setData(Qt.ItemDataRole.UserRole, op)
            self.list.addItem(item)
            if op.username == select:
                self.list.setCurrentItem(item)
        self._selected()

    def current(self):
        item = self.list.currentItem()
        return item.data(Qt.ItemDataRole.UserRole) if item is not None else None

    def _selected(self) -> None:
        op = self.current()
        me = getattr(self.study.operator, "username", None)
        has = op is not None
        if hasattr(self.study, "set_password"):
            self.reset_button.setEnabled(has)
            self.new_password.setEnabled(has)
        if hasattr(self.study, "disable_operator"):
            self.disable_button.setEnabled(has and op.active and op.username != me)
        if hasattr(self.study, "enable_operator"):
            self.enable_button.setEnabled(has and not op.active)
        if hasattr(self.study, "unlock_operator"):
            self.unlock_button.setEnabled(
                has and (getattr(op, "locked", False) or getattr(op, "failed_logins", 0) > 0)
            )

    def add(self) -> None:
        from bctscan.errors import BctscanError

        user, pw = self.username.text().strip(), self.password.text()
        if pw != self.confirm.text():
            self._say("The two passwords differ; type them again.", "bad")
            return
        try:
            self.study.add_operator(user, pw, self.role.currentData())
        except BctscanError as exc:
            self._say(f"Not added: {exc}.", "bad")
            return
        for w in (self.username, self.password, self.confirm):
            w.clear()
        self._say(f"Account {user} added ({ROLE_LABELS[self.role.currentData()].lower()}).")
        self.reload(select=user)

    def reset_password(self) -> None:
        from bctscan.errors import BctscanError

        op = self.current()
        if op is None:
            return
        try:
            self.study.set_password(op.username, self.new_password.text())
        except BctscanError as exc:
            self._say(f"Password not changed: {exc}.", "bad")
            return
        self.new_password.clear()
        self._say(f"New password set for {op.username}.")

    def disable(self) -> None:
        from bctscan.errors import BctscanError

        op = self.current()
        if op is None:
            return
        try:
            self.study.disable_operator(op.username)
        except BctscanError as exc:
            self._say(f"Not disabled: {exc}.", "bad")
            return
        self._say(f"Account {op.username} is disabled: it can no longer log in.")
        self.reload(select=op.username)

    def enable(self) -> None:
        from bctscan.errors import BctscanError

        op = self.current()
        if op is None:
            return
        try:
            self.study.enable_operator(op.username)
        except BctscanError as exc:
            self._say(f"Not enabled: {exc}.", "bad")
            return
        self._say(f"Account {op.username} can log in again.")
        self.reload(select=op.username)

    def unlock(self) -> None:
        from bctscan.errors import BctscanError

        op = self.current()
        if op is None:
            return
        try:
            self.study.unlock_operator(op.username)
        except BctscanError as exc:
            self._say(f"Not unlocked: {exc}.", "bad")
            return
        self._say(f"Account {op.username} is unlocked: the wrong passwords are forgotten.")
        self.reload(select=op.username)
