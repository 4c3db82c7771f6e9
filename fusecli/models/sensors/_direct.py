"""Direct state measurement kernels ``y = x[idx]`` (GNSS position and the like)."""

from __future__ import annotations

import numpy as np
from numba import njit

Array = np.ndarray


@njit(cache=True)
def direct_h(x: Array, idx: Array, p: Array) -> Array:
    """``y_i = x[idx_i]``."""
    out = np.empty(idx.shape[0])
    for i in range(idx.shape[0]):
        out[i] = x[idx[i]]
    return out


@njit(cache=True)
def direct_H(x: Array, idx: Array, p: Array) -> Array:
    """Selection matrix."""
    H = np.zeros((idx.shape[0], x.shape[0]))
    for i in range(idx.shape[0]):
        H[i, idx[i]] = 1.0
    return H


@njit(cache=True)
def direct_h_into(x: Array, idx: Array, p: Array, out: Array) -> None:
    """``out = direct_h(x, idx, p)`` without allocating."""
    for i in range(idx.shape[0]):
        out[i] = x[idx[i]]


@njit(cache=True)
def direct_H_into(x: Array, idx: Array, p: Array, H: Array) -> None:
    """``H = direct_H(x, idx, p)`` written into H (m×n)."""
    for i in range(idx.shape[0]):
        for j in range(x.shape[0]):
            H[i, j] = 0.0
        H[i, idx[i]] = 1.0
