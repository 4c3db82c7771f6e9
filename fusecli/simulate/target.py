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
    rates = rng.choice([0.0, 0.0, 0.15, -0.15, 0.25, -0.1], int((n - 1) * dt_true / 15.0) + 1)
    rates[0] = 0.0
    step = round(1.0 / (rate * dt_true))
    # integrated in blocks of the 100 Hz truth, keeping only the measured rows: memory stays
    # bounded (one 900 000 s run held seven 90 M-sample arrays, ~5 GB) and Ctrl-C acts promptly
    kept = []
    h0 = 0.5
    x0 = y0 = 0.0
    for a in range(0, n, _BLOCK):
        t = np.arange(a, min(a + _BLOCK, n)) * dt_true
        omega = rates[np.floor(t / 15.0).astype(int)]
        v = speed * (1 + 0.2 * np.sin(2 * np.pi * t / 60.0))
        h = h0 + np.concatenate([[0.0], np.cumsum(omega[:-1] * dt_true)])
        c, s_ = v * np.cos(h) * dt_true, v * np.sin(h) * dt_true
        x = x0 + np.concatenate([[0.0], np.cumsum(c[:-1])])
        y = y0 + np.concatenate([[0.0], np.cumsum(s_[:-1])])
        h0, x0, y0 = h[-1] + omega[-1] * dt_true, x[-1] + c[-1], y[-1] + s_[-1]
        rows = np.arange(-a % step, t.size, step)
        kept.append(np.column_stack([x, y, v, h, omega, t])[rows])
    truth_t = np.concatenate(kept)
    truth = truth_t[:, :5]
    meas = truth[:, :2] + noise * rng.standard_normal((truth.shape[0], 2))
    t_ns = 1_000_000_000 + np.round(truth_t[:, 5] * 1e9).astype(np.int64)
    return TargetSim(t_ns, meas, truth)


#: 100 Hz truth steps integrated at once
_BLOCK = 1 << 20
