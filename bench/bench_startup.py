"""Start-up time of the desktop app against a bare Qt window, both launched the same way.

    .venv/bin/python bench/bench_startup.py [--runs 5]

Each run launches a fresh interpreter and measures from the launch to the window shown with
its event loop running: ``python -m bctscan gui --startup-check`` (the app's heavy modules
load after that, in the background) and, as the peer, a script that imports PySide6, shows a
``QMainWindow`` and stops at the same point. Without a display both use Qt's offscreen
platform. Prints the medians, their ratio and the target (the app's window within 3 s of
the launch on a clinic laptop). Exits 0 whatever the numbers.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

PEER = r"""
import os, sys, time
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication, QMainWindow
app = QApplication(sys.argv)
w = QMainWindow()
w.resize(1280, 800)
w.show()
def ready():
    print(f"running {time.time() - float(os.environ['BCTSCAN_LAUNCH_TIME']):.3f} s after launch")
    app.quit()
QTimer.singleShot(0, ready)
app.exec()
"""


def _launch(cmd: list[str], env: dict[str, str]) -> float:
    env = dict(env, BCTSCAN_LAUNCH_TIME=repr(time.time()))
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, check=False)
    m = re.search(r"running ([0-9.]+) s after launch", res.stdout)
    if res.returncode != 0 or not m:
        raise SystemExit(f"{' '.join(cmd[:4])} failed ({res.returncode}):\n{res.stderr[-2000:]}")
    return float(m.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="launches of each (default 5)")
    args, _ = ap.parse_known_args()
    env = dict(os.environ)
    if not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY"):
        env["QT_QPA_PLATFORM"] = "offscreen"
    with tempfile.TemporaryDirectory() as home:
        env["HOME"] = home  # a first start: no settings, no remembered window
        app_s, peer_s = [], []
        for _ in range(args.runs):  # interleaved, so that a noisy moment hits both
            peer_s.append(_launch([sys.executable, "-c", PEER], env))
            app_s.append(_launch([sys.executable, "-m", "bctscan", "gui", "--startup-check"], env))
    a, p = statistics.median(app_s), statistics.median(peer_s)
    print(f"platform: {env.get('QT_QPA_PLATFORM', 'display ' + env.get('DISPLAY', '?'))}")
    runs = {k: ", ".join(f"{x:.2f}" for x in v) for k, v in (("app", app_s), ("peer", peer_s))}
    print(f"bctscan gui, launch to window:  median {a:.2f} s  (runs {runs['app']})")
    print(f"bare Qt window (peer):          median {p:.2f} s  (runs {runs['peer']})")
    print(f"ratio app / bare Qt: {a / p:.2f}   target: app within 3 s of the launch ({a:.2f} s)")


if __name__ == "__main__":
    main()
