# PyInstaller spec for the clinic app: `pyinstaller installers/bctscan.spec` from the repo root.
# Produces dist/bctscan/ with two executables: bctscan (CLI) and bctscan-gui (the app).
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_dynamic_libs

root = Path(SPECPATH).parent
datas = [(str(root / "assets"), "bctscan/assets")]
datas += collect_data_files("bctscan.store")   # Alembic migrations
binaries = collect_dynamic_libs("gphoto2")      # libgphoto2, camera drivers, port drivers
datas += collect_data_files("gphoto2", include_py_files=False)
hidden = ["vtkmodules.all", "pyvistaqt", "embreex", "sqlalchemy.dialects.sqlite",
          "sqlalchemy.dialects.postgresql", "argon2"]

def _analysis(script):
    return Analysis([str(root / script)], pathex=[str(root)], binaries=binaries, datas=datas,
                    hiddenimports=hidden, excludes=["tkinter"], noarchive=False)

cli = _analysis("installers/entry_cli.py")
gui = _analysis("installers/entry_gui.py")
MERGE((cli, "bctscan", "bctscan"), (gui, "bctscan-gui", "bctscan-gui"))

cli_exe = EXE(PYZ(cli.pure), cli.scripts, [], exclude_binaries=True, name="bctscan", console=True)
gui_exe = EXE(PYZ(gui.pure), gui.scripts, [], exclude_binaries=True, name="bctscan-gui",
              console=False, icon=str(root / "assets" / "bctscan.ico") if (root / "assets" / "bctscan.ico").exists() else None)
COLLECT(cli_exe, cli.binaries, cli.datas, gui_exe, gui.binaries, gui.datas, name="bctscan")
