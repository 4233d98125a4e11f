"""Study operators: accounts, roles, login with throttling and lockout, passwords.

Part of :class:`bctscan.store.Study` (a mixin: it uses the study's transactions and audit).
"""

from __future__ import annotations

import datetime as _dt
import math
import re
import uuid

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from bctscan.errors import (
    AccountLockedError,
    InputError,
    LoginError,
    LoginThrottledError,
    StoreError,
)
from bctscan.store._base import StudyBase
from bctscan.store._common import CAN
from bctscan.store._models import (
    ROLES,
    LoginThrottleRow,
    OperatorRow,
    utcnow,
)
from bctscan.store._records import (
    Operator,
    aware,
)


def _hasher():
    """Make the password hasher: argon2id with OWASP's recommended minimum.

    19 MiB, 2 passes, 1 lane: ~50 ms on a clinic PC, so logging in stays quick; hashes made
    with other settings are upgraded at the next login.
    """
    from argon2 import PasswordHasher

    return PasswordHasher(time_cost=2, memory_cost=19456, parallelism=1)


THROTTLE_AFTER = 3  #: failed logins in a row after which each try must wait


LOCKOUT_AFTER = 10  #: failed logins in a row after which an admin must unlock the name


MAX_WAIT_S = 30  #: the longest wait between tries, seconds


_login_clock = utcnow  #: wall clock of the login throttle (UTC)


_DUMMY_HASHES: dict[tuple, str] = {}


def _dummy_hash(hasher) -> str:
    """Hash a random password with ``hasher``'s settings (made once per settings).

    Verifying an unknown user name against it takes as long as a wrong password for a known
    one.
    """
    key = (
        hasher.time_cost,
        hasher.memory_cost,
        hasher.parallelism,
        hasher.hash_len,
        hasher.salt_len,
    )
    if key not in _DUMMY_HASHES:
        _DUMMY_HASHES[key] = hasher.hash(uuid.uuid4().hex)
    return _DUMMY_HASHES[key]


