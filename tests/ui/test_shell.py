"""The app shell: start-up, settings persistence, error dialogs, the worker machinery."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

from bctscan.errors import Cancelled, DeviceError


def test_settings_persist_in_the_config_location(app, isolated_home):
    from bctscan_ui.settings import Settings

    s = Settings()
    s.projector_screen = 1
    s.calibration = "/somewhere/calib.json"
    s.scene = "hard"
    path = s.path()
    assert path.startswith(str(isolated_home)), path
    again = Settings()
    assert (again.projector_screen, again.calibration, again.scene) == (
        1,
        "/somewhere/calib.json",
        "hard",
    )


def test_library_error_becomes_a_plain_dialog_and_details_go_to_the_log(app, error_sink):
    from bctscan_ui import errors
    from bctscan_ui.logsetup import log_path

    try:
        raise DeviceError("left camera failed to capture: lens cap on")
    except DeviceError as exc:
        shown = errors.report(exc, title="The picture could not be taken")
    assert shown.what == "left camera failed to capture: lens cap on"
    assert "switched on" in shown.todo
    assert "Traceback" not in shown.what + shown.todo
    text = log_path().read_text()
    assert "Traceback" in text and "lens cap on" in text


def test_unexpected_error_says_where_the_log_is(app, error_sink):
    from bctscan_ui import errors
    from bctscan_ui.logsetup import log_path

    shown = errors.report(ZeroDivisionError("division by zero"))
    assert "unexpected" in shown.what.lower()
    assert str(log_path()) in shown.todo
    assert "ZeroDivisionError" not in shown.what + shown.todo


def test_error_dialog_is_non_blocking_and_readable(app, qtbot):
    from PySide6.QtWidgets import QApplication, QMessageBox

    from bctscan_ui import errors
    from bctscan_ui.errors import ErrorSink

    ErrorSink.instance().show_dialogs = True
    errors.report(DeviceError("right camera not connected"), title="Rig")
    boxes = [
        w for w in QApplication.topLevelWidgets() if isinstance(w, QMessageBox) and w.isVisible()
    ]
    assert boxes, "no dialog shown"
    box = boxes[-1]
    assert box.text() == "right camera not connected"
    assert "Traceback" not in box.text() + box.informativeText()
    box.close()


def test_job_reports_progress_result_and_cancel(app, qtbot):
    from bctscan_ui.workers import Job

    stages = []

    def work(progress, cancel):
        for i in range(5):
            progress("stage", i / 4)
        return 42

    job = Job(work)
    job.progress.connect(lambda s, f: stages.append(f))
    with qtbot.waitSignal(job.done, timeout=5000) as blocker:
        job.start()
    assert blocker.args == [42]
    assert stages == [0, 0.25, 0.5, 0.75, 1.0]

    started = threading.Event()

    def slow(progress, cancel):
        started.set()
        while not cancel.is_set():
            time.sleep(0.01)
        raise Cancelled("cancelled")

    job2 = Job(slow)
    job2.start()
    assert started.wait(5)
    with qtbot.waitSignal(job2.cancelled, timeout=5000):
        job2.cancel()


def test_startup_check_shows_the_window_and_reports_the_time(isolated_home):
    """`bctscan gui --startup-check`: from launching the command to the window shown with the
    event loop running (the heavy modules load afterwards, in the background). The 3 s target
    is measured against a bare Qt window by ``bench/bench_startup.py``, not here: a busy
    machine would make it fail by chance."""
    import os
    import re

    env = dict(os.environ, BCTSCAN_LAUNCH_TIME=repr(time.time()))
    res = subprocess.run(
        [sys.executable, "-m", "bctscan", "gui", "--startup-check"],
        capture_output=True,
        check=False,
        text=True,
        timeout=120,
        env=env,
    )
    assert res.returncode == 0, res.stderr
    m = re.search(r"running ([0-9.]+) s after launch", res.stdout)
    assert m, res.stdout
    seconds = float(m.group(1))
    print(f"\nstart-up: {seconds:.2f} s from launch to window")
    assert 0.0 < seconds < 120.0  # measured from this launch, not from some other clock
