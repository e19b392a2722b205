# ruff on every commit: lint and import order, with the rules of pyproject.toml's [tool.ruff]
# (the same version as the dev extra's, which .ci/run uses). Set up once with:
#   pip install pre-commit && pre-commit install
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        args: [--fix]
