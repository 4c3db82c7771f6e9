"""Target-tracking simulator: a manoeuvring target in the plane seen by a position sensor.

Truth follows the coordinated-turn model (polar velocity: X, Y, v, h, ω) with piecewise
constant turn rate — straight legs and turns of ±0.1–0.3 rad/s — and a slowly varying speed;
the sensor measures (X, Y) at ``rate`` Hz with white noise (``noise`` metres). The measurement
goes to a ``gnss`` stream with local components ``x y`` (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TargetSim:
    """Measurements and truth of a tracked target."""

    t_ns: np.ndarray
    measured: np.ndarray  # (N, 2) x y [m]
    truth: np.ndarray  # (N, 5) x y v h omega


def simulate_target(duration_s: float = 120.0, seed: int = 0, *, rate: float = 10.0,
                    noise: float = 2.0, speed: float = 12.0) -> TargetSim:
    """Simulate a coordinated-turn target and noisy position measurements."""
    rng = np.random.default_rng(seed)
    dt_true = 0.01
    n = int(duration_s / dt_true) + 1
    t = np.arange(n) * dt_true
    seg = np.floor(t / 15.0).astype(int)
    rates = rng.choice([0.0, 0.0, 0.15, -0.15, 0.25, -0.1], seg.max() + 1)
    rates[0] = 0.0
    omega = rates[seg]
    v = speed * (1 + 0.2 * np.sin(2 * np.pi * t / 60.0))
    h = 0.5 + np.concatenate([[0.0], np.cumsum(omega[:-1] * dt_true)])
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(h[:-1]) * dt_true)])
    y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(h[:-1]) * dt_true)])
    step = round(1.0 / (rate * dt_true))
    idx = np.arange(0, n, step)
    truth = np.column_stack([x, y, v, h, omega])[idx]
    meas = truth[:, :2] + noise * rng.standard_normal((idx.size, 2))
    t_ns = 1_000_000_000 + np.round(t[idx] * 1e9).astype(np.int64)
    return TargetSim(t_ns, meas, truth)
