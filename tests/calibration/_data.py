"""Shared helpers of the calibration tests: paths to ../shared/data and a tiny private loader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"
G = 9.80665
DEG = np.pi / 180.0


def data_path(*parts: str) -> Path:
    """Path inside ../shared/data, skipping the test when it is absent."""
    p = DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared data {p} not available (tests use ../shared/data beside the repo)")
    return p


def _ns(t_s: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def _clean(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    keep = np.concatenate(([True], np.diff(t) > 0))
    return t[keep], v[keep]


def load_csv_imu(path: Path, gyr_cols: slice, acc_cols: slice) -> dict[str, tuple]:
    """xio / gait CSV: time s, gyro deg/s, acc g → {'gyr': (t_ns, rad/s), 'acc': (t_ns, m/s²)}."""
    d = pd.read_csv(path).to_numpy(dtype=np.float64)
    t = _ns(d[:, 0])
    return {
        "gyr": _clean(t, d[:, gyr_cols] * DEG),
        "acc": _clean(t, d[:, acc_cols] * G),
    }


def load_mag_sphere(folder: Path) -> dict[str, tuple]:
    """mag_sphere folder: gauss → µT, g → m/s², deg/s → rad/s."""
    out = {}
    for name, f, k in (
        ("mag", "hmc5883l_compass.csv", 100.0),
        ("acc", "mpu6050_accelerometer.csv", G),
        ("gyr", "mpu6050_gyroscope.csv", DEG),
    ):
        d = pd.read_csv(folder / f).to_numpy(dtype=np.float64)
        out[name] = _clean(_ns(d[:, 0]), d[:, 1:4] * k)
    return out


def load_sfapp(path: Path) -> dict[str, tuple]:
    """Sensor Fusion app txt: t_ms TAG v… (SI already) → dict of (t_ns, values)."""
    rows: dict[str, list[list[float]]] = {}
    with open(path) as fh:
        for line in fh:
            p = line.split()
            if len(p) >= 5 and p[1] in ("ACC", "GYR", "MAG"):
                rows.setdefault(p[1], []).append([float(x) for x in (p[0], *p[2:5])])
    out = {}
    for tag, name in (("ACC", "acc"), ("GYR", "gyr"), ("MAG", "mag")):
        if tag in rows:
            a = np.asarray(rows[tag])
            out[name] = _clean(_ns(a[:, 0] * 1e-3), a[:, 1:4])
    return out
