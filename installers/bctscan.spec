# PyInstaller spec for the clinic app: `make bundle`, or `pyinstaller installers/bctscan.spec`
# from the repository root. Produces dist/bctscan/ with two executables sharing one set of
# libraries: bctscan (the CLI) and bctscan-gui (the app); on macOS also dist/bctscan.app.
import shutil
import subprocess
import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_data_files, collect_submodules, get_package_paths

root = Path(SPECPATH).parent
# The app's sources are in ui/ and install as bctscan_ui (package-dir mapping, which the
# import analysis cannot see through an editable install): point it at them by that name.
_src = Path(workpath) / "src"
_src.mkdir(parents=True, exist_ok=True)
if not (_src / "bctscan_ui").exists():
    (_src / "bctscan_ui").symlink_to(root / "ui", target_is_directory=True)
# bctscan.assets (assets/ in the sources): the style sheet and icons, imported from these files
datas = [(str(root / "assets"), "bctscan/assets")]
# Alembic reads env.py, script.py.mako and versions/*.py from disk (script_location), not
# through the import system: ship the migrations folder as files, sources included.
datas += collect_data_files("bctscan.store", includes=["alembic.ini"])
datas += collect_data_files("bctscan.store.migrations", include_py_files=True,
                            excludes=["**/__pycache__"])

# python-gphoto2: libgphoto2 finds its camera drivers (camlibs/) and port drivers (iolibs/,
# vusb/ for the virtual camera) through CAMLIBS/IOLIBS, which gphoto2/__init__.py sets to
# folders next to itself. Ship the wheel's libgphoto2/ folder at the same place.
binaries = []
if sys.platform != "win32":
    _gp_dir = Path(get_package_paths("gphoto2")[1]) / "libgphoto2"
    for f in sorted(_gp_dir.rglob("*")):
        if f.is_file() and "__pycache__" not in f.parts:
            dest = str(Path("gphoto2", "libgphoto2", f.relative_to(_gp_dir).parent))
            (binaries if ".so" in f.name or f.suffix == ".dylib" else datas).append((str(f), dest))

# The CLI finds its commands with pkgutil and the processing helper imports its targets by
# name ("module:function"): ship every module of the library and of the app.
hidden = collect_submodules("bctscan", filter=lambda name: not name.startswith("bctscan.assets"))
hidden += collect_submodules("bctscan_ui")
hidden += [
    # the 3D view's renderer (pyvista imports the data model; rendering is loaded by name)
    "pyvistaqt", "vtkmodules.vtkRenderingOpenGL2", "vtkmodules.vtkInteractionStyle",
    "vtkmodules.vtkRenderingFreeType", "vtkmodules.vtkRenderingVolumeOpenGL2",
    "vtkmodules.vtkRenderingAnnotation",
    # the virtual rig's ray tracer (trimesh loads it by name)
    "embreex", "embreex.rtcore", "embreex.rtcore_scene", "embreex.mesh_construction",
    "sqlalchemy.dialects.sqlite", "sqlalchemy.dialects.postgresql", "argon2",
    "alembic.runtime.migration", "alembic.ddl.sqlite", "alembic.ddl.postgresql",
]
if sys.platform != "win32":
    hidden.append("gphoto2")
excludes = [
    "tkinter", "dask", "distributed", "pytest", "_pytest", "hypothesis", "pytestqt",
    "IPython", "jupyter", "ipywidgets", "notebook", "trame", "trame_vtk", "importlinter",
    "tests",
    "vtkmodules.web", "vtkmodules.test",
    # the development tools (the [dev] extra): never needed at run time; mypy's compiled
    # modules would be half collected, and a package probing for mypy would then fail
    "mypy", "mypyc", "sphinx", "numpydoc", "pre_commit", "ruff",
]

