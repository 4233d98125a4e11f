"""Login: throttling, lock-out only an admin clears, the same answer (and time) for unknown
names, every failure audited; admins set passwords and disable accounts.

Real SQLite study (and PostgreSQL where the fixture says so). The throttle's wall clock is
replaced by a test clock (``_study._login_clock``: a boundary, so that waits of up to 30 s
need not be slept through); everything else is real.
"""

from __future__ import annotations

import datetime as dt
import statistics
import time

import pytest

import bctscan.store._auth as st
from bctscan.cli import main
from bctscan.errors import AccountLockedError, LoginError, LoginThrottledError, StoreError
from bctscan.store import Study
from tests.store.store_helpers import PASSWORD

WRONG = "not the password"


class Clock:
    def __init__(self) -> None:
        self.now = dt.datetime(2026, 5, 1, 8, 0, tzinfo=dt.UTC)

    def __call__(self) -> dt.datetime:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += dt.timedelta(seconds=seconds)


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    monkeypatch.setattr(st, "_login_clock", c)
    return c


def test_twenty_wrong_passwords_lock_the_account_until_an_admin_unlocks_it(study, clock):
    refusals = []
    for _ in range(20):
        clock.advance(31)  # past any wait: every try really checks a password
        with pytest.raises(LoginError) as err:
            study.login("nurse", WRONG)
        refusals.append(err.value)
    assert not any(isinstance(e, AccountLockedError) for e in refusals[:9])
    assert "now locked after 10 failed logins" in str(refusals[9])
    assert all(isinstance(e, AccountLockedError) for e in refusals[10:])
    clock.advance(86400)
    with pytest.raises(
        AccountLockedError, match=r"locked after 10 failed logins; an admin must unlock it"
    ):
        study.login("nurse", PASSWORD)  # the right password, refused while locked
    assert study.operator is None
    with pytest.raises(StoreError, match="nobody is logged in"):
        study.unlock_operator("nurse")
    study.login("admin", PASSWORD)
    nurse = {o.username: o for o in study.operators()}["nurse"]
    assert nurse.locked and nurse.failed_logins == 10  # what the accounts screen shows
    study.unlock_operator("nurse")
    assert study.login("nurse", PASSWORD).username == "nurse"
    study.login("admin", PASSWORD)
    with pytest.raises(StoreError, match="no failed logins to clear"):
        study.unlock_operator("nurse")  # the successful login cleared them


def test_growing_wait_says_when_to_try_again(study, clock):
    for _ in range(3):
        with pytest.raises(LoginError):
            study.login("nurse", WRONG)
    with pytest.raises(
        LoginThrottledError, match=r"too many failed logins for 'nurse': try again in 1 s"
    ) as err:
        study.login("nurse", PASSWORD)  # even the right password waits
    assert err.value.retry_after_s == 1
    clock.advance(1.5)
    with pytest.raises(LoginError):
        study.login("nurse", WRONG)  # 4th failure: 2 s
    with pytest.raises(LoginThrottledError, match="try again in 2 s"):
        study.login("nurse", PASSWORD)
    clock.advance(2)
    assert study.login("nurse", PASSWORD).role == "nurse"
    # unknown names are throttled the same way: nothing tells them apart
    for _ in range(3):
        with pytest.raises(LoginError, match="wrong user name or password, or account disabled"):
            study.login("nobody", WRONG)
    with pytest.raises(LoginThrottledError, match="try again in 1 s"):
        study.login("nobody", WRONG)


def test_every_failure_is_audited_with_the_name_and_never_the_password(study, clock):
    secret = "Tr0ub4dor&3-guess"
    for name in ("nurse", "ghost.user", "nurse", "nurse", "nurse"):
        with pytest.raises(LoginError):
            study.login(name, secret)
    study.login("admin", PASSWORD)
    failed = [e for e in study.audit() if e.action == "login-failed"]
    assert [e.detail["username"] for e in reversed(failed)] == [
        "nurse",
        "ghost.user",
        "nurse",
        "nurse",
        "nurse",
    ]
    reasons = {e.detail["reason"] for e in failed}
    assert reasons == {"wrong user name or password", "throttled"}
    assert all(secret not in repr(e) for e in study.audit(limit=1000))


