"""Accounts, logout, the idle lock, Settings and the study location: nobody is logged out
silently, nothing is created without asking, and a locked window keeps the scan."""

from __future__ import annotations

from pathlib import Path

import pytest

pytestmark = [pytest.mark.gui]


def _window(qtbot, settings):
    from bctscan_ui.main_window import MainWindow
    from bctscan_ui.rigs import RigHandle

    win = MainWindow(
        settings, rig_opener=lambda s, p: RigHandle(None, "none", problems=["no rig in this test"])
    )
    qtbot.addWidget(win)
    win.show()
    qtbot.waitUntil(lambda: win.rig_state is not None, timeout=20000)
    return win


def _to_capture(win, sid="BCT-0200"):
    panel = win.patient_panel
    panel.id_edit.setText(sid)
    panel.find_button.click()
    panel.new_visit_button.click()
    panel.start_button.click()
    assert win.stack.currentWidget() is win.capture_page


def _action(win, name):
    from PySide6.QtGui import QAction

    return win.findChild(QAction, name)


def test_logout_from_the_menu_clears_the_patient_and_blocks_capture(
    app, qtbot, settings, error_sink
):
    win = _window(qtbot, settings)
    assert not _action(win, "actionLogout").isEnabled()
    win.login("nurse.kim", "kim-pass-1")
    _to_capture(win)
    assert "BCT-0200" in win.who.text()
    _action(win, "actionLogout").trigger()
    assert win.who.text() == "No patient chosen" and win.session.patient is None
    assert win.operator_label.text() == "Not logged in" and win.login_button.isVisible()
    assert win.stack.currentWidget() is win.patient_panel
    assert "Logged out" in win.patient_panel.message.text()
    assert not win.capture_page.capture_button.isEnabled()
    assert error_sink.shown == []


def test_the_idle_lock_asks_for_the_password_and_keeps_the_scan(
    app, qtbot, settings, error_sink, screenshot
):
    settings.idle_lock_minutes = 0.01  # 0.6 s
    win = _window(qtbot, settings)
    win.login("nurse.kim", "kim-pass-1")
    _to_capture(win)
    qtbot.waitUntil(lambda: getattr(win, "_lock_dialog", None) is not None, timeout=10000)
    dlg = win._lock_dialog
    assert (
        dlg.isVisible()
        and dlg.isModal()
        and "nurse.kim" in dlg.findChildren(type(dlg.message))[0].text()
    )
    screenshot(dlg, "idle-lock")
    # nothing of the patient is on screen while locked, whatever happens behind
    assert not win.stack.isVisible() and win.locked_cover.isVisible() and win.who.text() == "Locked"
    win._render()
    assert win.who.text() == "Locked" and not win.stack.isVisible()
    dlg.reject()  # Esc does not unlock
    assert dlg.isVisible()
    dlg.password.setText("not-her-password")
    dlg.unlock_button.click()
    assert dlg.isVisible() and "Wrong user name or password" in dlg.message.text()
    dlg.password.setText("kim-pass-1")
    dlg.unlock_button.click()
    assert not dlg.isVisible() and win._lock_dialog is None
    # where she left off: same patient, same screen
    assert win.session.state == "positioning" and win.session.patient_id == "BCT-0200"
    assert win.stack.currentWidget() is win.capture_page and "BCT-0200" in win.who.text()
    assert win.logged_in
    win.idle.stop()


def test_settings_save_keeps_the_login_unless_the_study_changes(
    app, qtbot, settings, tmp_path, error_sink
):
    from bctscan_ui.settings_dialog import SettingsDialog

    win = _window(qtbot, settings)
    win.login("nurse.kim", "kim-pass-1")
    _to_capture(win)
    _action(win, "actionSettings").trigger()
    dlg = win._dialog
    assert isinstance(dlg, SettingsDialog)
    dlg.scene.setCurrentText("hard")
    dlg.accept()  # Save: same study
    assert win.logged_in and win.session.patient_id == "BCT-0200"
    assert win.operator_label.text().startswith("nurse.kim")

    from bctscan_ui.studyloc import create

    other = tmp_path / "other-study"
    with create(str(other)) as st:
        st.add_operator("admin", "admin-pass-1", "admin")
    _action(win, "actionSettings").trigger()
    dlg = win._dialog
    dlg.study.setText(str(other))
    dlg.accept()
    assert not win.logged_in and win.session.patient is None
    assert (
        str(other) in win.patient_panel.message.text()
        and "Log in" in win.patient_panel.message.text()
    )
    assert (
        win._login_dialog.isVisible()
        and str(other) in win._login_dialog.findChildren(type(win.patient_panel.message))[0].text()
    )
    assert (
        "sqlite:" not in win._login_dialog.findChildren(type(win.patient_panel.message))[0].text()
    )
    assert not win.capture_page.capture_button.isEnabled()
    win._login_dialog.close()


def test_a_missing_study_is_only_created_when_asked(
    app, qtbot, settings, tmp_path, error_sink, screenshot
):
    from PySide6.QtWidgets import QPushButton

    where = tmp_path / "new-study"
    settings.study = str(where)
    win = _window(qtbot, settings)
    win.patient_panel.id_edit.setText("BCT-0300")
    win.patient_panel.find_button.click()
    box = win._create_box
    assert box.isVisible()
    create = box.findChild(QPushButton, "createStudy")
    assert create.text() == f"Create a new study here: {where}"
    assert not where.exists()  # nothing created by merely opening
    screenshot(box, "create-study")
    box.findChild(QPushButton, "cancelCreate").click()
    assert not where.exists()
    # asked again, and this time the user creates it
    win.patient_panel.find_button.click()
    box = win._create_box
    box.findChild(QPushButton, "createStudy").click()
    assert (where / "study.sqlite").is_file()
    dlg = win._login_dialog
    assert dlg.isVisible() and dlg.first  # the first-run form: the administrator account
    dlg.close()
    assert error_sink.shown == []


