"""Task regions and relevance scores (section II-D)."""

import numpy as np
import pytest
from scipy.stats import norm

from imitlang.learning.selection import fit_task_regions, log_relevance, select_task, speech_switch_fraction


def _contexts():
    # Two tasks told apart by dimension 0 (an object coordinate); dimension 1 is
    # speech: task 0 always hears ~1, task 1 hears anything.
    ctx = np.array([[0.0, 1.0], [0.1, 1.02], [-0.1, 0.98], [5.0, 0.2], [5.1, 0.9], [4.9, 0.5]])
    labels = np.array([0, 0, 0, 1, 1, 1])
    return ctx, labels


def test_log_relevance_is_sum_of_gaussian_log_densities():
    ctx, labels = _contexts()
    regions = fit_task_regions(ctx, labels, 2)
    q = np.array([0.05, 0.99])
    expected = [np.sum(norm.logpdf(q, ctx[labels == t].mean(0), np.sqrt(ctx[labels == t].var(0)))) for t in (0, 1)]
    np.testing.assert_allclose(log_relevance(regions, q), expected)
    assert select_task(regions, q) == 0
    assert select_task(regions, np.array([5.0, 0.99])) == 1


def test_variance_floor_and_prior():
    ctx, labels = _contexts()
    pooled = ctx.var(axis=0)
    floored = fit_task_regions(ctx, labels, 2, variance_floor=0.5)
    assert np.all(floored.variances >= 0.5 * pooled - 1e-12)
    shrunk = fit_task_regions(ctx, labels, 2, variance_prior=3.0)
    raw = ctx[labels == 0].var(axis=0)
    np.testing.assert_allclose(shrunk.variances[0], (3 * raw + 3.0 * pooled) / 6)


def test_wrong_context_shape_is_refused():
    regions = fit_task_regions(*_contexts(), 2)
    with pytest.raises(ValueError, match="shape"):
        log_relevance(regions, np.zeros(3))


def test_speech_switch_fraction_tells_which_task_speech_triggers():
    # Tasks 0 and 1 share the object region and differ by word; task 2 has its
    # own object region and hears random sounds.
    rng = np.random.default_rng(0)
    rows, labels = [], []
    for t, (obj, word) in enumerate([(0.0, 0.0), (0.0, 1.0), (5.0, None)]):
        for _ in range(4):
            speech = rng.uniform(-1, 2) if word is None else word + rng.normal(0, 0.02)
            rows.append([obj + rng.normal(0, 0.3), speech])
            labels.append(t)
    ctx, labels = np.array(rows), np.array(labels)
    regions = fit_task_regions(ctx, labels, 3, variance_floor=0.05, variance_prior=2.0)
    fraction = speech_switch_fraction(regions, ctx, labels, slice(1, None))
    assert fraction[0] > 0.25 and fraction[1] > 0.25
    assert fraction[2] < 0.25


def test_predictive_scores_are_student_t_log_densities():
    from scipy.stats import t as student

    ctx, labels = _contexts()
    regions = fit_task_regions(ctx, labels, 2, variance_prior=2.0, predictive=True)
    q = np.array([0.3, 0.9])
    pooled = ctx.var(axis=0)
    expected = []
    for task in (0, 1):
        rows = ctx[labels == task]
        var = (3 * rows.var(axis=0) + 2.0 * pooled) / 5 * (1 + 1 / 3)
        expected.append(np.sum(student.logpdf(q, df=3 + 2.0 - 1, loc=rows.mean(axis=0), scale=np.sqrt(var))))
    np.testing.assert_allclose(log_relevance(regions, q), expected)
    # Polynomial tails: ten scales out costs far less than under the Gaussian.
    gaussian = fit_task_regions(ctx, labels, 2, variance_prior=2.0)
    far = np.array([0.0, 1.0 + 10 * np.sqrt(gaussian.variances[0, 1])])
    assert log_relevance(regions, far)[0] > log_relevance(gaussian, far)[0] + 20
