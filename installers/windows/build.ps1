# Build the Windows bundle: run from the repository root in PowerShell.
# Note: libgphoto2 has no Windows build, so on Windows bctscan runs the virtual rig,
# folder replay and offline reprocessing; camera capture needs Linux or macOS.
$ErrorActionPreference = "Stop"
py -3.11 -m venv .build-venv
.\.build-venv\Scripts\python -m pip install --upgrade pip
.\.build-venv\Scripts\python -m pip install ".[gui,postgres]" pyinstaller
.\.build-venv\Scripts\pyinstaller --noconfirm installers\bctscan.spec
Write-Host "bundle in dist\bctscan"
