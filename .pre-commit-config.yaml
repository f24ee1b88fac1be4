# pre-commit install   (with the project's venv active: the hooks run the venv's tools, as `make lint` does)
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint)
        entry: ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff (format)
        entry: ruff format
        language: system
        types: [python]
      - id: import-linter
        name: import-linter (layering contracts)
        entry: lint-imports
        language: system
        pass_filenames: false
        types: [python]
      - id: mypy
        name: mypy (contracts and supervisor)
        entry: mypy
        language: system
        pass_filenames: false
        types: [python]
