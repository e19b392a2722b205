"""Gaussian Mixture Regression, equations (1) to (4) of the paper (II-E).

Given a mixture over the joint ``[x, v]`` (inputs first, outputs last), the
best guess of ``v`` at ``x_q`` is the responsibility-weighted sum of each
component's linear regression.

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

from .gmm import GMM, gaussian_log_density

__all__ = ["regress"]


def regress(gmm: GMM, x_query: np.ndarray, n_inputs: int) -> np.ndarray:
    """Expected outputs given inputs under a Gaussian mixture.

    Parameters
    ----------
    gmm : GMM
        Fitted on samples ``[x, v]`` of shape (n_samples, n_inputs + n_outputs).
    x_query : array, shape (n_queries, n_inputs) or (n_inputs,)
    n_inputs : int
        Number of leading input dimensions.

    Returns
    -------
    v : array, shape (n_queries, n_outputs) or (n_outputs,)
    """
    x_query = np.asarray(x_query, dtype=float)
    single = x_query.ndim == 1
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
