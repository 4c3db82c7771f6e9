"""Sensor models: a loop over the registry (binding, Jacobians vs finite differences) and
checks of the inertial conventions, GNSS geodesy, teeth counting and wheel virtual sensors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fusecli.errors import ModelError
from fusecli.models import rotation as rot
from fusecli.models.registry import MODELS, create_model, motion_models, sensor_models
from fusecli.models.sensors import gnss, wheels

from ._util import assert_jac_close, fd_jac, sample_state

MOTION = {n: create_model(n) for n in motion_models()}
MOTION["kinematic3"] = create_model("kinematic", {"dim": 3, "order": 3})
MOTION["yaw2"] = create_model("yaw", {"order": 2})


def _pairs() -> list[tuple[str, str]]:
    out = []
    for s in sensor_models():
        for mname, m in MOTION.items():
            try:
                create_model(s).bind(m.state_names)
            except ModelError:
                continue
            out.append((s, mname))
    return out


PAIRS = _pairs()


def test_every_sensor_binds_somewhere() -> None:
    """Each registered sensor binds to at least one motion model; the rest raise ModelError."""
    bound = {s for s, _ in PAIRS}
    assert bound == set(sensor_models())
    with pytest.raises(ModelError, match="qw"):
        create_model("accelerometer").bind(MOTION["kinematic"].state_names)
    with pytest.raises(ModelError, match="omega_x"):
        create_model("gyroscope").bind(MOTION["quaternion"].state_names)


@pytest.mark.parametrize(("sensor", "motion"), PAIRS, ids=[f"{s}@{m}" for s, m in PAIRS])
def test_sensor_jacobian_vs_finite_differences(sensor: str, motion: str) -> None:
    """H = ∂h/∂x in the motion model's layout (rel 1e-6); shapes and R agree with meas_names."""
    m = MOTION[motion]
    s = create_model(sensor).bind(m.state_names)
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = sample_state(m, rng)
        y = s.h(x)
        assert y.shape == (len(s.meas_names),) == (len(s.meas_units),)
        assert s.R.shape == (y.size, y.size)
        H = s.H(x)
        assert H.shape == (y.size, m.n)
        assert_jac_close(H, fd_jac(s.h, x), what=f"{sensor}@{motion}")
        # columns of states the sensor does not read are zero
        used = {i for i in s.idx if i >= 0}
        for j in set(range(m.n)) - used:
            assert np.all(H[:, j] == 0)


quats = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: np.linalg.norm(v) > 0.1).map(
    lambda v: np.array(v) / np.linalg.norm(v))
vec = st.tuples(*[st.floats(-3, 3)] * 3).map(np.array)


