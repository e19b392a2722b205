"""Gaussian mixture models fitted by Expectation Maximization (numpy).

ILO-GMR (paper II-E) fits a small mixture (M = 2) to the N = 30 samples
nearest the current state at every control tick, so EM here is short and
robust rather than general: full covariances, a relative ridge on every
covariance so that 30 points in 7 or 9 dimensions never give a singular
matrix, a k-means++ start drawn from a passed ``numpy.random.Generator``
(each sample then belongs to its nearest start), and at most 30 iterations.

References
----------
.. [1] Dempster, A. P., Laird, N. M., Rubin, D. B. (1977). Maximum likelihood
   from incomplete data via the EM algorithm. Journal of the Royal
   Statistical Society B 39(1).
.. [2] Arthur, D., Vassilvitskii, S. (2007). k-means++: the advantages of
   careful seeding. SODA.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

__all__ = ["GMM", "fit_gmm", "gaussian_log_density"]


@dataclass(frozen=True)
class GMM:
    """Parameters ``lambda_i = (mu_i, Sigma_i, alpha_i)`` of a mixture (II-E).

    Attributes
    ----------
    priors : array, shape (n_components,)
        ``alpha_i``, summing to 1.
    means : array, shape (n_components, n_dims)
    covariances : array, shape (n_components, n_dims, n_dims)
    """

    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    @property
    def n_components(self) -> int:
        return len(self.priors)


def gaussian_log_density(x: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Log of equation (1), for any dimension, for one or several Gaussians.

    Parameters
    ----------
    x : array, shape (n_samples, n_dims)
    mean : array, shape (n_dims,) or (n_components, n_dims)
    covariance : array, shape (n_dims, n_dims) or (n_components, n_dims, n_dims)

    Returns
    -------
    log_density : array, shape (n_samples,) or (n_components, n_samples)
    """
    single = np.ndim(mean) == 1
    means = np.atleast_2d(mean)
    covs = covariance[None] if single else covariance
    d = x.shape[1]
    chol = np.linalg.cholesky(covs)  # (k, d, d)
    centred = (x[None, :, :] - means[:, None, :]).transpose(0, 2, 1)  # (k, d, n)
    z = np.linalg.solve(chol, centred)
    log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
    out = -0.5 * (np.sum(z**2, axis=1) + log_det[:, None] + d * np.log(2 * np.pi))
    return out[0] if single else out


def fit_gmm(
    x: np.ndarray,
    n_components: int,
    rng: np.random.Generator,
    max_iter: int = 30,
    tol: float = 1e-4,
    reg_covar: float = 1e-3,
) -> GMM:
    """Fit a Gaussian mixture to data with EM.

    Parameters
    ----------
    x : array, shape (n_samples, n_dims)
    n_components : int
    rng : numpy.random.Generator
        Picks the initial means among the samples (k-means++ style).
    max_iter : int
    tol : float
        Stop when the mean log-likelihood improves by less than this.
    reg_covar : float
        Ridge added to each covariance, relative to the data variance of each
        dimension (plus a tiny absolute term), so that no covariance is
        singular, even for duplicated samples.

    Returns
    -------
    gmm : GMM
    """
    x = np.asarray(x, dtype=float)
    n, d = x.shape
    if n < n_components:
        raise ValueError(f"{n} samples cannot fit {n_components} components")
    var = np.var(x, axis=0)
    ridge = np.diag(reg_covar * var + 1e-9 * (np.mean(var) + 1e-12))

    # k-means++ start: spread the initial means, assign each sample to the nearest.
    centres = [x[rng.integers(n)]]
    for _ in range(1, n_components):
        d2 = np.min([np.sum((x - c) ** 2, axis=1) for c in centres], axis=0)
        total = d2.sum()
        centres.append(x[rng.choice(n, p=d2 / total)] if total > 0 else x[rng.integers(n)])
    nearest = np.argmin([np.sum((x - c) ** 2, axis=1) for c in centres], axis=0)
    resp = np.eye(n_components)[nearest]  # (n, k)

    previous = -np.inf
    for _ in range(max_iter):
        # M step
        weight = resp.sum(axis=0) + 1e-10
        priors = weight / n
        means = (resp.T @ x) / weight[:, None]
        centred = x[None, :, :] - means[:, None, :]  # (k, n, d)
        covariances = np.einsum("nk,kni,knj->kij", resp, centred, centred) / weight[:, None, None] + ridge
        # E step
        log_joint = np.log(priors)[:, None] + gaussian_log_density(x, means, covariances)  # (k, n)
        log_norm = logsumexp(log_joint, axis=0)
        resp = np.exp(log_joint - log_norm).T
        likelihood = float(np.mean(log_norm))
        if likelihood - previous < tol:
            break
        previous = likelihood
    return GMM(priors, means, covariances)