# VTK: only the modules the 3D view loads (pyvista, pyvistaqt: what the result view's tests
# import, and the filters and readers it may call on a surface), with the modules each of those
# imports in turn; the rest (VTK-m, HDF5, IOSS, PROJ, ...) is half of VTK's size.
VTK_KEEP = """
ChartsCore CommonColor CommonComputationalGeometry CommonCore CommonDataModel
CommonExecutionModel CommonMath CommonMisc CommonSystem CommonTransforms FiltersCore
FiltersExtraction FiltersGeneral FiltersGeometry FiltersHybrid FiltersModeling FiltersPoints
FiltersPython FiltersSources FiltersStatistics FiltersTexture FiltersVerdict IOCore IOExport
IOGeometry IOImage IOLegacy IOPLY IOXML IOXMLParser ImagingColor ImagingCore ImagingGeneral
ImagingHybrid ImagingMath ImagingSources InteractionStyle InteractionWidgets ParallelCore
PythonContext2D RenderingAnnotation RenderingContext2D RenderingContextOpenGL2 RenderingCore
RenderingFreeType RenderingHyperTreeGrid RenderingImage RenderingLabel RenderingLOD
RenderingMatplotlib RenderingOpenGL2 RenderingUI RenderingVolume RenderingVolumeOpenGL2
ViewsContext2D ViewsCore
""".split()
try:
    from _pyinstaller_hooks_contrib.utils.vtkmodules import _module_dependencies as _vtk_deps
except ImportError:  # another hooks version: ship all of VTK rather than guess
    _vtk_deps = None
if _vtk_deps is not None:
    keep, todo = set(), [f"vtkmodules.vtk{m}" for m in VTK_KEEP]
    while todo:
        m = todo.pop()
        if m not in keep:
            keep.add(m)
            todo += _vtk_deps.get(m, [])
    _vtk_dir = Path(get_package_paths("vtkmodules")[1])
    for f in _vtk_dir.glob("vtk*.so") if sys.platform != "win32" else _vtk_dir.glob("vtk*.pyd"):
        name = "vtkmodules." + f.name.split(".")[0]
        if name not in keep:
            excludes.append(name)

# One analysis for both programs: the app's script, with the CLI added as a hidden import;
# the CLI executable reuses its runtime hooks and swaps the entry script.
a = Analysis([str(root / "installers" / "entry_gui.py")], pathex=[str(root), str(_src)], binaries=binaries,
             datas=datas, hiddenimports=hidden, excludes=excludes, noarchive=False)
pyz = PYZ(a.pure)
gui_scripts = a.scripts
cli_scripts = [s for s in a.scripts if s[0] != "entry_gui"]
cli_scripts += [("entry_cli", str(root / "installers" / "entry_cli.py"), "PYSOURCE")]

icon = None
if sys.platform == "win32":
    # rendered from assets/icons/bctscan.svg by installers/make_icon.py (build.ps1 redoes it)
    icon = str(root / "installers" / "windows" / "bctscan.ico")
elif sys.platform == "darwin":
    _icns = root / "build" / "bctscan.icns"  # made by installers/macos/build.sh (make_icon.py)
    icon = str(_icns) if _icns.exists() else None

cli_exe = EXE(pyz, cli_scripts, [], exclude_binaries=True, name="bctscan", console=True,
              icon=icon)
gui_exe = EXE(pyz, gui_scripts, [], exclude_binaries=True, name="bctscan-gui", console=False,
              icon=icon)
# the app first: on macOS the .app's CFBundleExecutable is the first executable collected
coll = COLLECT(gui_exe, cli_exe, a.binaries, a.datas, name="bctscan")

# The VTK wheel's libraries carry their symbol tables (about 90 MB on Linux): strip those.
if sys.platform.startswith("linux") and shutil.which("strip"):
    for _lib in sorted((Path(DISTPATH) / "bctscan" / "_internal" / "vtkmodules").glob("*.so")):
        subprocess.run(["strip", "--strip-unneeded", str(_lib)], check=True)

if sys.platform == "darwin":
    app = BUNDLE(coll, name="bctscan.app", icon=icon, bundle_identifier="org.bctscan.app",
                 info_plist={"CFBundleDisplayName": "bctscan", "CFBundleShortVersionString": "0.1.0",
                             "NSHighResolutionCapable": True,
                             "NSCameraUsageDescription": "bctscan drives the scanner's cameras."})
