# `pre-commit install` once; then every commit runs the same checks as CI's lint step.
# The hooks use the ruff installed in the project's environment (make install),
# so the version is the one pyproject pins and no hook is downloaded.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types: [python]
