"""EM and Gaussian Mixture Regression, equations (1) to (4)."""

import numpy as np
from scipy.stats import multivariate_normal

from imitlang.learning.gmm import fit_gmm, gaussian_log_density
from imitlang.learning.gmr import regress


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


def test_gmr_equals_the_gmr_package_on_the_same_mixture():
    """Equations (2)-(4) against an independent implementation: ``gmr.GMM.predict`` (Fabisch)."""
    from gmr import GMM as PeerGMM

    rng = np.random.default_rng(5)
    for n_inputs, n_outputs in [(1, 1), (4, 3), (6, 3)]:
        x = rng.normal(size=(60, n_inputs))
        v = np.sin(x @ rng.normal(size=(n_inputs, n_outputs))) + 0.05 * rng.normal(size=(60, n_outputs))
        ours = fit_gmm(np.hstack([x, v]), 2, rng)
        peer = PeerGMM(n_components=2, priors=ours.priors, means=ours.means, covariances=ours.covariances)
        queries = rng.normal(size=(9, n_inputs))
        np.testing.assert_allclose(regress(ours, queries, n_inputs),
                                   peer.predict(np.arange(n_inputs), queries), rtol=1e-7, atol=1e-9)


def test_em_converges_where_scikit_learn_does():
    """EM against an independent implementation (``sklearn.mixture.GaussianMixture``) on standardised
    data, where both ridges are the same absolute term."""
    from sklearn.mixture import GaussianMixture

    rng = np.random.default_rng(6)
    x = np.vstack([rng.normal([0, 0, 0], [0.3, 0.5, 0.2], size=(40, 3)),
                   rng.normal([2, -1, 1], [0.4, 0.2, 0.3], size=(40, 3))])
    x = (x - x.mean(axis=0)) / x.std(axis=0)  # unit variance: our relative ridge is then absolute
    ours = fit_gmm(x, 2, rng, max_iter=500, tol=1e-13, reg_covar=1e-6)
    peer = GaussianMixture(2, covariance_type="full", reg_covar=1e-6 + 1e-9, tol=1e-13, max_iter=1000,
                           n_init=5, random_state=0).fit(x)
    order, peer_order = np.argsort(ours.means[:, 0]), np.argsort(peer.means_[:, 0])
    np.testing.assert_allclose(ours.priors[order], peer.weights_[peer_order], atol=1e-6)
    np.testing.assert_allclose(ours.means[order], peer.means_[peer_order], atol=1e-6)
    np.testing.assert_allclose(ours.covariances[order], peer.covariances_[peer_order], atol=1e-6)


def test_em_never_lowers_the_likelihood():
    """Without the ridge, each EM iteration can only raise the likelihood (Dempster et al. 1977)."""
    from scipy.special import logsumexp

    rng = np.random.default_rng(7)
    x = rng.normal(size=(30, 5))
    previous = -np.inf
    for n_iter in range(1, 12):
        gmm = fit_gmm(x, 2, np.random.default_rng(3), max_iter=n_iter, tol=-np.inf, reg_covar=1e-12)
        log_joint = np.log(gmm.priors)[:, None] + gaussian_log_density(x, gmm.means, gmm.covariances)
        likelihood = logsumexp(log_joint, axis=0).mean()
        assert likelihood >= previous - 1e-9
        previous = likelihood
