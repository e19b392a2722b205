"""Gaussian Mixture Regression, equations (1) to (4) of the paper (II-E).

Given a mixture over the joint ``[x, v]`` (inputs first, outputs last), the
best guess of ``v`` at ``x_q`` is the responsibility-weighted sum of each
component's linear regression. A single query (one ILO-GMR control step)
runs compiled (:mod:`imitlang.numerics.jit`); ``compiled=False`` and several queries
run in numpy.

References
----------
.. [1] Calinon, S., Guenter, F., Billard, A. (2007). On learning,
   representing and generalizing a task in a humanoid robot. IEEE
   Transactions on Systems, Man and Cybernetics, Part B 37(2).
.. [2] Ghahramani, Z., Jordan, M. I. (1994). Supervised learning from
   incomplete data via an EM approach. NIPS 6.
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from imitlang.numerics.jit import njit

from .gmm import GMM, _cholesky, gaussian_log_density

__all__ = ["regress"]


def regress(gmm: GMM, x_query: np.ndarray, n_inputs: int, compiled: bool = True) -> np.ndarray:
    """Expected outputs given inputs under a Gaussian mixture.

    Parameters
    ----------
    gmm : GMM
        Fitted on samples ``[x, v]`` of shape (n_samples, n_inputs + n_outputs).
    x_query : array, shape (n_queries, n_inputs) or (n_inputs,)
    n_inputs : int
        Number of leading input dimensions.
    compiled : bool
        For a single query, compute it compiled (the default).

    Returns
    -------
    v : array, shape (n_queries, n_outputs) or (n_outputs,)
    """
    x_query = np.asarray(x_query, dtype=float)
    single = x_query.ndim == 1
    if single and compiled:
        return _regress_one_of(gmm, x_query, int(n_inputs))
    xq = np.atleast_2d(x_query)
    i = slice(0, n_inputs)
    o = slice(n_inputs, None)
    log_h = np.empty((len(xq), gmm.n_components))
    per_component = []
    for k in range(gmm.n_components):
        mu_x, mu_v = gmm.means[k, i], gmm.means[k, o]
        s_xx = gmm.covariances[k, i, i]
        s_vx = gmm.covariances[k, o, i]
        # Equation (3): responsibility of component k for x_q (in logs).
        log_h[:, k] = np.log(gmm.priors[k]) + gaussian_log_density(xq, mu_x, s_xx)
        # Equation (2): mu^v + Sigma^vx (Sigma^xx)^-1 (x_q - mu^x).
        per_component.append(mu_v + np.linalg.solve(s_xx, (xq - mu_x).T).T @ s_vx.T)
    h = np.exp(log_h - logsumexp(log_h, axis=1, keepdims=True))
    # Equation (4): sum_i h_i(x_q) v_i(x_q).
    v = np.einsum("qk,kqo->qo", h, np.stack(per_component))
    return v[0] if single else v


def _regress_one_of(gmm: GMM, xq: np.ndarray, n_inputs: int) -> np.ndarray:
    """:func:`_regress_one` on contiguous arrays, its workspace made here: numba compiles an allocation
    slowly, and once per layout of its arguments."""
    priors, means, covariances, xq = (np.ascontiguousarray(a, dtype=float)
                                      for a in (gmm.priors, gmm.means, gmm.covariances, xq))
    k, d = means.shape
    out = np.empty(d - n_inputs)
    _regress_one(priors, means, covariances, xq, n_inputs, np.empty((n_inputs, n_inputs)), np.empty((2, n_inputs)),
                 np.empty(k), np.empty((k, d - n_inputs)), out)
    return out


@njit
def _regress_one(priors, means, covariances, xq, n_inputs, chol, zu, log_h, v, out):
    """Equations (2)-(4) at one query ``xq`` (n_inputs,), compiled, into ``out`` (n_outputs,).

    ``chol`` (n_inputs, n_inputs), ``zu`` (2, n_inputs), ``log_h`` (k,) and ``v`` (k, n_outputs) are
    workspace. Loops over scalars, which numba compiles faster than array expressions; each sum runs from 0.0
    in index order, as np.sum adds.
    """
    k, d = means.shape
    n_out = d - n_inputs
    z, u = zu[0], zu[1]
    for c in range(k):
        _cholesky(covariances[c], chol)  # of the input block Sigma^xx
        q, log_det = 0.0, 0.0
        for r in range(n_inputs):  # L z = x_q - mu^x
            s = xq[r] - means[c, r]
            for j in range(r):
                s -= chol[r, j] * z[j]
            z[r] = s / chol[r, r]
            q += z[r] * z[r]
            log_det += 2.0 * np.log(chol[r, r])
        # equation (3), in logs
        log_h[c] = np.log(priors[c]) - 0.5 * (q + log_det + n_inputs * np.log(2 * np.pi))
        for r in range(n_inputs - 1, -1, -1):  # L^T u = z, so u = (Sigma^xx)^-1 (x_q - mu^x)
            s = z[r]
            for j in range(r + 1, n_inputs):
                s -= chol[j, r] * u[j]
            u[r] = s / chol[r, r]
        for o in range(n_out):  # equation (2)
            s = means[c, n_inputs + o]
            for j in range(n_inputs):
                s += covariances[c, n_inputs + o, j] * u[j]
            v[c, o] = s
    # equation (4): h = exp(log_h - max(log_h)), h /= h.sum(), out = sum_c h_c v_c
    top = log_h[0]
    for c in range(1, k):  # the maximum, or the first NaN, as ndarray.max
        if np.isnan(top):
            break
        if np.isnan(log_h[c]) or log_h[c] > top:
            top = log_h[c]
    total = 0.0
    for c in range(k):
        log_h[c] = np.exp(log_h[c] - top)
        total += log_h[c]
    for o in range(n_out):
        out[o] = 0.0
    for c in range(k):
        h = log_h[c] / total
        for o in range(n_out):
            out[o] += h * v[c, o]
