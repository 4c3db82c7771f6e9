"""Shared helpers of the calibration tests: paths to ../shared/data and a tiny private loader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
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


REPO = Path(__file__).resolve().parents[2]


def _pairs(paths: list[Path], mapping: str | None) -> dict[str, tuple]:
    from fusecli.io import read_log

    m = None if mapping is None else str(REPO / "configs" / "inputs" / mapping)
    log = read_log([str(p) for p in paths], m)
    return {n: (s.t_ns, s.values) for n, s in log.items() if n in ("gyr", "acc", "mag")}


def load_csv_imu(path: Path, gyr_cols: slice | None = None, acc_cols: slice | None = None):
    """xio / gait CSV via fusecli.io.read_log and the shipped mapping (SI units)."""
    del gyr_cols, acc_cols
    return _pairs([path], "xio_fusion.yaml" if "xio" in str(path) else "gait_ngimu.yaml")


def load_mag_sphere(folder: Path) -> dict[str, tuple]:
    """mag_sphere folder via read_log and configs/inputs/mag_sphere.yaml."""
    return _pairs([folder], "mag_sphere.yaml")


def load_sfapp(path: Path) -> dict[str, tuple]:
    """Sensor Fusion app log via read_log (autodetected)."""
    return _pairs([path], None)