def test_an_admin_adds_a_nurse_account(app, qtbot, settings, error_sink, screenshot):
    from bctscan_ui.accounts import AccountsDialog

    win = _window(qtbot, settings)
    win.login("nurse.kim", "kim-pass-1")
    assert not _action(win, "actionAccounts").isEnabled()  # nurses do not manage accounts
    win.logout()
    win.login("admin", "admin-pass-1")
    assert _action(win, "actionAccounts").isEnabled()
    _action(win, "actionAccounts").trigger()
    dlg = win._dialog
    assert isinstance(dlg, AccountsDialog)
    names = [dlg.list.item(i).text() for i in range(dlg.list.count())]
    assert any(n.startswith("nurse.kim") for n in names)
    dlg.username.setText("nurse.lee")
    dlg.role.setCurrentIndex(dlg.role.findData("nurse"))
    dlg.password.setText("lee-pass-12")
    dlg.confirm.setText("lee-pass-1")
    dlg.add_button.click()
    assert "differ" in dlg.message.text()
    dlg.confirm.setText("lee-pass-12")
    dlg.add_button.click()
    assert "nurse.lee added" in dlg.message.text(), dlg.message.text()
    assert dlg.current().username == "nurse.lee"
    screenshot(dlg, "accounts")
    from bctscan.errors import LoginError
    from bctscan.store import Study

    def can_log_in(password):
        with Study.open(Path(settings.study), create=False) as st:
            try:
                return st.login("nurse.lee", password) is not None
            except LoginError:
                return False

    assert can_log_in("lee-pass-12")
    # reset the password
    dlg.new_password.setText("lee-pass-99")
    dlg.reset_button.click()
    assert "New password set" in dlg.message.text(), dlg.message.text()
    assert can_log_in("lee-pass-99") and not can_log_in("lee-pass-12")
    # disable, then enable again
    assert not dlg.enable_button.isEnabled()
    dlg.disable_button.click()
    assert "disabled" in dlg.message.text() and "(disabled)" in dlg.list.currentItem().text()
    assert not can_log_in("lee-pass-99")
    dlg.enable_button.click()
    assert "can log in again" in dlg.message.text()
    # wrong passwords are shown and an admin unlocks them
    for _ in range(2):
        can_log_in("not-it-at-all")
    dlg.reload(select="nurse.lee")
    assert "wrong password" in dlg.list.currentItem().text()
    dlg.unlock_button.click()
    assert "unlocked" in dlg.message.text()
    assert can_log_in("lee-pass-99")
    # an admin cannot disable the account in use
    dlg.reload(select="admin")
    assert not dlg.disable_button.isEnabled()
    dlg.close()
    win.logout()
    assert error_sink.shown == []


def test_someone_else_at_a_locked_scanner_starts_afresh(app, qtbot, settings, error_sink):
    settings.idle_lock_minutes = 0.01
    win = _window(qtbot, settings)
    win.login("nurse.kim", "kim-pass-1")
    _to_capture(win, "BCT-0201")
    qtbot.waitUntil(lambda: getattr(win, "_lock_dialog", None) is not None, timeout=10000)
    win._lock_dialog.other_button.click()
    assert (
        not win.logged_in and win.session.patient is None and win.who.text() == "No patient chosen"
    )
    assert win.stack.isVisible() and win.stack.currentWidget() is win.patient_panel
    assert win._login_dialog.isVisible()
    win._login_dialog.close()
    win.idle.stop()
    assert error_sink.shown == []


def test_after_unlocking_a_result_waits_the_guard_again(
    app, qtbot, settings, sim_small, error_sink
):
    import numpy as np

    from bctscan.recon import Reconstruction
    from bctscan.recon import check_capture as check_pair
    from bctscan.rig import CaptureFolder
    from bctscan_ui.main_window import Shot
    from bctscan_ui.model import ResultData, depth_map
    from bctscan_ui.processing import ProcessOutput

    win = _window(qtbot, settings)
    win.login("nurse.kim", "kim-pass-1")
    _to_capture(win, "BCT-0202")
    cf = CaptureFolder(sim_small)
    left, right = cf.read("left"), cf.read("right")
    win.session.captured(Shot(cf, left, right, check_pair(left, right, cf.skew_s), cf.skew_s))
    win.session.checked()
    v = np.array([[0, 0, 1300], [10, 0, 1300], [0, 10, 1300.0]])
    f = np.array([[0, 1, 2]], np.int32)
    win._processed(
        win.session.processing(),
        ProcessOutput(Reconstruction(v, f), ResultData(v, f, [depth_map(v)], None, "", ""), {}),
    )
    view = win.result_view
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    win.lock()
    win._lock_dialog.password.setText("kim-pass-1")
    win._lock_dialog.unlock_button.click()
    assert win.stack.currentWidget() is view and view.isVisible()
    assert not view.accept_button.isEnabled()  # a click that unlocked does not also accept
    qtbot.waitUntil(view.accept_button.isEnabled, timeout=5000)
    win.idle.stop()
    view.clear()
