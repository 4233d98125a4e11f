# The same checks as `make lint`, on the staged files, with the tools `make venv` installed
# in .venv (the [dev] extra): no hook downloads anything, so it works offline.
#   .venv/bin/pre-commit install          # once per clone
#   .venv/bin/pre-commit run --all-files  # by hand
# Which files each tool covers is set in pyproject.toml (see the Makefile's lint target).
repos:
  - repo: local
    hooks:
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --fix --force-exclude
        language: system
        types_or: [python, pyi]
      - id: numpydoc
        name: numpydoc sections
        entry: .venv/bin/numpydoc lint
        language: system
        files: ^bctscan/((recon|calib|sim)/.*|io|errors|constants|matrix)\.py$
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: import-linter
        name: import-linter (layers)
        entry: .venv/bin/lint-imports
        language: system
        types: [python]
        pass_filenames: false
