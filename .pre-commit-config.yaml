# Before each commit, the same checks as `make lint` (ruff lint and format, mypy, import
# layers, numpydoc sections) with the tools `make venv` installed in .venv (the [dev] extra):
# `make check` uses no network, so this works offline. Which files each check covers is set
# in one place, the Makefile (LINT_PATHS, NUMPYDOC_PATHS) and pyproject.toml.
#   .venv/bin/pre-commit install          # once per clone
#   .venv/bin/pre-commit run --all-files  # by hand
repos:
  - repo: local
    hooks:
      - id: make-check
        name: make check (ruff, ruff format, mypy, lint-imports, numpydoc)
        entry: make check
        language: system
        pass_filenames: false
        types: [python]