class OperatorsMixin(StudyBase):
    """The operator accounts of a :class:`~bctscan.store.Study`."""

    # ------------------------------------------------------------------ operators ----
    def has_operators(self) -> bool:
        """Tell whether the first operator exists (the GUI shows a first-run form otherwise).

        Returns
        -------
        bool
            True once the study has at least one operator, active or not.
        """
        return self._tx(
            lambda s: bool(s.scalar(select(func.count()).select_from(OperatorRow))), write=False
        )

    def add_operator(
        self, username: str, password: str, role: str, *, full_name: str | None = None
    ) -> Operator:
        """Create a login; audited (never the password).

        Needs an admin logged in, except for the very first operator (who must be an admin).

        Parameters
        ----------
        username : str
            1-64 letters, digits or ``. _ @ -``.
        password : str
            At least 8 characters; stored only as an argon2id hash.
        role : str
            One of ``"nurse"``, ``"researcher"``, ``"admin"``.
        full_name : str, optional
            The operator's name, for display.

        Returns
        -------
        Operator
            The new, active operator.

        Raises
        ------
        bctscan.errors.InputError
            A malformed user name, an unknown role, or a password shorter than 8 characters.
        bctscan.errors.StoreError
            The first operator is not an admin; nobody is logged in or the operator is not
            an admin; or the user name is taken.
        """
        if not re.match(r"^[A-Za-z0-9._@-]{1,64}$", username or ""):
            raise InputError(f"user name {username!r} must be 1-64 letters, digits or . _ @ -")
        if role not in ROLES:
            raise InputError(f"role {role!r} is not one of {', '.join(ROLES)}")
        if not password or len(password) < 8:
            raise InputError("password must have at least 8 characters")
        digest = _hasher().hash(password)

        def fn(s: Session) -> Operator:
            n = s.scalar(select(func.count()).select_from(OperatorRow))
            if n == 0:
                if role != "admin":
                    raise StoreError("the first operator of a study must be an admin")
            else:
                self._require("add operators", "operators")
            if s.scalar(select(OperatorRow).where(OperatorRow.username == username)) is not None:
                raise StoreError(f"operator {username!r} already exists")
            row = OperatorRow(
                username=username,
                full_name=full_name,
                role=role,
                password_hash=digest,
                active=True,
                created_at=utcnow(),
            )
            s.add(row)
            s.flush()
            self._audit(s, "create", "operator", str(row.id), username=username, role=role)
            return self._op(row)

        return self._tx(fn)

    def login(self, username: str, password: str) -> Operator:
        """Check the password (argon2) and make this operator the one actions are recorded against.

        Failed logins are counted per user name (known or not) and audited (the name
        tried, never the password). From the 3rd failure in a row each further try must
        wait ``min(2**(n-3), 30)`` s; after 10 the name is locked until an admin runs
        :meth:`unlock_operator`. An unknown name costs the same time as a wrong password.
        Whoever was logged in before is logged out first, whatever the outcome.

        Parameters
        ----------
        username : str
            The user name.
        password : str
            The password.

        Returns
        -------
        Operator
            The logged-in operator (also :attr:`operator`).

        Raises
        ------
        LoginError
            Wrong user name or password, or account disabled (one message for all three).
        LoginThrottledError
            Too many failures just now: "try again in N s" (``retry_after_s``).
        AccountLockedError
            Locked after 10 failures; an admin must unlock it.
        """
        from argon2.exceptions import InvalidHashError, VerificationError

        self._operator = None
        now = _login_clock()

        def read(s: Session):
            row = s.scalar(select(OperatorRow).where(OperatorRow.username == username))
            thr = s.get(LoginThrottleRow, (username or "")[:64])
            return row, (
                (aware(thr.locked_until), aware(thr.locked_out_at)) if thr else (None, None)
            )

        row, (until, locked_out) = self._tx(read, write=False)
        if locked_out is not None:
            self._login_failed(username, "locked")
            raise AccountLockedError(
                f"login refused for {username!r}: locked after {LOCKOUT_AFTER} failed logins; "
                f"an admin must unlock it (bctscan store unlock {username})",
                username=username,
            )
        if until is not None and until > now:
            wait = max(1, math.ceil((until - now).total_seconds()))
            self._login_failed(username, "throttled")
            raise LoginThrottledError(
                f"too many failed logins for {username!r}: try again in {wait} s",
                username=username,
                retry_after_s=wait,
            )
        hasher = _hasher()
        known = row is not None and bool(row.password_hash)
        try:  # an unknown name is checked against a dummy hash: the same work, the same time
            ok = hasher.verify(row.password_hash if known else _dummy_hash(hasher), password or "")
        except (VerificationError, InvalidHashError):
            ok = False
        if row is None or not (ok and known and row.active):
            n = self._login_failed(username, "wrong user name or password", count=True)
            more = (
                f"; now locked after {LOCKOUT_AFTER} failed logins: an admin must unlock it"
                if n >= LOCKOUT_AFTER
                else ""
            )
            raise LoginError(
                f"login refused for {username!r}: wrong user name or password, or account "
                f"disabled{more}",
                username=username,
            )
        self._operator = self._op(row)

        def logged(s: Session) -> None:
            thr = s.get(LoginThrottleRow, username)
            if thr is not None:
                s.delete(thr)
            self._audit(s, "login", "operator", str(row.id))
            now = s.get(OperatorRow, row.id)
            if now is not None and _hasher().check_needs_rehash(row.password_hash or ""):
                now.password_hash = _hasher().hash(password)

        self._tx(logged)
        return self._operator

    def _login_failed(self, username: str, reason: str, *, count: bool = False) -> int:
        """Audit a refused login (the name tried, never the password).

        With ``count``, add it to the name's failures and set the wait or the lock. Returns
        the count.
        """
        now = _login_clock()
        name = (username or "")[:64]

        def fn(s: Session) -> int:
            n = 0
            if count:
                thr = s.scalar(
                    select(LoginThrottleRow)
                    .where(LoginThrottleRow.username == name)
                    .with_for_update()
                )
                if thr is None:
                    thr = LoginThrottleRow(username=name, failures=0)
                    s.add(thr)
                thr.failures = n = (thr.failures or 0) + 1
                thr.last_failure_at = now
                if n >= LOCKOUT_AFTER:
                    thr.locked_out_at = now
                elif n >= THROTTLE_AFTER:
                    thr.locked_until = now + _dt.timedelta(
                        seconds=min(2 ** (n - THROTTLE_AFTER), MAX_WAIT_S)
                    )
            else:
                thr = s.get(LoginThrottleRow, name)
                n = thr.failures if thr else 0
            self._audit(
                s, "login-failed", "operator", None, username=name, reason=reason, failures=n
            )
            return n

        return self._tx(fn, retry_integrity=True)

    def _operator_row(self, s: Session, username: str, *, for_update: bool = True) -> OperatorRow:
        q = select(OperatorRow).where(OperatorRow.username == username)
        row = s.scalar(q.with_for_update() if for_update else q)
        if row is None:
            raise StoreError(
                f"no operator {username!r} in study {self._display}; "
                "see 'bctscan store list operators'"
            )
        return row

    def set_password(
        self, username: str, new_password: str, *, old_password: str | None = None
    ) -> None:
        """Set an operator's password; audited (never the password).

        An admin may set anyone's; anyone may set their own, with ``old_password``.

        Parameters
        ----------
        username : str
            The operator whose password changes.
        new_password : str
            At least 8 characters.
        old_password : str, optional
            The current password; needed when a non-admin sets their own.

        Raises
        ------
        InputError
            The new password is shorter than 8 characters.
        StoreError
            Not allowed, unknown operator, or the old password is wrong.
        """
        from argon2.exceptions import InvalidHashError, VerificationError

        op = self._require("set passwords")
        if not new_password or len(new_password) < 8:
            raise InputError("password must have at least 8 characters")
        own = username == op.username
        if op.role not in CAN["operators"]:
            if not own:
                raise StoreError(
                    f"operator {op.username} ({op.role}) may not set others' passwords; "
                    "ask an admin"
                )
            row = self._tx(lambda s: self._operator_row(s, username, for_update=False), write=False)
            try:
                ok = bool(old_password) and _hasher().verify(row.password_hash or "", old_password)
            except (VerificationError, InvalidHashError):
                ok = False
            if not ok:
                raise StoreError("your current password is wrong; the password was not changed")
        digest = _hasher().hash(new_password)

        def fn(s: Session) -> None:
            row = self._operator_row(s, username)
            row.password_hash = digest
            self._audit(s, "update", "operator", str(row.id), username=username, changed="password")

        self._tx(fn)

    def disable_operator(self, username: str) -> None:
        """Stop an operator from logging in (admin); audited.

        Their history stays; an admin cannot disable themselves or the last active admin.
        Disabling an operator already disabled changes nothing.

        Parameters
        ----------
        username : str
            The operator to disable.

        Raises
        ------
        bctscan.errors.StoreError
            Not an admin, the operator is unknown, is the admin logged in, or is the last
            active admin.
        """
        self._set_active(username, False)

    def enable_operator(self, username: str) -> None:
        """Let a disabled operator log in again (admin); audited.

        Parameters
        ----------
        username : str
            The operator to enable.

        Raises
        ------
        bctscan.errors.StoreError
            Not an admin, or the operator is unknown.
        """
        self._set_active(username, True)

    def _set_active(self, username: str, active: bool) -> None:
        op = self._require(("enable" if active else "disable") + " operators", "operators")
        if not active and username == op.username:
            raise StoreError("you cannot disable your own account; ask another admin")

        def fn(s: Session) -> None:
            row = self._operator_row(s, username)
            if bool(row.active) == active:
                return
            if not active and row.role == "admin":
                admins = s.scalar(
                    select(func.count())
                    .select_from(OperatorRow)
                    .where(OperatorRow.role == "admin", OperatorRow.active.is_(True))
                )
                if (admins or 0) <= 1:
                    raise StoreError(
                        f"{username} is the last active admin; make another admin first"
                    )
            row.active = active
            self._audit(s, "update", "operator", str(row.id), username=username, active=active)

        self._tx(fn)

    def unlock_operator(self, username: str) -> None:
        """Clear a user name's failed logins, lifting the wait and the lock (admin). Audited.

        Parameters
        ----------
        username : str
            The user name (of an operator or not) whose failures are cleared.

        Raises
        ------
        StoreError
            Not an admin, or the name has no failed logins to clear.
        """
        self._require("unlock operators", "operators")

        def fn(s: Session) -> None:
            thr = s.get(LoginThrottleRow, username)
            if thr is None:
                raise StoreError(f"{username!r} has no failed logins to clear; nothing changed")
            s.delete(thr)
            self._audit(
                s,
                "update",
                "operator",
                None,
                username=username,
                unlocked=True,
                failures=thr.failures,
            )

        self._tx(fn)

    def logout(self) -> None:
        """Log the current operator out; later actions need a new :meth:`login`."""
        self._operator = None

    @property
    def operator(self) -> Operator | None:
        """The logged-in operator.

        Returns
        -------
        Operator or None
            The operator of the last successful :meth:`login`, or None.
        """
        return self._operator

    def operators(self) -> list[Operator]:
        """List every operator by user name, with their failed logins and lock (admin).

        Returns
        -------
        list of Operator
            Active and disabled operators, sorted by user name.

        Raises
        ------
        bctscan.errors.StoreError
            Nobody is logged in, or the operator is not an admin.
        """
        self._require("list operators", "operators")

        def fn(s: Session) -> list[Operator]:
            thr = {t.username: t for t in s.scalars(select(LoginThrottleRow))}
            out = []
            for r in s.scalars(select(OperatorRow).order_by(OperatorRow.username)):
                t = thr.get(r.username)
                out.append(
                    Operator(
                        r.id,
                        r.username,
                        r.role,
                        r.full_name,
                        bool(r.active),
                        t.failures if t else 0,
                        bool(t and t.locked_out_at is not None),
                    )
                )
            return out

        return self._tx(fn, write=False)
