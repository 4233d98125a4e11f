# Build the Windows bundle: run from the repository root in PowerShell.
# libgphoto2 has no Windows build: pyproject.toml installs gphoto2 only off Windows
# (sys_platform != 'win32'), and on Windows bctscan runs the virtual rig, folder replay and
# offline reprocessing (the rig status says "no DSLR support on this platform yet");
# camera capture needs Linux or macOS.
$ErrorActionPreference = "Stop"
py -3.11 -m venv .build-venv
.\.build-venv\Scripts\python -m pip install --upgrade pip
if ($LASTEXITCODE -ne 0) { throw "pip upgrade failed" }
# the project's own dependencies, from pyproject.toml (gphoto2 is skipped here by its marker)
.\.build-venv\Scripts\python -m pip install ".[gui,sim,postgres]" pyinstaller
if ($LASTEXITCODE -ne 0) { throw "pip install failed" }
# the icon the spec uses (installers\windows\bctscan.ico), rendered again from the SVG
.\.build-venv\Scripts\python installers\make_icon.py installers\windows\bctscan.ico
if ($LASTEXITCODE -ne 0) { throw "icon generation failed" }
.\.build-venv\Scripts\python -m PyInstaller --noconfirm --clean --distpath dist --workpath build\pyinstaller installers\bctscan.spec
if ($LASTEXITCODE -ne 0) { throw "PyInstaller failed" }
Write-Host "bundle in dist\bctscan"
