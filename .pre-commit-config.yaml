# The linters CI runs (.ci/run), from the project's own virtual environment: `pip install -e ".[all]"`,
# then `.venv/bin/pre-commit install` (on every commit) or `.venv/bin/pre-commit run --all-files`.
# Local hooks: the same ruff and mypy versions as CI, and nothing fetched at commit time.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
        require_serial: true
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false  # mypy checks the packages of pyproject.toml's [tool.mypy], as CI does
