"""Regression tests for bugs found in the review of the outputs, batch and API (issue 14 era)."""

from __future__ import annotations

import numpy as np

from fusecli.pipeline import to_ned
from fusecli.results import RunResult


def _result(names: tuple[str, ...], x: np.ndarray, **kw: object) -> RunResult:
    n = len(x)
    return RunResult(t_ns=np.arange(n, dtype=np.int64) * 10_000_000, state_names=names,
                     x=x, std=np.abs(x) + 0.1, **kw)  # type: ignore[arg-type]


def test_ned_output_turns_velocities_and_accelerations_too() -> None:
    # px py pz vx vy vz ax ay az: every world vector goes east/north/up -> north/east/down
    rng = np.random.default_rng(1)
    names = ("px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az")
    x = rng.normal(size=(5, 9))
    out = to_ned(_result(names, x, filtered_x=x + 1.0))
    for k in (0, 3, 6):  # each triplet
        e, n, u = x[:, k], x[:, k + 1], x[:, k + 2]
        np.testing.assert_array_equal(out.x[:, k:k + 3], np.column_stack([n, e, -u]))
        np.testing.assert_array_equal(out.filtered_x[:, k:k + 3],
                                      np.column_stack([n + 1.0, e + 1.0, -u - 1.0]))
        np.testing.assert_array_equal(out.std[:, k], np.abs(n) + 0.1)


def test_ned_output_planar_velocity_pair_and_tilt_sigmas_swap() -> None:
    names = ("px", "py", "vx", "vy", "omega")
    x = np.arange(10.0).reshape(2, 5)
    extra = {"std_tilt_x": np.array([1.0, 1.0]), "std_tilt_y": np.array([2.0, 2.0])}
    out = to_ned(_result(names, x, extra=extra))
    np.testing.assert_array_equal(out.x[:, :4], x[:, [1, 0, 3, 2]])
    np.testing.assert_array_equal(out.x[:, 4], x[:, 4])
    np.testing.assert_array_equal(out.extra["std_tilt_x"], [2.0, 2.0])
    np.testing.assert_array_equal(out.extra["std_tilt_y"], [1.0, 1.0])
