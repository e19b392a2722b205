"""Numerical tools every layer may use, and that know nothing of the paper's method.

* :mod:`~imitlang.numerics.jit`: compiled fast paths (numba) with an on-disk cache;
* :mod:`~imitlang.numerics.seeds`: the independent random streams of one seed;
* :mod:`~imitlang.numerics.clustering`: k-medoids and spectral clustering of a distance matrix.
"""
