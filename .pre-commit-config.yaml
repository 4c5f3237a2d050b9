# The same checks as `make lint`, before each commit: `make lint` installs the tools into .venv (at the
# versions requirements/lock.txt pins), then `.venv/bin/pre-commit install` puts the hook in place.
# Every hook is local and runs the venv's own ruff and mypy, so no hook downloads anything.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: mypy
        name: mypy (project settings)
        entry: .venv/bin/mypy
        language: system
        types_or: [python, pyi]
        pass_filenames: false
      - id: mypy-strict
        name: mypy --strict (api, core, errors, records)
        entry: .venv/bin/mypy --strict --follow-imports=silent --no-warn-unused-configs rotcli/api.py rotcli/core rotcli/errors.py rotcli/records.py
        language: system
        files: ^rotcli/(api|errors|records)\.py$|^rotcli/core/
        pass_filenames: false
