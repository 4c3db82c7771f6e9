"""Shared pieces of the compiled event loops: flag bits, error codes, output rows, chunking.

Per event the loop does: time update to the event's stamp (per-sample ``dt``; a step longer
than ``max_dt`` is flagged ``GAP`` and split into ``ceil(dt/sub_dt)`` sub-steps, so the
covariance grows smoothly), then the event's action — an input sample sets ``u`` (zero-order
hold until the next input sample), a measurement runs the filter's update (gated by NIS), an
output-only event just records. ``record`` writes x, P (full or diagonal) and NEES
``ε = (x_true ⊖ x)ᵀ P⁻¹ (x_true ⊖ x)`` when a truth row is given (NaN row = none).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numba import njit

from fusecli.filters.linalg import chol, chol_quad
from fusecli.filters.manifold import boxminus

Array = np.ndarray

UPDATED = 1
REJECTED = 2
GAP = 4
INPUT = 8
OUTPUT_ONLY = 16
RESAMPLED = 32
FORCED = 64  # applied without the gate after a rejection run of gate_timeout
NO_RUN = -(2**63)  # rejection-run start of a sensor that is not being rejected

ERR_PREDICT = 1
ERR_UPDATE = 2
ERR_NONFINITE = 3
ERR_MESSAGES = {
    ERR_PREDICT: "time update gave a non-finite state or covariance",
    ERR_UPDATE: "innovation covariance (or state covariance) is not positive definite",
    ERR_NONFINITE: "measurement update gave a non-finite state or covariance",
}


@njit(cache=True)
def substeps(dt: float, max_dt: float, sub_dt: float) -> tuple[int, float]:
    """(count, length) of the steps of a time update over dt [s]: one, or for a gap
    (dt > max_dt) ``ceil(dt / sub_dt)`` equal ones."""
    if dt > max_dt:
        nsub = int(np.ceil(dt / sub_dt))
        return nsub, dt / nsub
    return 1, dt / 1


@njit(cache=True)
def record(o: int, x: Array, P: Array, full_cov: bool, out_x: Array, out_P: Array,
           truth: Array, out_nees: Array, qs: int, err: Array, L: Array, tmp: Array) -> None:
    """Write output row o: state, covariance (full or diagonal), NEES if truth is present.

    err (n_e), L (n_e × n_e) and tmp (≥ n_e) are work arrays.
    """
    ne = P.shape[0]
    for i in range(x.shape[0]):
        out_x[o, i] = x[i]
    if full_cov:
        for i in range(ne):
            for j in range(ne):
                out_P[o, i, j] = P[i, j]
    else:
        for i in range(ne):
            out_P[o, i, 0] = P[i, i]
    if truth.shape[0] > 0 and np.isfinite(truth[o, 0]):
        boxminus(truth[o], x, qs, err)
        if chol(P, L):
            out_nees[o] = chol_quad(L, err, tmp[:ne])


#: a compiled call of the chunked loops aims at this wall time [s]: short enough for a bar to
#: move, long enough that a call's set-up (work arrays, argument unboxing) is lost in it
CHUNK_SECONDS = 0.25
#: first chunk [events], and the bounds of the adapted ones
CHUNK_FIRST, CHUNK_MIN, CHUNK_MAX = 4096, 1024, 1 << 22


def run_chunked(call: Callable[[int, int], tuple[int, int]], a: int, b: int,
                report: Callable[[int], None] | None = None,
                chunk: int | None = None) -> tuple[int, int]:
    """Run a compiled event loop over events a … b−1 as consecutive calls ``call(c0, c1)``.

    The loops carry all their state in their arguments (x, P, u, t_last, rejection runs,
    particles, RNG), so any split gives the result of one call bit for bit. The chunk length
    adapts to ``CHUNK_SECONDS`` per call (or is ``chunk`` events); ``report(n)`` is told the
    events done after each call. Returns the first (error event, code) that is not (−1, 0).
    """
    size = CHUNK_FIRST if chunk is None else max(1, int(chunk))
    c0 = a
    while c0 < b:
        c1 = min(b, c0 + size)
        t0 = time.perf_counter()
        err = call(c0, c1)
        if err[0] >= 0:
            return err
        if report is not None:
            report(c1 - c0)
        if chunk is None:
            spent = time.perf_counter() - t0
            grow = 4.0 if spent <= 0.0 else min(4.0, CHUNK_SECONDS / spent)
            size = int(min(CHUNK_MAX, max(CHUNK_MIN, size * grow)))
        c0 = c1
    return -1, 0
