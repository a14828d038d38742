# pre-commit install: ruff (configured in pyproject.toml) on every commit, as .ci/run does
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.8.6
    hooks:
      - id: ruff
