#!/usr/bin/env bash
# Build the macOS app bundle folder with PyInstaller: run from the repository root.
set -euo pipefail
python3 -m venv .build-venv
.build-venv/bin/pip install -q --upgrade pip
.build-venv/bin/pip install -q ".[gui,postgres]" pyinstaller
.build-venv/bin/pyinstaller --noconfirm installers/bctscan.spec
echo "bundle in dist/bctscan"
