"""Rules of the house that code review alone would miss."""

import subprocess
import sys
import tomllib
from pathlib import Path

from setuptools import find_packages

REPO = Path(__file__).resolve().parents[1]


def test_import_contracts_hold():
    """Every import-linter contract in pyproject.toml is kept: bctscan/ never imports PySide6,
    pyvistaqt or the app; the pipeline and device layers point one way; no import cycles."""
    contracts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"][
        "contracts"
    ]
    lint = Path(sys.executable).with_name("lint-imports")
    res = subprocess.run([str(lint)], cwd=REPO, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
    assert f"{len(contracts)} kept, 0 broken" in res.stdout


def test_every_package_ships_in_the_wheel():
    """Each folder with an __init__.py under bctscan/ and ui/ is listed in pyproject.toml (the
    ui/ folder installs as bctscan_ui, so that no other package's "ui" can clash)."""
    setup = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(setup["packages"])
    assert setup["package-dir"]["bctscan_ui"] == "ui"
    found = set(find_packages(str(REPO), include=["bctscan", "bctscan.*"]))
    found |= {"bctscan_ui" + p[2:] for p in find_packages(str(REPO), include=["ui", "ui.*"])}
    assert found - listed == set(), f"add to [tool.setuptools] packages: {sorted(found - listed)}"


def test_suite_runs_where_qt_cannot_load(tmp_path):
    """On a machine without libGL (or PySide6) the README's test command still runs everything
    else and skips the Qt tests with the reason, instead of stopping while configuring."""
    (tmp_path / "sitecustomize.py").write_text(
        "import sys\n"
        "class _NoQtGui:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name in ('PySide6.QtGui', 'PySide6.QtWidgets', 'PySide6.QtTest'):\n"
        "            raise ImportError('libGL.so.1: cannot open shared object file')\n"
        "sys.meta_path.insert(0, _NoQtGui())\n"
    )
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-rs",
            "tests/ui/test_shell.py",
            "tests/test_io.py",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert "Qt's GUI module does not load (libGL.so.1" in res.stdout and " passed" in res.stdout


def test_tests_import_their_helpers_as_a_package_not_through_sys_path():
    """Fixture modules load as pytest plugins (``tests/conftest.py``) and helpers import as
    ``tests.<module>``: no test code puts a folder on ``sys.path`` (a subprocess's script
    held in a string may)."""
    import ast

    offenders = []
    for path in sorted((REPO / "tests").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr in ("insert", "append", "extend")
                and ast.unparse(node.func.value) == "sys.path"
            ):
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert offenders == [], "import from the tests package instead: " + ", ".join(offenders)
    conftest = ast.parse((REPO / "tests" / "conftest.py").read_text(encoding="utf-8"))
    plugins = next(
        ast.literal_eval(n.value)
        for n in conftest.body
        if isinstance(n, ast.Assign)
        and any(getattr(t, "id", "") == "pytest_plugins" for t in n.targets)
    )
    for name in plugins:
        assert (REPO / (name.replace(".", "/") + ".py")).is_file(), name


def test_the_readme_test_command_runs_the_checks_before_the_tests():
    """``make test`` (the README's test command, run by CI) depends on ``lint``, which runs
    ruff, ruff format, mypy, import-linter and numpydoc; CI builds the API docs after it."""
    import re

    make = (REPO / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^test: .*\blint\b", make, flags=re.M), "make test must depend on lint"
    assert re.search(r"^lint: .*\bcheck\b", make, flags=re.M)
    check = make.split("\ncheck:", 1)[1].split("\n\n", 1)[0]
    for tool in ("ruff check", "ruff format --check", "mypy", "lint-imports", "numpydoc lint"):
        assert f"$(BIN)/{tool}" in check, f"make check does not run {tool}"
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    assert "\nmake test\n" in ci and ci.index("\nmake test\n") < ci.index("\nmake docs\n")
    assert "make test" in (REPO / "README.md").read_text(encoding="utf-8")


def test_no_module_is_over_500_lines_without_a_reason_at_its_top():
    """Small modules by task: a longer one says why in its docstring ("... 500 lines ...")."""
    import ast

    root = REPO
    long = []
    for path in sorted([*(root / "bctscan").rglob("*.py"), *(root / "ui").rglob("*.py")]):
        text = path.read_text(encoding="utf-8")
        n = text.count("\n")
        doc = ast.get_docstring(ast.parse(text)) or ""
        if n > 500 and "500 lines" not in doc:
            long.append(f"{path.relative_to(root)}: {n} lines")
    assert not long, long
