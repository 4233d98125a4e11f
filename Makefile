# The README's two commands: `make demo` and `make test`. Both create/reuse .venv themselves.
# `make test` runs the checks first (`make lint`); a failing check fails it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint check docs mypy-next venv bench screenshots bundle clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/bctscan demo --out demo-output

test: $(STAMP) lint
	@bash .ci/system-deps.sh
	$(BIN)/python -m pytest -q -p no:cacheprovider

# The lint and format gates cover the whole tree; the docstring gate (numpydoc sections on
# public functions) every module of the library.
LINT_PATHS := .
NUMPYDOC_PATHS := $(sort $(shell find bctscan -name '*.py'))

# The checks, with the tools already in .venv (offline; pre-commit runs this too). Rules:
# pyproject.toml [tool.ruff], [tool.mypy], [tool.importlinter], [tool.numpydoc_validation].
check:
	$(BIN)/ruff check $(LINT_PATHS)
	$(BIN)/ruff format --check $(LINT_PATHS)
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/numpydoc lint $(NUMPYDOC_PATHS)

lint: $(STAMP) check

# what mypy's strict mode still finds in the next package to make strict (not a gate; the
# project's config would ignore it, so this run uses none)
mypy-next: $(STAMP)
	-$(BIN)/mypy --config-file /dev/null --python-version 3.11 --strict --ignore-missing-imports \
		--follow-imports=silent -p bctscan.assess

# the API reference from the docstrings, into build/docs (warnings are errors; no network)
docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -q -b html -d build/docs-doctrees docs/api build/docs

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

screenshots: $(STAMP)
	$(BIN)/python -m pytest -q tests/ui -k screenshot --screenshots docs/screenshots

# the one-folder app dist/bctscan/ (bctscan + bctscan-gui) for this platform; see installers/README.md
bundle: $(STAMP)
	$(BIN)/python -c 'import PyInstaller' 2>/dev/null || $(BIN)/python -m pip install -q pyinstaller
	$(BIN)/python -m PyInstaller --noconfirm --clean --log-level WARN \
		--distpath dist --workpath build/pyinstaller installers/bctscan.spec

clean:
	rm -rf $(VENV) demo-output build dist *.egg-info .mypy_cache .ruff_cache
