"""The reference docs against the code: the constants docs/algorithm.md quotes, the names it cites, the scripts
every doc cites.

The constants table of docs/algorithm.md ("## Constants") has a value per variant and, in its ``code`` column, a
Python expression that gives the value from the code: ``V`` is the variant's
:class:`~imitlang.learning.multitask_learner.LearnerConfig`, ``learning``, ``speech``, ``world``, ``numerics``,
``evaluation`` and ``io`` are the sub-packages of ``imitlang`` (with the modules the expression names imported),
and the helpers below measure what the code holds as a literal. A change of either the doc or the code fails here.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

from imitlang.learning.demonstration import Demonstration
from imitlang.learning.ilogmr import ILOGMR
from imitlang.learning.multitask_learner import VARIANTS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
ALGORITHM = DOCS / "algorithm.md"
PACKAGES = ("learning", "speech", "world", "numerics", "evaluation", "io")


# --------------------------------------------------------------------- helpers the table's expressions may use


def default(function, parameter):
    """The default of a function's parameter."""
    return inspect.signature(function).parameters[parameter].default


def absolute_ridge(fit_gmm):
    """The ridge ``fit_gmm`` adds to a dimension of zero variance, over the mean variance of the dimensions."""
    x = np.column_stack([np.arange(8.0), np.zeros(8)])
    gmm = fit_gmm(x, 1, np.random.default_rng(0), compiled=False)
    return float(gmm.covariances[0, 1, 1] / np.mean(np.var(x, axis=0)))


def relative_ridge(fit_gmm):
    """The ridge ``fit_gmm`` adds to a dimension, relative to its variance (the absolute term taken away)."""
    x = np.column_stack([np.arange(8.0), np.zeros(8)])
    gmm = fit_gmm(x, 1, np.random.default_rng(0), compiled=False)
    var = np.var(x, axis=0)
    return float((gmm.covariances[0, 0, 0] - var[0] - absolute_ridge(fit_gmm) * var.mean()) / var[0])


def region_variance_floor(fit_task_regions):
    """The smallest variance ``fit_task_regions`` gives a task whose members agree exactly, over the pooled
    variance of the dimension (no floor or prior asked for)."""
    contexts = np.array([[0.0], [0.0], [1.0], [2.0]])
    regions = fit_task_regions(contexts, np.array([0, 0, 1, 1]), 2)
    return float(regions.variances[0, 0] / regions.pooled_variance[0])


def gmm_dimensions(framing):
    """Dimensions of the samples ILO-GMR fits its local mixture to, in a framing: task space, then outputs."""
    demo = Demonstration(np.column_stack([np.linspace(0, 1, 40), np.sin(np.linspace(0, 3, 40))]), np.zeros(2),
                         np.ones(3))
    policy = ILOGMR([demo], framing, 1.0, np.random.default_rng(0))
    return policy.inputs.shape[1] + policy.outputs.shape[1]


HELPERS = {"default": default, "absolute_ridge": absolute_ridge, "relative_ridge": relative_ridge,
           "region_variance_floor": region_variance_floor, "gmm_dimensions": gmm_dimensions}


# --------------------------------------------------------------------- reading the doc


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _unquote(cell: str) -> str:
    return cell[1:-1] if len(cell) > 1 and cell[0] == cell[-1] == "`" else cell


def constants_table() -> list[dict]:
    """The rows of the table under "## Constants" of docs/algorithm.md, as dicts by column name."""
    lines = ALGORITHM.read_text().splitlines()
    start = lines.index("## Constants")
    header = next(i for i in range(start, len(lines)) if lines[i].startswith("|"))
    names = [_unquote(c) for c in _cells(lines[header])]
    rows = []
    for line in lines[header + 2:]:
        if not line.startswith("|"):
            break
        rows.append(dict(zip(names, _cells(line))))
    return rows


def evaluate(expression: str, variant: str):
    """The value of a ``code`` cell for one variant."""
    for package, module in re.findall(rf"\b({'|'.join(PACKAGES)})\.(\w+)", expression):
        try:
            importlib.import_module(f"imitlang.{package}.{module}")
        except ModuleNotFoundError:
            pass  # an attribute of the package itself
    namespace = {p: importlib.import_module(f"imitlang.{p}") for p in PACKAGES}
    return eval(expression, {**namespace, **HELPERS, "V": VARIANTS[variant]})  # the doc's own table, not input


def same(documented, actual) -> bool:
    if isinstance(documented, (tuple, list)) and isinstance(actual, (tuple, list)):
        return len(documented) == len(actual) and all(same(a, b) for a, b in zip(documented, actual))
    if isinstance(documented, bool) or isinstance(actual, bool) or documented is None or actual is None:
        return documented is actual
    if isinstance(documented, (int, float)) and isinstance(actual, (int, float, np.number)):
        return math.isclose(documented, float(actual), rel_tol=1e-9, abs_tol=0.0)
    return documented == actual


ROWS = constants_table()


def test_the_constants_table_is_there_and_names_its_code():
    assert len(ROWS) >= 30
    for row in ROWS:
        assert {"constant", "paper", "default", "code"} <= set(row), row
        assert _unquote(row["code"]), row


@pytest.mark.parametrize("row", ROWS, ids=[r["constant"] for r in ROWS])
def test_each_constant_of_docs_algorithm_is_the_codes(row):
    for variant in ("paper", "default"):
        cell = _unquote(row[variant])
        if cell == "-":
            continue
        documented = ast.literal_eval(cell)
        actual = evaluate(_unquote(row["code"]), variant)
        assert same(documented, actual), f"{row['constant']} ({variant}): docs/algorithm.md says {cell}, " \
                                         f"the code ({row['code']}) gives {actual!r}"


# --------------------------------------------------------------------- names and scripts the docs cite


def _cited_names(text: str) -> set[str]:
    """Backticked dotted names that start with a sub-package of imitlang, e.g. ``learning.grouping.group``."""
    return {m for m in re.findall(r"`([\w.]+)`", text) if m.split(".")[0] in PACKAGES and "." in m}


def test_every_name_docs_algorithm_cites_exists():
    missing = []
    for name in sorted(_cited_names(ALGORITHM.read_text())):
        parts = name.split(".")
        for i in range(len(parts), 1, -1):
            try:
                obj = importlib.import_module("imitlang." + ".".join(parts[:i]))
            except ModuleNotFoundError:
                continue
            try:
                for part in parts[i:]:
                    obj = getattr(obj, part)
            except AttributeError:
                missing.append(name)
            break
        else:
            missing.append(name)
    assert not missing, f"docs/algorithm.md cites names the code does not have: {missing}"


def test_every_script_and_path_a_doc_cites_is_in_the_repository():
    documents = sorted(DOCS.rglob("*.md")) + [ROOT / "README.md"]
    pattern = re.compile(r"(?<![\w/.])((?:imitlang|services|tools|tests|docs)/[\w/.-]*\w)")
    missing = []
    for doc in documents:
        for path in pattern.findall(doc.read_text()):
            if not (ROOT / path).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {path}")
    assert not missing, missing
