# The README's two commands: `make demo` and `make test`. Both create/reuse .venv themselves.
# `make test` runs the checks first (`make lint`); a failing check fails it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint docs mypy-next venv bench screenshots bundle clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/bctscan demo --out demo-output

test: $(STAMP)
	@bash .ci/system-deps.sh
	$(BIN)/python -m pytest -q -p no:cacheprovider

# Which files each check covers is set in pyproject.toml: [tool.ruff] (extend-exclude lists the
# files not yet under the lint and format gates), [tool.mypy] (strict packages and per-module
# overrides), [tool.importlinter] (the layers) and [tool.numpydoc_validation] (with the paths
# below: public functions there need their Parameters / Returns sections).
NUMPYDOC_PATHS := bctscan/recon bctscan/calib bctscan/sim bctscan/io.py bctscan/errors.py \
	bctscan/constants.py bctscan/matrix.py

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports
	$(BIN)/numpydoc lint $(sort $(shell find $(NUMPYDOC_PATHS) -name '*.py'))

# what mypy's strict mode still finds in the next package to make strict (not a gate)
mypy-next: $(STAMP)
	-$(BIN)/mypy --strict | grep -E '^bctscan/assess/'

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
