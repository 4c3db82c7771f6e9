"""Foot-mounted IMU simulator: a closed walk with stance phases, for zero-velocity detection.

The foot walks ``n_steps`` strides of ``stride`` metres around a rectangle (so start = end,
like the shared NGIMU walk). Each stride: a stance phase (foot flat, still — zero velocity and
zero angular rate), then a swing: the foot moves along the path with a minimum-jerk profile,
lifts by up to 12 cm, and pitches (heel-off +25°, then −15° before heel strike); at corners
the heading turns during the swing. Sensors at ``rate`` Hz: gyro = body rate + bias + noise,
acc = R(q)ᵀ(a + (0, 0, g)) + noise (body-to-world q, ENU). Truth: position, quaternion, and a
``stance`` flag per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class WalkSim:
    """A simulated foot-mounted walk."""

    t_ns: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    position: np.ndarray
    q: np.ndarray  # (N, 4) w x y z body-to-world
    stance: np.ndarray  # (N,) bool
    n_steps: int


#: rows per scipy rotation call (a fraction of a second each)
BLOCK = 1 << 16


def _blocks(n: int, start: int = 0) -> list[tuple[int, int]]:
    """[a, b) row ranges of at most ``BLOCK`` rows covering start … n."""
    return [(a, min(a + BLOCK, n)) for a in range(start, n, BLOCK)]


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def simulate_walk(n_steps: int = 16, seed: int = 0, *, rate: float = 400.0,
                  stride: float = 1.2, stance_s: float = 0.55, swing_s: float = 0.6,
                  gyro_noise: float = 0.01, acc_noise: float = 0.05,
                  gyro_bias: tuple[float, float, float] = (0.004, -0.003, 0.002)) -> WalkSim:
    """Simulate ``n_steps`` strides around a rectangle, starting and ending at rest."""
    rng = np.random.default_rng(seed)
    side = max(n_steps // 4, 1)
    headings = np.repeat(np.arange(4) * np.pi / 2, side)[:n_steps]
    headings = np.concatenate([headings, np.full(max(n_steps - headings.size, 0), 0.0)])
    dt = 1.0 / rate
    t_list, pos_list, yaw_list, pitch_list, stance_list = [], [], [], [], []
    p = np.zeros(3)
    yaw = 0.0
    t = 0.0
    lead_in = 1.5
    for k in range(n_steps + 1):
        dur = lead_in if k == 0 else stance_s * rng.uniform(0.85, 1.15)
        n = int(dur * rate)
        tt = t + np.arange(n) * dt
        t_list.append(tt)
        pos_list.append(np.tile(p, (n, 1)))
        yaw_list.append(np.full(n, yaw))
        pitch_list.append(np.zeros(n))
        stance_list.append(np.ones(n, dtype=bool))
        t = tt[-1] + dt if n else t
        if k == n_steps:
            break
        dur = swing_s * rng.uniform(0.9, 1.1)
        n = int(dur * rate)
        s = np.arange(1, n + 1) / n
        new_yaw = headings[k]
        dyaw = (new_yaw - yaw + np.pi) % (2 * np.pi) - np.pi
        yaw_s = yaw + dyaw * _min_jerk(s)
        direction = np.array([np.cos(new_yaw), np.sin(new_yaw), 0.0])
        step = stride * rng.uniform(0.9, 1.1)
        pos = p + np.outer(_min_jerk(s) * step, direction)
        pos[:, 2] = 0.12 * np.sin(np.pi * s) ** 2
        pitch = np.radians(25) * np.sin(np.pi * s) * (1 - s) * 2.6 \
            - np.radians(15) * np.sin(np.pi * s) ** 4 * s
        t_list.append(t + np.arange(n) * dt)
        pos_list.append(pos)
        yaw_list.append(yaw_s)
        pitch_list.append(pitch)
        stance_list.append(np.zeros(n, dtype=bool))
        t = t + n * dt
        p = pos[-1].copy()
        p[2] = 0.0
        yaw = new_yaw
    tt = np.concatenate(t_list)
    pos = np.concatenate(pos_list)
    angles = np.column_stack([np.concatenate(yaw_list), -np.concatenate(pitch_list)])
    stance = np.concatenate(stance_list)
    n = tt.size
    # scipy's rotation calls run in C without a signal check: blocks keep Ctrl-C/SIGTERM
    # prompt on long walks (each row is computed alone, so the result does not change)
    xyzw = np.empty((n, 4))
    for a, b in _blocks(n):
        xyzw[a:b] = Rotation.from_euler("ZY", angles[a:b]).as_quat()
    # body rates from consecutive attitudes: ω_k = Log(R_{k-1}ᵀ R_k)/dt (zero-order hold)
    w = np.zeros((n, 3))
    for a, b in _blocks(n, start=1):
        rot = Rotation.from_quat(xyzw[a - 1:b])
        w[a:b] = (rot[:-1].inv() * rot[1:]).as_rotvec() / dt
    vel = np.gradient(pos, dt, axis=0)
    a_world = np.gradient(vel, dt, axis=0)
    a_world[stance] = 0.0
    f_world = a_world + np.array([0.0, 0.0, 9.81])
    acc = np.empty_like(f_world)
    for a, b in _blocks(n):
        acc[a:b] = Rotation.from_quat(xyzw[a:b]).inv().apply(f_world[a:b])
    acc += acc_noise * rng.standard_normal(f_world.shape)
    gyr = w + np.asarray(gyro_bias) + gyro_noise * rng.standard_normal(w.shape)
    q = xyzw[:, [3, 0, 1, 2]]
    t_ns = 1_000_000_000 + np.round(tt * 1e9).astype(np.int64)
    return WalkSim(t_ns, gyr, acc, pos, q, stance, n_steps)
