"""The exported actor's matrix products, compiled: float32, one row at a time, in a fixed order.

A BLAS matrix product picks its code path (and so its order of summation) from the matrix shapes and its
thread count, so a row's float32 result can change with the batch it is in. Here every output is ``b[j]``
plus ``x[k] w[j, k]`` summed over ``k`` in increasing order, whatever the batch: an episode's actions, and
so its metrics, do not depend on how the evaluation batches its seeds (as with the simulator's and the
controllers' kernels). Strict IEEE; the loop over ``j`` is the vectorised one, which needs no reassociation.
The activations stay NumPy's (element-wise, vectorised).
"""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = dict(nogil=True, cache=True, fastmath=False, error_model="numpy")


@nb.njit(**_JIT)
def affine_rows(x, w_t, b):
    """``x @ w_t + b`` row by row: float32 ``x (n, d)``, ``w_t (d, h)``, ``b (h,)`` -> ``(n, h)``."""
    n, d = x.shape
    h = w_t.shape[1]
    out = np.empty((n, h), dtype=np.float32)
    for i in range(n):
        for j in range(h):
            out[i, j] = b[j]
        for k in range(d):
            xk = x[i, k]
            for j in range(h):
                out[i, j] += xk * w_t[k, j]
    return out
