"""Simulators with known truth for the filter tests and benchmarks (consistent with the models).

Truth: ``x_{k+1} = f(x_k, u_k, 0, T_k) ⊕ v_k`` with ``v_k ~ N(0, Q_e)``, where
``Q_e = E⁺ Q̄(T_k, x_k, u_k) E⁺ᵀ`` is the model's discrete process noise in error coordinates
(for a model with a quaternion, the noise is a rotation vector applied on the right, so q stays
unit). Measurements: ``y = h(x) + e``, ``e ~ N(0, R)``. Everything is seeded.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from fusecli.filters.manifold import boxplus, left_Eplus
from fusecli.log import SensorLog, Stream
from fusecli.models.base import MotionModel, SensorModel

Array = np.ndarray


def error_q(motion: MotionModel, T: float, x: Array, u: Array | None, xn: Array) -> Array:
    """The model's Q̄ in error coordinates at the predicted state xn."""
    Q = motion.Q(T, x, u)
    qs = motion.quaternion_slice.start if motion.quaternion_slice is not None else -1
    if qs < 0:
        return Q
    ne = motion.n - 1
    W = np.zeros((ne, motion.n))
    left_Eplus(np.ascontiguousarray(Q), xn, qs, W)
    out = np.zeros((ne, ne))
    left_Eplus(np.ascontiguousarray(W.T), xn, qs, out)
    return 0.5 * (out + out.T)


def simulate_states(motion: MotionModel, x0: Array, t_ns: Array, U: Array | None = None,
                    seed: int = 0, noise: bool = True) -> Array:
    """Truth states (N, n) at the stamps t_ns, inputs U (N, n_u) held from each stamp on."""
    rng = np.random.default_rng(seed)
    qs = motion.quaternion_slice.start if motion.quaternion_slice is not None else -1
    X = np.zeros((len(t_ns), motion.n))
    X[0] = x0
    nw = len(motion.noise_names)
    for k in range(1, len(t_ns)):
        T = (t_ns[k] - t_ns[k - 1]) * 1e-9
        u = None if U is None else U[k - 1]
        xn = motion.f(X[k - 1], u, np.zeros(nw), T)
        if qs >= 0:
            xn[motion.quaternion_slice] /= np.linalg.norm(xn[motion.quaternion_slice])
        if noise:
            Qe = error_q(motion, T, X[k - 1], u, xn)
            w, V = np.linalg.eigh(Qe)
            v = V @ (np.sqrt(np.maximum(w, 0.0)) * rng.standard_normal(w.size))
            out = np.empty(motion.n)
            boxplus(xn, v, qs, out)
            xn = out
        X[k] = xn
    return X


def measure(sensor: SensorModel, X: Array, seed: int = 0, noise: bool = True) -> Array:
    """Measurements (N, m) of a bound sensor at the truth states X."""
    rng = np.random.default_rng(seed)
    Y = np.array([sensor.h(x) for x in X])
    if noise:
        L = np.linalg.cholesky(sensor.R + 1e-300 * np.eye(sensor.R.shape[0]))
        Y = Y + rng.standard_normal(Y.shape) @ L.T
    return Y


def make_log(streams: Mapping[str, tuple[Array, Array]]) -> SensorLog:
    """A SensorLog from {name: (t_ns, values)} (components c0, c1, …)."""
    log = SensorLog()
    for name, (t, v) in streams.items():
        v = np.asarray(v, dtype=np.float64)
        if v.ndim == 1:
            v = v[:, None]
        log.add(name, Stream(np.asarray(t, dtype=np.int64), v,
                             tuple(f"c{i}" for i in range(v.shape[1])), "1"))
    return log


def jittered_stamps(n: int, rate: float, jitter: float = 0.1, seed: int = 0,
                    t0_ns: int = 0) -> Array:
    """n increasing stamps at about ``rate`` Hz with relative jitter of the step."""
    rng = np.random.default_rng(seed)
    dt = (1.0 + jitter * (2.0 * rng.random(n - 1) - 1.0)) / rate
    return t0_ns + np.concatenate([[0], np.cumsum(np.round(dt * 1e9))]).astype(np.int64)


def truth_stream(motion: MotionModel, t_ns: Array, X: Array) -> Stream:
    """The truth as a Stream with the model's state names."""
    return Stream(np.asarray(t_ns, dtype=np.int64), X, motion.state_names, "mixed")