def test_unknown_user_takes_as_long_as_a_wrong_password(tmp_path, monkeypatch):
    """A security property, not a speed target: the production argon2 settings, known and
    unknown names interleaved, each name tried once (no throttling), medians of 10."""
    monkeypatch.setattr(st, "_hasher", st._real_hasher)
    with Study.create(tmp_path / "s") as s:
        s.add_operator("admin", PASSWORD, "admin")
        s.login("admin", PASSWORD)
        for i in range(12):
            s.add_operator(f"user{i}", PASSWORD, "nurse")
        s.logout()

        def timed(name: str) -> float:
            t0 = time.perf_counter()
            with pytest.raises(LoginError):
                s.login(name, WRONG)
            return time.perf_counter() - t0

        timed("user11"), timed("warm-up")  # first calls pay one-off costs
        known, unknown = [], []
        for i in range(10):
            known.append(timed(f"user{i}"))
            unknown.append(timed(f"stranger{i}"))
    mk, mu = statistics.median(known), statistics.median(unknown)
    print(
        f"login refused: known name {mk * 1e3:.1f} ms, "
        f"unknown name {mu * 1e3:.1f} ms (medians of 10)"
    )
    assert abs(mu - mk) <= 0.3 * mk, f"unknown {mu * 1e3:.1f} ms vs known {mk * 1e3:.1f} ms"


def test_admin_sets_passwords_and_disables_accounts(study):
    study.set_password("nurse", "a brand new one")
    study.login("nurse", "a brand new one")
    with pytest.raises(StoreError, match="may not set others' passwords"):
        study.set_password("researcher", "whatever123")
    with pytest.raises(StoreError, match="current password is wrong"):
        study.set_password("nurse", "another new one", old_password=WRONG)
    study.set_password("nurse", "another new one", old_password="a brand new one")
    with pytest.raises(StoreError, match="may not disable operators"):
        study.disable_operator("researcher")
    study.login("admin", PASSWORD)
    with pytest.raises(StoreError, match="cannot disable your own account"):
        study.disable_operator("admin")
    study.disable_operator("nurse")
    with pytest.raises(LoginError, match="wrong user name or password, or account disabled"):
        study.login("nurse", "another new one")
    study.login("admin", PASSWORD)
    assert {o.username: o.active for o in study.operators()}["nurse"] is False
    study.enable_operator("nurse")
    assert study.login("nurse", "another new one").username == "nurse"
    study.login("admin", PASSWORD)
    actions = [
        (e.action, e.detail.get("username")) for e in study.audit() if e.entity_type == "operator"
    ]
    assert ("update", "nurse") in actions
    with pytest.raises(StoreError, match="no operator 'nobody'"):
        study.set_password("nobody", "whatever123")


def test_cli_unlock_set_password_disable(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BCTSCAN_STORE", str(tmp_path / "study"))
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    monkeypatch.setenv("BCTSCAN_NEW_PASSWORD", PASSWORD)
    assert main(["store", "init"]) == 0
    assert main(["store", "add-operator", "kim", "--role", "nurse"]) == 0
    with Study.open(tmp_path / "study") as s:
        for _ in range(3):
            with pytest.raises(LoginError):
                s.login("kim", WRONG)
    capsys.readouterr()
    assert main(["store", "unlock", "kim"]) == 0
    assert "unlocked kim" in capsys.readouterr().out
    assert main(["store", "unlock", "kim"]) != 0
    err = capsys.readouterr().err
    assert "no failed logins to clear" in err and len(err.splitlines()) == 1
    monkeypatch.setenv("BCTSCAN_NEW_PASSWORD", "kims new password")
    assert main(["store", "set-password", "kim"]) == 0
    assert main(["store", "disable-operator", "kim"]) == 0
    assert "disabled kim" in capsys.readouterr().out
    assert main(["store", "disable-operator", "admin"]) != 0
    assert "cannot disable your own account" in capsys.readouterr().err
    assert main(["store", "enable-operator", "kim"]) == 0
    with Study.open(tmp_path / "study") as s:
        assert s.login("kim", "kims new password").username == "kim"


def test_cli_lists_locked_operators(tmp_path, monkeypatch, capsys, clock):
    monkeypatch.setenv("BCTSCAN_STORE", str(tmp_path / "study"))
    monkeypatch.setenv("BCTSCAN_USER", "admin")
    monkeypatch.setenv("BCTSCAN_PASSWORD", PASSWORD)
    monkeypatch.setenv("BCTSCAN_NEW_PASSWORD", PASSWORD)
    assert main(["store", "init"]) == 0
    assert main(["store", "add-operator", "kim", "--role", "nurse"]) == 0
    with Study.open(tmp_path / "study") as s:
        for _ in range(10):
            clock.advance(31)
            with pytest.raises(LoginError):
                s.login("kim", WRONG)
    capsys.readouterr()
    assert main(["store", "list", "operators"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("kim"))
    assert "locked (bctscan store unlock)" in line
