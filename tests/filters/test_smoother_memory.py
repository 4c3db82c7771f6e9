"""The RTS smoother in bounded memory: a pass stored segment by segment (filtered again from
checkpoints) gives the result of the whole pass in memory, bit for bit."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from fusecli.filters import smoother, testing
from fusecli.filters.runner import FilterResult, run_filter
from fusecli.filters.spec import FilterSpec
from tests.filters.test_generic_filters import _P0, _jumped_log, _simulate

#: a budget of this many events' tape cuts the short logs into many segments
TINY_EVENTS = 25


def _with_gap(log: Any, at: int, seconds: float) -> Any:
    """The log with every stamp from sample ``at`` on moved ``seconds`` later (a gap)."""
    shift = int(seconds * 1e9)
    return testing.make_log({k: (np.where(np.arange(len(s)) >= at, s.t_ns + shift, s.t_ns),
                                 s.values) for k, s in log.items()})


def _cases() -> dict[str, tuple[Any, ...]]:
    """name → (motion, log, bindings, x0, P0, spec) of the compared runs."""
    out: dict[str, tuple[Any, ...]] = {}
    motion, log, b, X, _t = _simulate("rigid_body", n=120, seed=5, model_noise=0.05)
    spec = FilterSpec(smoother="rts")
    # acc, gyro and GNSS at the same stamps (events without a time update), a 2 s gap
    out["rigid_body_ekf"] = (motion, _with_gap(log, 70, 2.0), b, X[0], _P0(motion, spec, 1e-2),
                             spec)
    motion, log, b, X, _t = _simulate("ct_polar", n=150, seed=7, model_noise=0.05)
    spec = FilterSpec(type="ukf", smoother="rts", covariance="full")
    out["ct_polar_ukf_full"] = (motion, log, b, X[0], _P0(motion, spec, 1e-2), spec)
    from fusecli.filters.spec import SensorBinding

    motion, log, sensor, X, _t = _jumped_log()
    b = [SensorBinding("gnss", sensor=sensor, gate=1e-4, gate_timeout=1.0)]
    out["forced_update_ekf"] = (motion, log, b, X[0], np.eye(4), FilterSpec(smoother="rts"))
    return out


CASES = _cases()


def _run(case: str, budget: int, monkeypatch: pytest.MonkeyPatch
         ) -> tuple[FilterResult, list[tuple[int, list[np.ndarray]]], list[int]]:
    """Run a case with a memory budget; also return the tape of every smoothed segment."""
    motion, log, b, x0, P0, spec = CASES[case]
    seen: list[tuple[int, list[np.ndarray]]] = []
    lengths: list[int] = []
    smooth, init = smoother.Tape.smooth, smoother.Tape.__init__

    def record(self: smoother.Tape, start: int, m: int, *args: Any, **kw: Any) -> None:
        seen.append((start, [a[:m].copy() for a in self.arrays()]))
        smooth(self, start, m, *args, **kw)

    def sized(self: smoother.Tape, length: int, n: int, ne: int) -> None:
        lengths.append(length)
        init(self, length, n, ne)

    monkeypatch.setattr(smoother.Tape, "smooth", record)
    monkeypatch.setattr(smoother.Tape, "__init__", sized)
    import dataclasses

    res = run_filter(log, motion, b, dataclasses.replace(spec, memory_budget=budget), x0, P0)
    monkeypatch.undo()
    return res, seen, lengths


@pytest.mark.parametrize("case", sorted(CASES))
def test_segmented_pass_equals_the_whole_pass(case: str, monkeypatch: pytest.MonkeyPatch
                                              ) -> None:
    """Tiny budget (many segments, filtered again) = default budget (one segment) = the
    whole-pass reference ``smoother.rts`` on the full tape, bit for bit."""
    whole, seen1, _ = _run(case, 2**30, monkeypatch)
    n, ne = whole.x.shape[1], whole.P.shape[1]
    tiny = TINY_EVENTS * smoother.bytes_per_event(n, ne)
    cut, seen, lengths = _run(case, tiny, monkeypatch)
    assert len(seen1) == 1 and len(seen) > 5
    assert max(lengths) * smoother.bytes_per_event(n, ne) <= tiny
    for name in ("x", "P", "x_smooth", "P_smooth", "nis", "flags", "nees"):
        a, b = getattr(whole, name), getattr(cut, name)
        assert (a is None and b is None) or np.array_equal(a, b, equal_nan=True), name
    assert np.array_equal(whole.final_state.P, cut.final_state.P)
    # the segments' tapes, put together, are the tape of the single pass
    seen.sort(key=lambda s: s[0])
    tape = [np.concatenate([s[1][i] for s in seen]) for i in range(5)]
    for i in range(5):
        assert np.array_equal(tape[i], seen1[0][1][i])
    qs = -1 if whole.x.shape[1] == ne else CASES[case][0].quaternion_slice.start
    xs, Ps = smoother.rts(*tape, qs)
    sel = np.flatnonzero(np.diff(whole.event_t_ns, append=whole.event_t_ns[-1] + 1) != 0)
    assert np.array_equal(xs[sel], cut.x_smooth)
    ref_P = Ps[sel] if cut.P_smooth.shape[2] == ne else np.einsum("nii->ni", Ps[sel])[..., None]
    assert np.array_equal(ref_P, cut.P_smooth)


def test_segment_length() -> None:
    """The whole pass when it fits; else segment + checkpoints within the budget."""
    per, ck = smoother.bytes_per_event(22, 21), 4_000
    assert smoother.segment_length(1000, per, ck, 2**30) == 1000
    for n_ev, budget in ((2_880_000, 2**28), (2_880_000, 2**25), (10_000, 2_000_000)):
        k = smoother.segment_length(n_ev, per, ck, budget)
        assert k * per + -(-n_ev // k) * ck <= budget
        assert 2 * k * per > budget - -(-n_ev // k) * ck  # not needlessly short
    # below the least memory any segmentation needs: the least-memory length
    k = smoother.segment_length(2_880_000, per, ck, 2**20)
    assert k == int(np.sqrt(2_880_000 * ck / per))


def _pf_case() -> tuple[Any, ...]:
    """A particle filter with a gated, timed-out sensor (resampling, forced updates, RNG)."""
    from fusecli.filters.spec import PFParams, SensorBinding

    motion, log, sensor, X, _t = _jumped_log()
    b = [SensorBinding("gnss", sensor=sensor, gate=1e-4, gate_timeout=1.0)]
    return motion, log, b, X[0], 0.5 * np.eye(4), FilterSpec(
        type="pf", pf=PFParams(n_particles=200, seed=3))


@pytest.mark.parametrize("case", [*sorted(CASES), "pf"])
def test_any_chunking_gives_the_one_call_result(case: str) -> None:
    """The compiled loops run in chunks (for the progress bar): chunks of 1 and 7 events
    (filter and smoother; with tiny smoother segments too) = one call per segment, bit for
    bit, in every output and the final state."""
    import dataclasses

    motion, log, b, x0, P0, spec = _pf_case() if case == "pf" else CASES[case]
    one = run_filter(log, motion, b, spec, x0, P0, chunk=10**9)
    tiny = dataclasses.replace(spec, memory_budget=TINY_EVENTS * smoother.bytes_per_event(
        motion.n, P0.shape[0]))
    for sp, chunk in ((spec, 1), (spec, 7), (tiny, 7), (spec, None)):
        res = run_filter(log, motion, b, sp, x0, P0, chunk=chunk)
        for name in ("x", "P", "x_smooth", "P_smooth", "nis", "flags", "nees", "ess"):
            a, c = getattr(one, name), getattr(res, name)
            assert (a is None and c is None) or np.array_equal(a, c, equal_nan=True), (
                name, chunk)
        for name in ("x", "P", "u", "particles", "logw", "rng", "rejecting"):
            a, c = getattr(one.final_state, name), getattr(res.final_state, name)
            assert (a is None and c is None) or np.array_equal(a, c), (name, chunk)


@pytest.mark.parametrize("case", ["rigid_body_ekf", "ct_polar_ukf_full"])
def test_smoothed_rows_written_over_the_filtered_ones(case: str) -> None:
    """filtered_cov=False (what the engine runs): P is the smoothed covariance, the same bits
    as P_smooth of a run that keeps both, with many re-filtered segments too."""
    import dataclasses

    motion, log, b, x0, P0, spec = CASES[case]
    both = run_filter(log, motion, b, spec, x0, P0)
    assert not np.array_equal(both.P, both.P_smooth)  # the comparison below can fail
    for budget in (2**30, TINY_EVENTS * smoother.bytes_per_event(motion.n, P0.shape[0])):
        res = run_filter(log, motion, b, dataclasses.replace(spec, memory_budget=budget), x0,
                         P0, filtered_cov=False)
        assert res.P is res.P_smooth
        assert np.array_equal(res.P_smooth, both.P_smooth)
        assert np.array_equal(res.x_smooth, both.x_smooth)
        assert np.array_equal(res.x, both.x)  # the filtered states are kept


def _phone_streams(duplicates: bool) -> tuple[np.ndarray, ...]:
    """gyro, acc, mag of the sample log (gated accelerometer and magnetometer updates,
    rejection runs); with ``duplicates`` some gyro stamps repeated."""
    from fusecli.io import read_log
    from tests.conftest import REPO

    log = read_log([REPO / "sample_logs" / "phone.csv"])
    tg = log["gyr"].t_ns.copy()
    if duplicates:
        tg[1::97] = tg[0:-1:97][: tg[1::97].size]
    return (tg, log["gyr"].values, log["acc"].t_ns, log["acc"].values, log["mag"].t_ns,
            log["mag"].values)


@pytest.mark.parametrize("duplicates", [False, True])
def test_attitude_pass_in_pieces_gives_the_one_call_result(duplicates: bool) -> None:
    """The attitude engine's kernel runs in pieces of gyro samples (for the progress bar):
    pieces of 1, 7 and 500 samples give the forward outputs, the events and the RTS
    smoother's result (whose store the pieces continue) of one call, bit for bit."""
    from fusecli.filters import attitude as att

    tg, g, ta, a, tm, m = _phone_streams(duplicates)
    update = att.AttitudeFilter.update

    def run(chunk: int) -> Any:
        def pieces(self: Any, *args: Any, **kw: Any) -> Any:
            return update(self, *args, **kw, _chunk=chunk)

        att.AttitudeFilter.update = pieces  # type: ignore[method-assign]
        try:
            return att.run_attitude(tg, g, ta, a, tm, m, smoother=True)
        finally:
            att.AttitudeFilter.update = update  # type: ignore[method-assign]

    one = run(10**9)
    assert one.acc_rejected.any() and one.mag_rejected.any()  # gating happens in this log
    for chunk in (1, 7, 500):
        res = run(chunk)
        for name in ("q", "bias", "P_diag", "nis_acc", "acc_rejected", "nis_mag",
                     "mag_rejected", "q_smooth", "bias_smooth", "P_diag_smooth"):
            assert np.array_equal(getattr(one, name), getattr(res, name), equal_nan=True), (
                name, chunk)
        assert one.events == res.events


