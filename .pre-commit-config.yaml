# The checks of `make lint`, before each commit: `.venv/bin/pre-commit install` once
# (after `make setup`). Local hooks that call the tools `make setup` installed, at the
# versions constraints.txt and frontend/package-lock.json pin: nothing is fetched from
# a hook repository, which the development machines and CI cannot reach.
# Run them all by hand: `.venv/bin/pre-commit run --all-files`.
default_install_hook_types: [pre-commit]
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check backend contracts gateway training tests bench migrations
        language: system
        types_or: [python, pyi]
        pass_filenames: false
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check backend contracts gateway training tests bench migrations
        language: system
        types_or: [python, pyi]
        pass_filenames: false
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy contracts training gateway backend
        language: system
        types_or: [python, pyi, toml]
        pass_filenames: false
      - id: import-linter
        name: import-linter (docs/architecture.md's import rules)
        entry: make --no-print-directory lint-imports
        language: system
        types_or: [python, toml]
        pass_filenames: false
      - id: eslint
        name: eslint (frontend)
        entry: bash -c 'cd frontend && npm run lint --silent'
        language: system
        files: ^frontend/
        types_or: [ts, tsx, javascript, json]
        pass_filenames: false
