"""The gate timeout's covariance matching (``ekf.inflate_measured``): the innovation
covariance becomes λ·S_p as scaling P by λ would make it, but states the measurement does not
see keep their variance, and no correlation is created."""

from __future__ import annotations

import numpy as np
import pytest

from fusecli.filters.ekf import inflate_measured


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_inflation_matches_the_innovation_covariance(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    P = A @ A.T + 0.1 * np.eye(6)
    H = rng.normal(size=(2, 6))
    lam = 7.5
    Sp = H @ P @ H.T
    P1, P2 = P.copy(), P.copy()
    assert inflate_measured(P1, H, lam, P2, True)
    np.testing.assert_allclose(H @ P1 @ H.T, lam * Sp, rtol=1e-10)
    np.testing.assert_array_equal(P1, P2)  # the smoother's prior gets the same increment
    np.testing.assert_allclose(P1, P1.T, atol=1e-12)
    assert np.linalg.eigvalsh(P1 - P).min() > -1e-9  # an increment, never a decrease


def test_unseen_states_keep_their_variance_and_correlations() -> None:
    """A position fix (H selects px, py) after a rejection run: only the position block
    grows; a correlated radius scale keeps its variance and its covariance with position."""
    P = np.diag([4.0, 9.0, 1.0, 1e-4])
    P[0, 3] = P[3, 0] = 0.01  # px correlated with a scale factor
    H = np.zeros((2, 4))
    H[0, 0] = H[1, 1] = 1.0
    P1 = P.copy()
    assert inflate_measured(P1, H, 10.0, P1, False)
    d = P1 - P
    np.testing.assert_allclose(d[:2, :2], 9.0 * P[:2, :2], rtol=1e-12)
    assert not d[2:, :].any() and not d[:, 2:].any()
    # scaling all of P would have made the scale 10× as uncertain
    assert P1[3, 3] == P[3, 3]


def test_singular_measurement_changes_nothing() -> None:
    P = np.eye(3)
    P1 = P.copy()
    assert not inflate_measured(P1, np.zeros((1, 3)), 5.0, P1, False)
    np.testing.assert_array_equal(P1, P)


def test_dependent_measurement_rows_are_inflated_not_raised() -> None:
    """Four wheels at standstill with equal front and rear tracks: H (4 × 10) has rank 2, so
    S_d = H D Hᵀ is singular; a forced wheel update raised LinAlgError out of the compiled
    loop. With the pseudo-inverse the innovation covariance is still λ·S_p, only v and ω
    grow."""
    from fusecli.models.sensors.vehicle import four_wheels_H

    x = np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0])
    H = four_wheels_H(x, np.array([2, 4, 6, 7, 8, 9]), np.array([1.62, 1.62, 2.84, 0.31]))
    rng = np.random.default_rng(3)
    A = rng.normal(size=(10, 10))
    P = 0.01 * A @ A.T + np.diag([1.0, 1.0, 0.1, 0.01, 0.01, 1e-6, 1e-4, 1e-4, 1e-4, 1e-4])
    lam = 50.0
    P1 = P.copy()
    assert inflate_measured(P1, H, lam, P1, False)
    Sp = H @ P @ H.T
    np.testing.assert_allclose(H @ P1 @ H.T, lam * Sp, rtol=1e-9, atol=1e-12 * np.abs(Sp).max())
    d = P1 - P
    assert np.linalg.eigvalsh(d).min() > -1e-9
    seen = [2, 4]  # v, omega: the only states the standstill rows depend on
    assert not np.delete(np.delete(d, seen, 0), seen, 1).any()