def _step_numpy(xf: np.ndarray, Pf: np.ndarray, xp1: np.ndarray, Pp1: np.ndarray,
                Phi1: np.ndarray, xs1: np.ndarray, Ps1: np.ndarray) -> tuple[Any, Any]:
    """The RTS step of the module doc in plain numpy (vector state, no quaternion)."""
    G = Pf @ Phi1.T @ np.linalg.inv(Pp1)
    return xf + G @ (xs1 - xp1), Pf + G @ (Ps1 - Pp1) @ G.T


@pytest.mark.parametrize("moved", [False, True])
def test_a_step_without_time_update_copies_the_later_smoothed_values(moved: bool) -> None:
    """Φ = I, x⁻ = x, P⁻ = P (two samples at one stamp): G = I, so x^s, P^s are copied
    exactly; any time update (here P⁻ = P + tiny Q) takes the full step."""
    rng = np.random.default_rng(4)
    n = 6
    A = rng.standard_normal((n, n))
    Pf = A @ A.T + n * np.eye(n)
    xf = rng.standard_normal(n)
    B = rng.standard_normal((n, n))
    Ps1 = B @ B.T + np.eye(n)
    xs1 = rng.standard_normal(n)
    Pp1 = Pf + (1e-3 * np.eye(n) if moved else 0.0)
    xp1, Phi1 = xf.copy(), np.eye(n)
    work = [np.zeros((n, n)) for _ in range(5)] + [np.zeros(n), np.zeros(n)]
    xs, Ps = np.zeros(n), np.zeros((n, n))
    assert smoother.held(xf, Pf, xp1, Pp1, Phi1) is (not moved)
    assert smoother._step(xf, Pf, xp1, Pp1, Phi1, xs1, Ps1, -1, *work, xs, Ps)
    x_ref, P_ref = _step_numpy(xf, Pf, xp1, Pp1, Phi1, xs1, Ps1)
    np.testing.assert_allclose(xs, x_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(Ps, P_ref, rtol=0, atol=1e-9)
    if not moved:
        assert np.array_equal(xs, xs1) and np.array_equal(Ps, Ps1)
    else:
        assert not np.array_equal(Ps, Ps1)
