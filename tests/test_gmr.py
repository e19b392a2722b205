"""EM and Gaussian Mixture Regression, equations (1) to (4)."""

import numpy as np
from scipy.stats import multivariate_normal

from imitlang.gmm import fit_gmm, gaussian_log_density
from imitlang.gmr import regress


def test_log_density_is_equation_one():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 3))
    cov = a @ a.T + np.eye(3)
    mean = rng.normal(size=3)
    x = rng.normal(size=(5, 3))
    np.testing.assert_allclose(gaussian_log_density(x, mean, cov), multivariate_normal(mean, cov).logpdf(x))


def test_one_component_gmr_is_linear_regression():
    for seed in range(5):
        rng = np.random.default_rng(seed)
        x = rng.normal(size=(30, 4))
        coef = rng.normal(size=(4, 3))
        v = x @ coef + rng.normal(size=3) + 0.1 * rng.normal(size=(30, 3))
        gmm = fit_gmm(np.hstack([x, v]), 1, rng, reg_covar=1e-12)
        queries = rng.normal(size=(7, 4))
        design = np.hstack([x, np.ones((30, 1))])
        beta, *_ = np.linalg.lstsq(design, v, rcond=None)
        expected = np.hstack([queries, np.ones((7, 1))]) @ beta
        np.testing.assert_allclose(regress(gmm, queries, 4), expected, rtol=1e-6, atol=1e-8)


def test_em_separates_two_clusters():
    rng = np.random.default_rng(1)
    a = rng.normal([0, 0], 0.1, size=(15, 2))
    b = rng.normal([3, 1], 0.1, size=(15, 2))
    gmm = fit_gmm(np.vstack([a, b]), 2, rng)
    means = gmm.means[np.argsort(gmm.means[:, 0])]
    np.testing.assert_allclose(means, [[0, 0], [3, 1]], atol=0.1)
    np.testing.assert_allclose(gmm.priors, [0.5, 0.5], atol=1e-6)


def test_thirty_points_never_give_a_singular_fit():
    rng = np.random.default_rng(2)
    # Duplicated points on a line in 7 dimensions: rank 1 data.
    t = np.repeat(rng.uniform(size=15), 2)
    x = np.outer(t, np.arange(1, 8))
    gmm = fit_gmm(x, 2, rng)
    assert np.all(np.isfinite(gmm.covariances))
    assert np.all(np.linalg.eigvalsh(gmm.covariances) > 0)
    assert np.all(np.isfinite(regress(gmm, x[:3, :4], 4)))


def test_two_component_gmr_follows_a_nonlinear_function():
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, size=(200, 1))
    v = np.abs(x)
    gmm = fit_gmm(np.hstack([x, v]), 2, rng)
    np.testing.assert_allclose(regress(gmm, np.array([[-0.7], [0.7]]), 1).ravel(), [0.7, 0.7], atol=0.1)
