# Local hooks: they run the ruff and mypy that `pip install -e '.[test]' --config-settings editable_mode=strict`
# installs (strict: mypy reads the installed gelsweep.api and gelsweep.db), so no hook
# repository has to be fetched. Install with `pre-commit install`; run on everything with
# `pre-commit run --all-files`.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check --fix
        entry: ruff check --fix --exit-non-zero-on-fix
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format
        entry: ruff format
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy (gelsweep.api, gelsweep.db)
        entry: mypy
        language: system
        files: ^(api|db)/
        pass_filenames: false
