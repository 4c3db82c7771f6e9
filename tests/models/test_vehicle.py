"""The vehicle family: ``vehicle_ct`` (ct_polar + gyro bias + rear radius scales),
``rear_wheel_speeds``, ``yaw_rate_gyro``, binding of the existing sensors, and an EKF drive
showing that the radius scales are observable and keep dead reckoning through a GNSS outage."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusecli.errors import ModelError
from fusecli.models.registry import MODELS, create_model
from fusecli.models.sensors import wheels

from ._util import fd_jac, integrate

REPO_CONFIGS = Path(__file__).resolve().parents[2] / "configs"

STATES = ("px", "py", "v", "h", "omega", "bgz", "kl", "kr")


def _state(om: float = 0.2) -> np.ndarray:
    return np.array([3.0, -2.0, 12.0, 0.7, om, 0.004, 1.006, 0.998])


# ------------------------------------------------------------------ motion model


def test_vehicle_ct_is_ct_polar_plus_random_walks() -> None:
    """The first five states step exactly like ct_polar; bgz, kl, kr are random walks; the
    Jacobians are block-diagonal; Q of the parameter block is T·diag(PSD)."""
    m = create_model("vehicle_ct")
    ct = create_model("ct_polar")
    assert m.state_names == STATES and MODELS["vehicle_ct"].kind == "motion"
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = _state(rng.normal(scale=0.5)) + rng.normal(scale=0.1, size=8)
        w = rng.normal(size=5)
        for T in (0.02, 0.5):
            y = m.f(x, None, w, T)
            np.testing.assert_allclose(y[:5], ct.f(x[:5], None, w[:2], T), atol=1e-13)
            np.testing.assert_allclose(y[5:], x[5:] + T * w[2:], atol=1e-15)
            F, G = m.jacobians(x, None, T)
            Fc, Gc = ct.jacobians(x[:5], None, T)
            np.testing.assert_allclose(F[:5, :5], Fc, atol=1e-13)
            np.testing.assert_array_equal(F[5:, 5:], np.eye(3))
            assert not F[:5, 5:].any() and not F[5:, :5].any()
            np.testing.assert_allclose(G[:5, :2], Gc, atol=1e-13)
            np.testing.assert_allclose(G[5:, 2:], T * np.eye(3))
            assert not G[:5, 2:].any() and not G[5:, :2].any()
    psd = m.noise_psd
    np.testing.assert_allclose(psd, [0.5**2, 0.1**2, 1e-5**2, 1e-5**2, 1e-5**2])
    Q = m.Q(0.1, _state())
    np.testing.assert_allclose(Q[5:, 5:], 0.1 * np.diag(psd[2:]), rtol=1e-9, atol=1e-22)
    np.testing.assert_allclose(Q[:5, :5], create_model(
        "ct_polar", {"noise": list(psd[:2])}).Q(0.1, _state()[:5]), rtol=1e-9, atol=1e-20)


@pytest.mark.parametrize("om", [0.0, 1e-12, 1e-6])
def test_vehicle_ct_turn_rate_to_zero(om: float) -> None:
    """At ω → 0 the step is finite, close to the straight line, equal to the integrated model,
    and F equals finite differences."""
    m = create_model("vehicle_ct")
    x = _state(om)
    T = 0.5
    y = m.f(x, None, None, T)
    F, G = m.jacobians(x, None, T)
    assert np.all(np.isfinite(y)) and np.all(np.isfinite(F)) and np.all(np.isfinite(G))
    straight = x.copy()
    straight[:2] += 12.0 * T * np.array([np.cos(0.7), np.sin(0.7)])
    straight[3] += om * T
    assert np.abs(y - straight).max() <= 12 * 12 * abs(om) * T**2 + 1e-12
    np.testing.assert_allclose(y, integrate(m, x, None, None, T), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(F, fd_jac(lambda s: m.f(s, None, None, T), x), atol=1e-6)


def test_vehicle_ct_noise_parameters() -> None:
    """Named densities set the PSDs; ``noise`` overrides them; negative densities are errors."""
    m = create_model("vehicle_ct", {"accel_noise": 2.0, "scale_rw": 3e-5})
    np.testing.assert_allclose(m.noise_psd, [4.0, 0.01, 1e-10, 9e-10, 9e-10])
    np.testing.assert_allclose(create_model("vehicle_ct", {"noise": 0.3}).noise_psd, [0.3] * 5)
    np.testing.assert_allclose(create_model("vehicle_ct", {"noise": [1, 2, 3, 4, 5]}).noise_psd,
                               [1, 2, 3, 4, 5])
    with pytest.raises(ModelError, match="scale_rw"):
        create_model("vehicle_ct", {"scale_rw": -1.0})
    with pytest.raises(ModelError, match="noise"):
        create_model("vehicle_ct", {"noise": [1.0, 2.0]})
    info = MODELS["vehicle_ct"].params
    assert info["scale_rw"].unit == "1/√s" and info["gyro_bias_rw"].unit == "rad/s/√s"


# ------------------------------------------------------------------ sensors


def test_rear_wheel_speeds_geometry_and_virtual_round_trip() -> None:
    """h = rigid-car rear ground speeds / (r₀k); the left-turn outer (right) wheel turns
    faster; the virtual sensors with radii r₀k give back v and ω; without kl, kr (ct_polar)
    the scales are 1."""
    B, r0 = 1.62, 0.31
    s = create_model("rear_wheel_speeds").bind(STATES)
    assert s.meas_names == ("rl", "rr") and s.p.tolist() == [B, r0]
    x = _state(0.3)
    v, om, kl, kr = x[2], x[4], x[6], x[7]
    ground = wheels.wheel_ground_speeds(v, om, B, 2.84)  # 1 FR, 2 FL, 3 RR, 4 RL
    y = s.h(x)
    np.testing.assert_allclose(y, [ground[3] / (r0 * kl), ground[2] / (r0 * kr)], rtol=1e-14)
    assert y[1] * kr > y[0] * kl  # ω > 0: counter-clockwise, right wheel outside
    omega4 = np.array([0.0, 0.0, y[1], y[0]])  # ω₁…ω₄
    radii = [r0, r0, r0 * kr, r0 * kl]
    assert create_model("wheel_virtual_speed", {"radii": radii}).from_wheels(
        omega4) == pytest.approx(v, rel=1e-14)
    assert create_model("wheel_virtual_yaw_rate", {"radii": radii, "track": B}).from_wheels(
        omega4) == pytest.approx(om, rel=1e-12)
    H = s.H(x)
    np.testing.assert_allclose(H, fd_jac(s.h, x), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(H[:, 6:], [[-y[0] / kl, 0], [0, -y[1] / kr]], rtol=1e-14)
    sp = create_model("rear_wheel_speeds", {"track": 1.5, "nominal_radius": 0.3}).bind(
        create_model("ct_polar").state_names)
    assert list(sp.idx) == [2, 4, -1, -1]
    np.testing.assert_allclose(sp.h(x[:5]), [(v - 0.75 * om) / 0.3, (v + 0.75 * om) / 0.3])
    np.testing.assert_allclose(sp.H(x[:5]), fd_jac(sp.h, x[:5]), rtol=1e-7, atol=1e-7)
    assert "kl, kr (1 if absent)" in create_model("rear_wheel_speeds").describe()
    with pytest.raises(ModelError, match="nominal_radius"):
        create_model("rear_wheel_speeds", {"nominal_radius": 0.0})
    with pytest.raises(ModelError, match="v"):
        create_model("rear_wheel_speeds").bind(create_model("ct_cartesian").state_names)


def test_yaw_rate_gyro_bias_state_or_parameter() -> None:
    """y = ω + bgz with the bias state; ω + bias parameter without it; needs omega."""
    g = create_model("yaw_rate_gyro").bind(STATES)
    x = _state(0.25)
    assert g.h(x)[0] == pytest.approx(0.254)
    H = g.H(x)
    assert H[0, 4] == 1.0 and H[0, 5] == 1.0 and np.count_nonzero(H) == 2
    gp = create_model("yaw_rate_gyro", {"bias": 0.01}).bind(create_model("ct_polar").state_names)
    assert gp.h(x[:5])[0] == pytest.approx(0.26)
    with pytest.raises(ModelError, match="omega"):
        create_model("yaw_rate_gyro").bind(create_model("odometry").state_names)


def test_existing_sensors_bind_to_vehicle_ct() -> None:
    """wheel_virtual_speed → v, wheel_virtual_yaw_rate → omega, gnss_position (dim 2) →
    px, py; the 3-D GNSS needs pz, which vehicle_ct lacks."""
    x = _state(0.25)
    cases = {"wheel_virtual_speed": ({}, [2], [12.0]),
             "wheel_virtual_yaw_rate": ({}, [4], [0.25]),
             "gnss_position": ({"dim": 2}, [0, 1], [3.0, -2.0])}
    for name, (params, cols, want) in cases.items():
        s = create_model(name, params).bind(STATES)
        np.testing.assert_allclose(s.h(x), want)
        H = s.H(x)
        expect = np.zeros((len(cols), 8))
        expect[np.arange(len(cols)), cols] = 1.0
        np.testing.assert_array_equal(H, expect)
    with pytest.raises(ModelError, match="pz"):
        create_model("gnss_position").bind(STATES)


# ------------------------------------------------------------------ observability


def _drive(seed: int = 0):
    from fusecli.filters.runner import run_filter
    from fusecli.filters.spec import FilterSpec, SensorBinding
    from fusecli.log import SensorLog, Stream
    from fusecli.simulate.car import simulate_car

    sim = simulate_car(120.0, seed)
    enu = sim.reference.to_enu(sim.gnss[:, 0], sim.gnss[:, 1], sim.gnss[:, 2])
    log = SensorLog({
        "wheels": Stream(sim.t_wheel_ns, sim.wheels, ("fl", "fr", "rl", "rr"), "rad/s"),
        "gyr": Stream(sim.t_imu_ns, sim.gyr, ("x", "y", "z"), "rad/s"),
        "gnss": Stream(sim.t_gnss_ns, enu[:, :2], ("x", "y"), "m", frame="enu"),
    })
    r0, B = sim.params["nominal_radius"], sim.params["track"]
    bindings = [
        SensorBinding("wheels", sensor=create_model(
            "rear_wheel_speeds", {"track": B, "nominal_radius": r0}), columns=("rl", "rr")),
        SensorBinding("gyr", sensor=create_model("yaw_rate_gyro", {"std": 0.002}),
                      columns=("z",)),
        SensorBinding("gnss", sensor=create_model("gnss_position", {"dim": 2, "std": 1.5})),
    ]
    # start at the first fix, at rest, heading unknown to 0.5 rad (truth 0.3), nominal radii
    x0 = np.array([enu[0, 0], enu[0, 1], 0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    out = {}
    for label, k_std, rw in (("estimated", 0.01, 1e-5), ("nominal", 0.0, 0.0)):
        P0 = np.diag([3.0, 3.0, 1.0, 0.5, 0.1, 0.01, k_std, k_std]) ** 2
        motion = create_model("vehicle_ct", {"scale_rw": rw})
        out[label] = run_filter(log, motion, bindings, FilterSpec("ekf", covariance="full"),
                                x0, P0)
    return sim, out


def test_radius_scales_observable_and_outage_bounded() -> None:
    """EKF on vehicle_ct with rear wheel speeds + yaw gyro + GNSS (30 s outage): kl, kr
    converge to the true radius ratios within 3σ, their difference is resolved, the gyro
    bias is found, and the position error at the end of the outage stays a few metres —
    two orders of magnitude below the same filter with the radii frozen at nominal."""
    sim, out = _drive(0)
    res = out["estimated"]
    r0 = sim.params["nominal_radius"]
    k_true = np.array([sim.radii["rl"], sim.radii["rr"]]) / r0
    P = res.P[-1]
    k_hat, k_sd = res.x[-1, 6:8], np.sqrt(np.diag(P)[6:8])
    d = np.zeros(8)
    d[6], d[7] = 1.0, -1.0
    diff_sd = float(np.sqrt(d @ P @ d))
    diff_hat, diff_true = k_hat[0] - k_hat[1], k_true[0] - k_true[1]
    print(f"\nkl {k_hat[0]:.5f} ± {k_sd[0]:.5f} (true {k_true[0]:.5f}), "
          f"kr {k_hat[1]:.5f} ± {k_sd[1]:.5f} (true {k_true[1]:.5f}), "
          f"kl−kr {diff_hat:.5f} ± {diff_sd:.5f} (true {diff_true:.5f}), "
          f"bgz {res.x[-1, 5]:.5f} ± {np.sqrt(P[5, 5]):.5f} (true {sim.params['gyro_bias_z']})")
    assert np.all(np.abs(k_hat - k_true) <= 3 * k_sd)
    assert np.all(k_sd < 2e-3)  # learnt from the 1e-2 prior
    assert abs(diff_hat - diff_true) <= 3 * diff_sd and diff_sd < 3e-4
    assert abs(diff_hat) > 10 * diff_sd  # the unequal radii are resolved
    assert abs(res.x[-1, 5] - sim.params["gyro_bias_z"]) <= 3 * np.sqrt(P[5, 5])
    assert res.counts["wheels"]["updates"] == len(sim.t_wheel_ns)

    tg = sim.t_gnss_ns
    gap = int(np.argmax(np.diff(tg)))
    t_a, t_b = tg[gap], tg[gap + 1]
    assert (t_b - t_a) * 1e-9 > 25.0
    errors = {}
    for label, r in out.items():
        ex = np.interp(r.t_ns, sim.t_truth_ns, sim.truth[:, 0])
        ey = np.interp(r.t_ns, sim.t_truth_ns, sim.truth[:, 1])
        err = np.hypot(r.x[:, 0] - ex, r.x[:, 1] - ey)
        i = int(np.searchsorted(r.t_ns, t_b)) - 1  # last row before GNSS returns
        during = (r.t_ns > t_a) & (r.t_ns < t_b)
        errors[label] = (err[i], err[during].max(), float(np.sqrt(np.trace(r.P[i, :2, :2]))),
                         float(np.sqrt(np.mean(err[r.t_ns < t_a] ** 2))))
    e_end, e_max, sd_end, rms_before = errors["estimated"]
    print(f"outage {(t_b - t_a) * 1e-9:.0f} s: position error at its end {e_end:.2f} m "
          f"(max {e_max:.2f} m, σ {sd_end:.2f} m; rms before {rms_before:.2f} m); "
          f"radii frozen at nominal: {errors['nominal'][0]:.1f} m")
    assert e_max < 5.0 and e_end <= 3 * sd_end
    assert rms_before < 1.5
    assert errors["nominal"][0] > 10 * e_end


# ------------------------------------------------------------------ four wheels

STATES4 = ("px", "py", "v", "h", "omega", "bgz", "kfl", "kfr", "krl", "krr")


def test_vehicle_4w_is_vehicle_ct_with_four_scales() -> None:
    """vehicle_4w steps like ct_polar with five random walks; F, G equal finite differences;
    the default PSD repeats scale_rw² for each of the four scales."""
    m = create_model("vehicle_4w")
    ct = create_model("ct_polar")
    assert m.state_names == STATES4 and len(m.noise_names) == 7
    rng = np.random.default_rng(4)
    x = np.array([3.0, -2.0, 12.0, 0.7, 0.2, 0.004, 1.01, 0.99, 1.002, 0.997])
    w = rng.normal(size=7)
    for T in (0.02, 0.5):
        y = m.f(x, None, w, T)
        np.testing.assert_allclose(y[:5], ct.f(x[:5], None, w[:2], T), atol=1e-13)
        np.testing.assert_allclose(y[5:], x[5:] + T * w[2:], atol=1e-15)
        F, G = m.jacobians(x, None, T)
        np.testing.assert_allclose(F, fd_jac(lambda z, T=T: m.f(z, None, np.zeros(7), T), x),
                                   rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(G, fd_jac(lambda q, T=T: m.f(x, None, q, T), w),
                                   rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(m.noise_psd, [0.25, 0.01, 1e-10, 1e-10, 1e-10, 1e-10, 1e-10])
    with pytest.raises(ModelError, match="7"):
        create_model("vehicle_4w", {"noise": [1.0, 2.0, 3.0]}).noise_psd  # noqa: B018


@pytest.mark.parametrize("v, om", [(12.0, 0.3), (8.0, -0.5), (0.5, 0.4), (-3.0, 0.2),
                                   (0.0, 0.0), (5.0, 0.0)])
def test_four_wheel_speeds_rigid_body_geometry(v: float, om: float) -> None:
    """Each wheel's ground speed is the norm of the rigid-body velocity at its contact point
    (front: any steering angle; sign of the longitudinal part); H equals finite differences
    away from standstill; the rear pair equals rear_wheel_speeds."""
    Bf, Br, L, r0 = 1.51, 1.62, 2.84, 0.31
    s = create_model("four_wheel_speeds").bind(STATES4)
    assert s.meas_names == ("fl", "fr", "rl", "rr") and s.p.tolist() == [Bf, Br, L, r0]
    x = np.array([0.0, 0.0, v, 0.4, om, 0.0, 1.01, 0.99, 1.002, 0.997])
    k = x[6:]
    y = s.h(x)
    for i, (xb, yb) in enumerate(((L, Bf / 2), (L, -Bf / 2), (0.0, Br / 2), (0.0, -Br / 2))):
        vel = np.array([v - om * yb, om * xb])  # ω × r in the body frame (x fwd, y left)
        ground = np.copysign(np.linalg.norm(vel), vel[0])
        assert y[i] * r0 * k[i] == pytest.approx(ground, abs=1e-12)
    rear = create_model("rear_wheel_speeds").bind(STATES).h(
        np.array([0.0, 0.0, v, 0.4, om, 0.0, k[2], k[3]]))
    np.testing.assert_allclose(y[2:], rear, rtol=1e-14, atol=1e-14)
    if abs(v) > 0.1:
        np.testing.assert_allclose(s.H(x), fd_jac(s.h, x), rtol=1e-6, atol=1e-7)
    else:
        assert np.all(np.isfinite(s.H(x)))
    if om > 0 and v > 1:
        assert y[1] * k[1] > y[0] * k[0] and y[3] * k[3] > y[2] * k[2]  # right = outer
    sp = create_model("four_wheel_speeds").bind(create_model("ct_polar").state_names)
    assert list(sp.idx) == [2, 4, -1, -1, -1, -1]
    assert "(1 if absent)" in create_model("four_wheel_speeds").describe()
    with pytest.raises(ModelError, match="wheelbase"):
        create_model("four_wheel_speeds", {"wheelbase": 0.0})


@pytest.mark.parametrize("model", ["vehicle_4w", "ct_cartesian", "ct_polar"])
def test_gnss_latency_is_the_position_tau_seconds_earlier(model: str) -> None:
    """latency τ: y = p − τ ṗ (ṗ from v, h or vx, vy); H equals finite differences; τ = 0
    is the plain position; a model without a velocity is refused; τ outside [0, 10] s too."""
    m = create_model(model)
    x = m.default_state() + 0.3
    s = create_model("gnss_position", {"dim": 2, "latency": 0.8}).bind(m.state_names)
    names = m.state_names
    if "v" in names:
        v, hd = x[names.index("v")], x[names.index("h")]
        vel = v * np.array([np.cos(hd), np.sin(hd)])
    else:
        vel = x[[names.index("vx"), names.index("vy")]]
    np.testing.assert_allclose(s.h(x), x[:2] - 0.8 * vel, rtol=1e-13)
    # first-order: equals the CT step backwards by τ up to O(τ²ω)
    np.testing.assert_allclose(s.H(x), fd_jac(s.h, x), rtol=1e-7, atol=1e-8)
    s0 = create_model("gnss_position", {"dim": 2}).bind(m.state_names)
    np.testing.assert_array_equal(s0.h(x), x[:2])
    with pytest.raises(ModelError, match="velocity"):
        create_model("gnss_position", {"dim": 2, "latency": 0.5}).bind(
            create_model("odometry").state_names)
    with pytest.raises(ModelError, match="latency"):
        create_model("gnss_position", {"dim": 2, "latency": -1.0})


def test_vehicle_yaml_on_a_simulated_drive_with_the_audi_geometry_and_gnss_latency(
        tmp_path) -> None:
    """configs/vehicle.yaml as shipped (four wheels, front track 1.51 m, GNSS latency 0.75 s)
    on a simulated drive with that geometry and latency (RTS, as configured): positions
    within 0.6 m RMS of the truth through a GNSS outage, heading within 0.4°; without the
    latency model (τ = 0) the along-track error of the late fixes (v·τ ≈ 7 m) shows
    (measured 0.45 m / 0.24° vs 1.96 m; seed 4: 0.32 m / 0.09° vs 5.2 m)."""
    from fusecli.cli.simulate_cmd import _car
    from fusecli.config import load_config
    from fusecli.models.sensors.gnss import LocalENU
    from fusecli.pipeline import run

    log, truth, _ = _car(90.0, 100.0, 3, gnss_latency=0.75)
    pos = truth["pos"]
    errs = {}
    for lat in (0.75, 0.0):
        cfg = load_config(REPO_CONFIGS / "vehicle.yaml", [f"sensors.gnss.params.latency={lat}"])
        res = run(cfg, log)
        ref = res.report["enu_reference"]
        shift = LocalENU(ref["lat_deg"], ref["lon_deg"], ref["alt_m"]).to_enu(
            *LocalENU(58.40511823, 15.59196162, 80.0).to_lla(np.zeros((1, 3))))[0, :2]
        est = np.column_stack([np.interp(pos.t_ns, res.t_ns, res.position[:, j])
                               for j in (0, 1)]) - shift
        errs[lat] = float(np.sqrt(np.mean(np.sum((est - pos.values[:, :2]) ** 2, axis=1))))
        if lat:
            h = np.interp(pos.t_ns, res.t_ns, res.column("h"))
            dh = np.angle(np.exp(1j * (h - truth["psi"].values[:, 0])))
            assert np.degrees(np.sqrt(np.mean(dh**2))) < 0.4
    assert errs[0.75] < 0.6 and errs[0.0] > 1.5, errs