@settings(max_examples=30, deadline=None)
@given(quats, vec, vec)
def test_inertial_conventions_vs_scipy(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
    """y_acc = R(q)ᵀ(a − g) + b, y_mag = R(q)ᵀ m + b with q body-to-world (scipy inverse)."""
    rb = MOTION["rigid_body"]
    x = rb.default_state()
    names = rb.state_names
    x[names.index("qw"):names.index("qw") + 4] = q
    x[names.index("ax"):names.index("ax") + 3] = a
    x[names.index("bacc_x"):names.index("bacc_x") + 3] = b
    x[names.index("omega_x"):names.index("omega_x") + 3] = a
    x[names.index("bgyro_x"):names.index("bgyro_x") + 3] = -b
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    acc = create_model("accelerometer", {"gravity": 9.81}).bind(names)
    np.testing.assert_allclose(acc.h(x), R.inv().apply(a - np.array([0, 0, -9.81])) + b,
                               atol=1e-12)
    mag = create_model("magnetometer", {"field": [1.0, 20.0, -40.0], "bias": list(b)})
    np.testing.assert_allclose(mag.bind(names).h(x), R.inv().apply([1.0, 20.0, -40.0]) + b,
                               atol=1e-12)
    np.testing.assert_allclose(create_model("gyroscope").bind(names).h(x), a - b, atol=1e-15)


def test_accelerometer_at_rest_reads_plus_g_up() -> None:
    """Level and at rest: (0, 0, +9.81); pitched 90° nose-down, the body x axis reads +g."""
    qm = MOTION["quaternion"]
    acc = create_model("accelerometer").bind(qm.state_names)
    np.testing.assert_allclose(acc.h(np.array([1.0, 0, 0, 0])), [0, 0, 9.81], atol=1e-15)
    q = rot.quat_from_euler(np.array([0.0, np.pi / 2, 0.0]))  # body x points down
    np.testing.assert_allclose(acc.h(q), [-9.81, 0, 0], atol=1e-12)
    # bias parameter used when the state has no bias
    accb = create_model("accelerometer", {"bias": [0.1, 0.2, 0.3]}).bind(qm.state_names)
    np.testing.assert_allclose(accb.h(np.array([1.0, 0, 0, 0])), [0.1, 0.2, 10.11])


# ------------------------------------------------------------------ GNSS


def test_wgs84_known_points_and_roundtrip() -> None:
    """Equator/pole ECEF values; geodetic ↔ ECEF ↔ ENU round trips to < 1 mm."""
    np.testing.assert_allclose(gnss.lla_to_ecef(0.0, 0.0, 0.0), [gnss.WGS84_A, 0, 0])
    np.testing.assert_allclose(gnss.lla_to_ecef(np.pi / 2, 0.3, 0.0), [0, 0, gnss.WGS84_B],
                               atol=1e-6)
    np.testing.assert_allclose(gnss.lla_to_ecef(0.0, np.pi / 2, 100.0),
                               [0, gnss.WGS84_A + 100, 0], atol=1e-6)
    rng = np.random.default_rng(0)
    lat = rng.uniform(-89.9, 89.9, 50)
    lon = rng.uniform(-180, 180, 50)
    alt = rng.uniform(-100, 9000, 50)
    la, _, al = gnss.ecef_to_lla(gnss.lla_to_ecef(np.deg2rad(lat), np.deg2rad(lon), alt))
    np.testing.assert_allclose(np.rad2deg(la), lat, atol=1e-10)
    np.testing.assert_allclose(al, alt, atol=1e-6)
    frame = gnss.LocalENU(58.4, 15.6, 80.0)
    enu = frame.to_enu(lat, lon, alt)
    la2, lo2, al2 = frame.to_lla(enu)
    np.testing.assert_allclose(la2, lat, atol=1e-10)
    np.testing.assert_allclose((lo2 - lon + 180) % 360 - 180, 0, atol=1e-10)
    np.testing.assert_allclose(al2, alt, atol=1e-5)


def test_enu_geometry_vs_radii_and_flat_earth() -> None:
    """A small step north is M·Δφ; 10 km east drops ≈ d²/(2N) below the tangent plane."""
    frame = gnss.LocalENU(58.4, 15.6, 0.0)
    s = np.sin(np.deg2rad(58.4))
    M = gnss.WGS84_A * (1 - gnss.WGS84_E2) / (1 - gnss.WGS84_E2 * s * s) ** 1.5
    enu = frame.to_enu(58.4 + 1e-5, 15.6, 0.0)
    assert enu[1] == pytest.approx(M * np.deg2rad(1e-5), rel=1e-6)
    assert abs(enu[0]) < 1e-9
    far = frame.to_enu(58.4, 15.6 + np.rad2deg(1e4 / (6.39e6 * np.cos(np.deg2rad(58.4)))), 0.0)
    assert far[0] == pytest.approx(1e4, rel=2e-3)
    N = gnss.WGS84_A / np.sqrt(1 - gnss.WGS84_E2 * s * s)
    assert far[2] == pytest.approx(-(far[0] ** 2) / (2 * N), rel=0.01)
    flat = gnss.flat_earth_enu(58.4, 15.6 + 0.1, 0.0, frame)
    exact = frame.to_enu(58.4, 15.6 + 0.1, 0.0)
    assert np.abs(flat - exact)[1:].min() > 1.0  # 5.8 km east: north and up metres off
    near = gnss.flat_earth_enu(58.4 + 1e-4, 15.6 + 1e-4, 0.0, frame)
    assert np.abs(near - frame.to_enu(58.4 + 1e-4, 15.6 + 1e-4, 0.0)).max() < 1e-3
    sensor = create_model("gnss_position", {"dim": 2, "ref_lat_deg": 58.4, "ref_lon_deg": 15.6})
    np.testing.assert_allclose(sensor.to_enu(58.4 + 1e-5, 15.6, 0.0), enu[:2])
    assert sensor.meas_names == ("east", "north")


# ------------------------------------------------------------------ wheels


def test_teeth_counting_constant_speed() -> None:
    """ω = 2πm/(N T_c n) recovers a constant speed within the time-quantisation bound."""
    n_cog, Tc, Ts = 48, 1e-5, 0.01
    t = np.linspace(0, 1.0, 10001)
    om = np.full_like(t, 40.0)
    samples = np.arange(0, 1.0, Ts)
    meas, m, n = wheels.teeth_counting(wheels.simulate_pulse_train(t, om, n_cog), samples,
                                       n_cog, Tc)
    ok = np.isfinite(meas)
    assert ok[2:].all() and np.all(m[2:] >= 2)
    np.testing.assert_allclose(meas[ok], 2 * np.pi * m[ok] / (n_cog * Tc * n[ok]))
    # relative error bounded by one clock tick over n ticks
    assert np.all(np.abs(meas[ok] - 40.0) / 40.0 <= 1.0 / n[ok] + 1e-9)
    # angle quantisation: m is an integer count, so a slow wheel gives intervals without teeth
    slow, ms, _ = wheels.teeth_counting(
        wheels.simulate_pulse_train(t, np.full_like(t, 2.0), n_cog), samples, n_cog, Tc)
    assert np.isnan(slow).any() and np.nanmax(np.abs(slow - 2.0) / 2.0) < 0.01
    assert set(np.unique(ms)) <= {0, 1}


def test_tooth_offsets_add_error_and_ramp_is_tracked() -> None:
    """Uneven teeth give a speed ripple; an accelerating wheel is tracked within 2 %."""
    n_cog, Tc = 48, 1e-6
    t = np.linspace(0, 2.0, 20001)
    samples = np.arange(0.05, 2.0, 0.01)
    offs = np.where(np.arange(n_cog) % 2 == 0, 0.01, -0.01)
    even = wheels.wheel_speed_sensor(t, np.full_like(t, 30.0), samples, n_cog, Tc)
    uneven = wheels.wheel_speed_sensor(t, np.full_like(t, 30.0), samples, n_cog, Tc, offs)
    assert np.nanstd(uneven) > 5 * np.nanstd(even)
    ramp = 10 + 20 * t
    meas = wheels.wheel_speed_sensor(t, ramp, samples, n_cog, Tc)
    truth = np.interp(samples - 0.005, t, ramp)
    assert np.nanmax(np.abs(meas - truth) / truth) < 0.02


def test_virtual_sensors_vs_geometry() -> None:
    """v_x, ψ̇, v₁, v₂ and zero slips follow from rigid-car geometry; the printed "+1" in ψ̇ᵐ
    is wrong."""
    B, L = 1.5, 2.7
    radii = np.array([0.31, 0.30, 0.32, 0.29])
    vx = np.array([10.0, 5.0, 20.0])
    r = np.array([0.3, -0.5, 0.05])
    ground = wheels.wheel_ground_speeds(vx, r, B, L)
    omega = ground / radii
    np.testing.assert_allclose(wheels.virtual_speed(omega, radii), vx)
    np.testing.assert_allclose(wheels.virtual_yaw_rate(omega, radii, B), r)
    v1, v2 = wheels.front_wheel_speeds(vx, r / vx, B, L)
    np.testing.assert_allclose(v1, ground[:, 0])
    np.testing.assert_allclose(v2, ground[:, 1])
    s1, s2 = wheels.wheel_slips(omega, radii, B, L)
    np.testing.assert_allclose(s1, 0, atol=1e-12)
    np.testing.assert_allclose(s2, 0, atol=1e-12)
    s1, _ = wheels.wheel_slips(omega * np.array([1.05, 1, 1, 1]), radii, B, L)
    np.testing.assert_allclose(s1, 0.05, atol=1e-12)
    vxm, psidot = wheels.odometry_inputs(omega, radii, B)
    np.testing.assert_allclose(psidot, r)
    w3r3, w4r4 = omega[:, 2] * radii[2], omega[:, 3] * radii[3]
    printed = vxm * 2 / B * (w3r3 - w4r4) / (w3r3 + w4r4 + 1)
    assert np.abs(printed - r).max() > 0.01
    speed = create_model("wheel_virtual_speed", {"radii": list(radii)})
    np.testing.assert_allclose(speed.from_wheels(omega), vx)
    yr = create_model("wheel_virtual_yaw_rate", {"radii": list(radii), "track": B})
    np.testing.assert_allclose(yr.from_wheels(omega), r)


def test_odometry_dead_reckoning_from_wheels() -> None:
    """Dead reckoning the virtual sensors of a circular drive closes the circle."""
    B, L, radii = 1.5, 2.7, np.full(4, 0.3)
    vx, r = 10.0, 0.2
    omega = wheels.wheel_ground_speeds(vx, r, B, L) / radii
    u = np.array(wheels.odometry_inputs(omega, radii, B))
    m = create_model("odometry")
    x = np.zeros(3)
    T = 2 * np.pi / r / 300
    for _ in range(300):
        x = m.f(x, u, None, T)
    np.testing.assert_allclose(x[:2], 0.0, atol=1e-9)
    assert x[2] == pytest.approx(2 * np.pi, abs=1e-9)


def test_registry_metadata() -> None:
    """Every entry lists kind, states, inputs and documented parameters."""
    for name, spec in MODELS.items():
        assert spec.kind in ("motion", "sensor")
        assert spec.states, name
        for p in spec.params.values():
            assert p.doc, (name, p.name)
        assert spec.summary
