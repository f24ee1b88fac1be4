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
      # both on the package as it installs (drivers/, controllers/ and profiles/ mapped into rig), as make lint runs
      # them: no static tool follows setuptools' package-dir mapping (scripts/stage_package.py)
      - id: import-linter
        name: import-linter (layering contracts)
        entry: sh -c 'python scripts/stage_package.py build/lint && cd build/lint && PYTHONPATH=. lint-imports --config ../../pyproject.toml'
        language: system
        pass_filenames: false
        types: [python]
      - id: mypy
        name: mypy (the whole package)
        entry: sh -c 'python scripts/stage_package.py build/lint && cd build/lint && mypy --config-file ../../pyproject.toml'
        language: system
        pass_filenames: false
        types: [python]
