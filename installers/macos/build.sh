#!/usr/bin/env bash
# Build the macOS app with PyInstaller: run from the repository root.
# Result: dist/bctscan.app (double-click; the CLI is dist/bctscan.app/Contents/MacOS/bctscan)
# and the same programs as a plain folder in dist/bctscan/.
set -euo pipefail
python3 -m venv .build-venv
.build-venv/bin/pip install -q --upgrade pip
.build-venv/bin/pip install -q ".[gui,sim,postgres]" pyinstaller
# the app icon, from assets/icons/bctscan.svg (the spec picks up build/bctscan.icns)
.build-venv/bin/python installers/make_icon.py build/bctscan.icns
.build-venv/bin/python -m PyInstaller --noconfirm --clean --distpath dist --workpath build/pyinstaller \
  installers/bctscan.spec
test -x dist/bctscan.app/Contents/MacOS/bctscan-gui
echo "app in dist/bctscan.app"
