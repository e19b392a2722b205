"""Gaussian mixture models fitted by Expectation Maximization (numpy).

ILO-GMR (paper II-E) fits a small mixture (M = 2) to the N = 30 samples
nearest the current state at every control tick, so EM here is short and
robust rather than general: full covariances, a relative ridge on every
covariance so that 30 points in 7 or 9 dimensions never give a singular
matrix, a k-means++ start drawn from a passed ``numpy.random.Generator``
(each sample then belongs to its nearest start), and at most 30 iterations.

The iterations run compiled (:mod:`imitlang.numerics.jit`): at one fit per control
tick, numpy's per-call overhead on arrays of 30 x 9 would be most of the
cost. ``fit_gmm(..., compiled=False)`` runs the same iterations in numpy, the
plain implementation the tests compare the compiled one with.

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

from imitlang.numerics.jit import njit

__all__ = ["GMM", "fit_gmm", "gaussian_log_density", "kmeans_plusplus_start"]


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


def kmeans_plusplus_start(x: np.ndarray, n_components: int, rng: np.random.Generator) -> np.ndarray:
    """Initial responsibilities: k-means++ seeds, each sample to its nearest (Arthur and Vassilvitskii).

    Parameters
    ----------
    x : array, shape (n_samples, n_dims)
    n_components : int
    rng : numpy.random.Generator

    Returns
    -------
    resp : array, shape (n_samples, n_components)
        One-hot.
    """
    n = len(x)
    centres = [x[rng.integers(n)]]
    for _ in range(1, n_components):
        d2 = np.min([np.sum((x - c) ** 2, axis=1) for c in centres], axis=0)
        total = d2.sum()
        centres.append(x[rng.choice(n, p=d2 / total)] if total > 0 else x[rng.integers(n)])
    nearest = np.argmin([np.sum((x - c) ** 2, axis=1) for c in centres], axis=0)
    return np.eye(n_components)[nearest]


def fit_gmm(
    x: np.ndarray,
    n_components: int,
    rng: np.random.Generator,
    max_iter: int = 30,
    tol: float = 1e-4,
    reg_covar: float = 1e-3,
    compiled: bool = True,
) -> GMM:
    """Fit a Gaussian mixture to data with EM.

    Parameters
    ----------
    x : array, shape (n_samples, n_dims)
    n_components : int
    rng : numpy.random.Generator
        Picks the initial means among the samples (:func:`kmeans_plusplus_start`).
    max_iter : int
    tol : float
        Stop when the mean log-likelihood improves by less than this.
    reg_covar : float
        Ridge added to each covariance, relative to the data variance of each
        dimension (plus a tiny absolute term), so that no covariance is
        singular, even for duplicated samples.
    compiled : bool
        Run the iterations compiled (the default) or in numpy.

    Returns
    -------
    gmm : GMM
    """
    x = np.ascontiguousarray(x, dtype=float)
    n, d = x.shape
    if n < n_components:
        raise ValueError(f"{n} samples cannot fit {n_components} components")
    if compiled:
        # the draws of kmeans_plusplus_start: a first seed, then one uniform per further seed
        first, uniforms = int(rng.integers(n)), rng.random(n_components - 1)
        return GMM(*_fit_compiled(x, first, uniforms, int(max_iter), float(tol), float(reg_covar)))
    var = np.var(x, axis=0)
    ridge = reg_covar * var + 1e-9 * (np.mean(var) + 1e-12)
    resp = kmeans_plusplus_start(x, n_components, rng)
    return GMM(*_em_numpy(x, resp, ridge, int(max_iter), float(tol)))


def _em_numpy(x, resp, ridge, max_iter, tol):
    """EM iterations from the responsibilities ``resp``: (priors, means, covariances) of the last M step."""
    n = len(x)
    ridge = np.diag(ridge)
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
    return priors, means, covariances


@njit
def _cholesky(a, out):
    """Lower Cholesky factor of the symmetric positive-definite leading block of ``a`` into ``out`` (d, d).

    The block is as large as ``out``: a covariance's input block (GMR, equation (3)) is factored in place,
    without a copy.
    """
    d = out.shape[0]
    for j in range(d):
        s = a[j, j]
        for k in range(j):
            s -= out[j, k] * out[j, k]
        out[j, j] = np.sqrt(s)
        for i in range(j + 1, d):
            s = a[i, j]
            for k in range(j):
                s -= out[i, k] * out[j, k]
            out[i, j] = s / out[j, j]
        for i in range(j):
            out[i, j] = 0.0


# The compiled functions are loops over scalars, with no array expressions, NumPy reductions or allocations,
# which numba compiles much more slowly; each sum runs from 0.0 in index order, as np.sum, np.cumsum and
# np.mean add.


def _fit_compiled(x, first, uniforms, max_iter, tol, reg_covar):
    """:func:`fit_gmm` from its draws, in compiled parts: the ridge, the k-means++ start, EM.

    Returns (priors, means, covariances). The arrays are made here, and each part is called from here rather
    than from another: numba compiles an allocation, and a compiled function inside another, slowly.
    """
    n, d = x.shape
    k = len(uniforms) + 1
    ridge, resp = np.empty(d), np.zeros((n, k))
    priors, means, covariances = np.empty(k), np.empty((k, d)), np.empty((k, d, d))
    _ridge(x, reg_covar, ridge)
    _kmeans_plusplus(x, first, uniforms, np.empty(n), np.empty(n), np.empty(k, dtype=np.int64), resp)
    _em_compiled(x, resp, ridge, max_iter, tol, priors, means, covariances, np.empty((n, d)), np.empty((d, d)),
                 np.empty((k, n)))
    return priors, means, covariances


@njit
def _ridge(x, reg_covar, ridge):
    """The ridge of :func:`fit_gmm` into ``ridge`` (d,): ``reg_covar`` times each dimension's variance,
    plus ``1e-9`` times (their mean plus ``1e-12``)."""
    n, d = x.shape
    total = 0.0
    for a in range(d):
        mean = 0.0
        for i in range(n):
            mean += x[i, a]
        mean /= n
        var = 0.0
        for i in range(n):
            t = x[i, a] - mean
            var += t * t
        var /= n
        ridge[a] = var
        total += var
    floor = 1e-9 * (total / d + 1e-12)
    for a in range(d):
        ridge[a] = reg_covar * ridge[a] + floor


@njit
def _squared_distance(x, i, j):
    """Squared Euclidean distance between the rows ``i`` and ``j`` of ``x``."""
    s = 0.0
    for a in range(x.shape[1]):
        t = x[i, a] - x[j, a]
        s += t * t
    return s


@njit
def _kmeans_plusplus(x, first, uniforms, d2, cdf, seeds, resp):
    """One-hot ``resp`` (n, k) of the k-means++ seeds as :func:`kmeans_plusplus_start` draws them.

    A seed with probability proportional to d^2 is the first index whose normalised cumulative d^2
    exceeds a uniform draw, as ``Generator.choice`` finds it. ``d2`` and ``cdf`` (n,) and ``seeds`` (k,)
    are workspace.
    """
    n = x.shape[0]
    k = len(seeds)
    seeds[0] = first
    for i in range(n):
        d2[i] = _squared_distance(x, i, first)
    for c in range(1, k):
        total = 0.0
        for i in range(n):
            total += d2[i]
        if total > 0:
            seeds[c] = _first_above(d2, total, uniforms[c - 1], cdf)
        else:  # every sample at the seeds already
            seeds[c] = min(int(uniforms[c - 1] * n), n - 1)
        for i in range(n):
            d2[i] = min(d2[i], _squared_distance(x, i, seeds[c]))
    for i in range(n):
        best, nearest = np.inf, 0
        for c in range(k):
            dist = _squared_distance(x, i, seeds[c])
            if dist < best:
                best, nearest = dist, c
        resp[i, nearest] = 1.0


@njit
def _first_above(d2, total, u, cdf):
    """The index a uniform draw ``u`` picks with probability proportional to ``d2``: the first whose
    normalised cumulative share, written into ``cdf``, exceeds ``u`` (NumPy's binary search, ``side="right"``)."""
    n = len(d2)
    acc = 0.0
    for i in range(n):
        acc += d2[i] / total
        cdf[i] = acc
    last = cdf[n - 1]
    for i in range(n):
        cdf[i] /= last
    lo, hi = 0, n
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if np.isnan(u) or cdf[mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit
def _em_compiled(x, resp, ridge, max_iter, tol, priors, means, covariances, centred, chol, log_joint):
    """:func:`_em_numpy`, compiled, into ``priors`` (k,), ``means`` (k, d) and ``covariances`` (k, d, d);
    ``resp`` (n, k) is updated in place, and ``centred`` (n, d), ``chol`` (d, d), ``log_joint`` (k, n) are
    workspace."""
    n, d = x.shape
    k = resp.shape[1]
    previous = -np.inf
    for _ in range(max_iter):
        for c in range(k):
            _m_step(x, resp, ridge, c, priors, means, covariances[c], centred)
        for c in range(k):  # E step
            _cholesky(covariances[c], chol)
            _log_joint(x, np.log(priors[c]), means[c], chol, centred, log_joint[c])
        likelihood = 0.0
        for i in range(n):
            top = log_joint[0, i]
            for c in range(1, k):
                top = max(top, log_joint[c, i])
            s = 0.0
            for c in range(k):
                s += np.exp(log_joint[c, i] - top)
            log_norm = top + np.log(s)
            for c in range(k):
                resp[i, c] = np.exp(log_joint[c, i] - log_norm)
            likelihood += log_norm
        likelihood /= n
        if likelihood - previous < tol:
            break
        previous = likelihood


@njit
def _m_step(x, resp, ridge, c, priors, means, cov, centred):
    """The M step of component ``c``: its prior, mean and ridged covariance ``cov`` (d, d)."""
    n, d = x.shape
    weight = 1e-10
    for i in range(n):
        weight += resp[i, c]
    priors[c] = weight / n
    for j in range(d):
        s = 0.0
        for i in range(n):
            s += resp[i, c] * x[i, j]
        means[c, j] = s / weight
    for a in range(d):
        for b in range(d):
            cov[a, b] = 0.0
    for i in range(n):
        w = resp[i, c]
        for a in range(d):
            centred[i, a] = x[i, a] - means[c, a]
        for a in range(d):
            wa = w * centred[i, a]
            for b in range(a, d):
                cov[a, b] += wa * centred[i, b]
    for a in range(d):
        for b in range(a, d):
            cov[a, b] /= weight
            cov[b, a] = cov[a, b]
        cov[a, a] += ridge[a]


@njit
def _log_joint(x, log_prior, mean, chol, z, out):
    """``log_prior`` plus the log of equation (1) at each row of ``x`` (n, d) into ``out`` (n,), given the
    Cholesky factor of the covariance; ``z`` (n, d) is workspace."""
    n, d = x.shape
    log_det = 0.0
    for j in range(d):
        log_det += 2.0 * np.log(chol[j, j])
    const = d * np.log(2 * np.pi) + log_det
    for i in range(n):
        q = 0.0
        for r in range(d):  # forward substitution: L z = x - mean
            s = x[i, r] - mean[r]
            for c in range(r):
                s -= chol[r, c] * z[i, c]
            z[i, r] = s / chol[r, r]
            q += z[i, r] * z[i, r]
        out[i] = log_prior + -0.5 * (q + const)
