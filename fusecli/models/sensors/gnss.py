"""GNSS position: WGS-84 geodetic ↔ ECEF ↔ local ENU (exact), and the position sensor model.

WGS-84: ``a = 6378137 m``, ``f = 1/298.257223563``, ``e² = f(2 − f)``. Geodetic (φ, λ, h) →
ECEF with the prime-vertical radius ``N = a/√(1 − e² sin²φ)``; ECEF → geodetic by fixed-point
iteration on φ (converged to < 1e-12 rad). Local ENU at a stated reference point
``(φ₀, λ₀, h₀)``: ``enu = R(φ₀, λ₀)(ecef − ecef₀)``. Exact — no flat-earth approximation
(``flat_earth_enu`` is provided only for comparison; it drifts by ~d²/2R_e vertically).
Functions take angles in radians except where named ``_deg``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from fusecli.errors import ModelError
from fusecli.models.base import SensorKernels, SensorModel, SensorParams, param
from fusecli.models.sensors._direct import direct_H, direct_h

Array = np.ndarray

WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_B = WGS84_A * (1.0 - WGS84_F)


def lla_to_ecef(lat: Array, lon: Array, alt: Array) -> Array:
    """Geodetic latitude, longitude [rad] and ellipsoidal height [m] → ECEF (…, 3) [m]."""
    lat, lon, alt = (np.asarray(v, dtype=np.float64) for v in (lat, lon, alt))
    s = np.sin(lat)
    N = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
    return np.stack([(N + alt) * np.cos(lat) * np.cos(lon), (N + alt) * np.cos(lat) * np.sin(lon),
                     (N * (1.0 - WGS84_E2) + alt) * s], axis=-1)


def ecef_to_lla(ecef: Array) -> tuple[Array, Array, Array]:
    """ECEF (…, 3) [m] → (lat [rad], lon [rad], alt [m]) by iteration (exact to 1e-12 rad)."""
    ecef = np.asarray(ecef, dtype=np.float64)
    X, Y, Z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = np.arctan2(Y, X)
    p = np.hypot(X, Y)
    lat = np.arctan2(Z, p * (1.0 - WGS84_E2))
    for _ in range(20):
        s = np.sin(lat)
        N = WGS84_A / np.sqrt(1.0 - WGS84_E2 * s * s)
        alt = p * np.cos(lat) + Z * s - WGS84_A * np.sqrt(1.0 - WGS84_E2 * s * s)
        new = np.arctan2(Z, p * (1.0 - WGS84_E2 * N / (N + alt)))
        done = np.all(np.abs(new - lat) < 1e-14)
        lat = new
        if done:
            break
    s = np.sin(lat)
    alt = p * np.cos(lat) + Z * s - WGS84_A * np.sqrt(1.0 - WGS84_E2 * s * s)
    return lat, lon, alt


def enu_rotation(lat0: float, lon0: float) -> Array:
    """Rotation ECEF → ENU at (lat0, lon0) [rad]; rows are the east, north, up unit vectors."""
    sl, cl = np.sin(lat0), np.cos(lat0)
    so, co = np.sin(lon0), np.cos(lon0)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


@dataclasses.dataclass(frozen=True)
class LocalENU:
    """A local ENU frame at a stated reference point (degrees, metres)."""

    lat0_deg: float
    lon0_deg: float
    alt0: float = 0.0

    def _ref(self) -> tuple[Array, Array]:
        lat0, lon0 = np.deg2rad(self.lat0_deg), np.deg2rad(self.lon0_deg)
        return lla_to_ecef(lat0, lon0, self.alt0), enu_rotation(lat0, lon0)

    def to_enu(self, lat_deg: Array, lon_deg: Array, alt: Array) -> Array:
        """Geodetic [deg, deg, m] → ENU (…, 3) [m] relative to the reference point."""
        e0, R = self._ref()
        ecef = lla_to_ecef(np.deg2rad(lat_deg), np.deg2rad(lon_deg), alt)
        return (ecef - e0) @ R.T

    def to_lla(self, enu: Array) -> tuple[Array, Array, Array]:
        """ENU (…, 3) [m] → geodetic (lat_deg, lon_deg, alt)."""
        e0, R = self._ref()
        lat, lon, alt = ecef_to_lla(np.asarray(enu, dtype=np.float64) @ R + e0)
        return np.rad2deg(lat), np.rad2deg(lon), alt


def flat_earth_enu(lat_deg: Array, lon_deg: Array, alt: Array, ref: LocalENU) -> Array:
    """Flat-earth (equirectangular, local radii of curvature) ENU — approximate, for comparison."""
    lat0 = np.deg2rad(ref.lat0_deg)
    s = np.sin(lat0)
    N = WGS84_A / np.sqrt(1 - WGS84_E2 * s * s)
    M = WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s) ** 1.5
    dlat = np.deg2rad(np.asarray(lat_deg) - ref.lat0_deg)
    dlon = np.deg2rad(np.asarray(lon_deg) - ref.lon0_deg)
    return np.stack([(N + ref.alt0) * np.cos(lat0) * dlon, (M + ref.alt0) * dlat,
                     np.asarray(alt, dtype=np.float64) - ref.alt0], axis=-1)


@njit(cache=True)
def lagged_position_h(x: Array, idx: Array, p: Array) -> Array:
    """``y = p − τ ṗ`` (the position τ seconds ago, to first order); idx = (dim position
    states, v, h, vx, vy, vz) with −1 for absent ones, p = (τ, dim); ṗ = v(cos h, sin h, 0)
    when v, h are states, else (vx, vy, vz)."""
    dim = int(p[1])
    tau = p[0]
    out = np.empty(dim)
    polar = idx[dim] >= 0 and idx[dim + 1] >= 0
    for i in range(dim):
        out[i] = x[idx[i]]
        if polar:
            v, hd = x[idx[dim]], x[idx[dim + 1]]
            if i == 0:
                out[i] -= tau * v * np.cos(hd)
            elif i == 1:
                out[i] -= tau * v * np.sin(hd)
        elif idx[dim + 2 + i] >= 0:
            out[i] -= tau * x[idx[dim + 2 + i]]
    return out


@njit(cache=True)
def lagged_position_H(x: Array, idx: Array, p: Array) -> Array:
    """Analytic Jacobian of lagged_position_h."""
    dim = int(p[1])
    tau = p[0]
    H = np.zeros((dim, x.shape[0]))
    polar = idx[dim] >= 0 and idx[dim + 1] >= 0
    for i in range(dim):
        H[i, idx[i]] = 1.0
        if polar:
            v, hd = x[idx[dim]], x[idx[dim + 1]]
            if i == 0:
                H[i, idx[dim]] -= tau * np.cos(hd)
                H[i, idx[dim + 1]] += tau * v * np.sin(hd)
            elif i == 1:
                H[i, idx[dim]] -= tau * np.sin(hd)
                H[i, idx[dim + 1]] -= tau * v * np.cos(hd)
        elif idx[dim + 2 + i] >= 0:
            H[i, idx[dim + 2 + i]] -= tau
    return H


@dataclasses.dataclass(frozen=True)
class GnssParams(SensorParams):
    """Parameters of ``gnss_position``."""

    std: float | tuple[float, ...] = param(2.0, "position noise std per ENU axis", unit="m")
    dim: int = param(3, "2 (east, north) or 3 (east, north, up)", ("2", "3"))
    ref_lat_deg: float = param(0.0, "latitude of the ENU origin", unit="deg")
    ref_lon_deg: float = param(0.0, "longitude of the ENU origin", unit="deg")
    ref_alt: float = param(0.0, "ellipsoidal height of the ENU origin", unit="m")
    latency: float = param(
        0.0, "age of a fix when it is logged (receiver latency): the fix is the position τ "
        "seconds before its stamp, y = p − τ·ṗ (needs v, h or vx, vy states; 0: none)", unit="s")


class GnssPosition(SensorModel):
    """GNSS position in local ENU: ``y = p + e`` with p = (px, py[, pz]) [m].

    Measures ``east, north[, up]`` [m]. Needs ``px, py`` (and ``pz`` for dim 3). Convert a
    fix with ``to_enu(lat_deg, lon_deg, alt)`` — exact WGS-84 via ECEF relative to the stated
    reference point (``ref_lat_deg``, ``ref_lon_deg``, ``ref_alt``).

    ``latency`` τ > 0: a receiver stamps (or the logger records) a fix when it arrives, τ
    after the instant it describes, so ``y = p(t − τ) + e ≈ p − τ ṗ + e`` with ṗ =
    ``v (cos h, sin h)`` (polar-velocity models) or ``(vx, vy[, vz])``. Uncompensated, a
    vehicle at speed v sees an along-track error v·τ (10 m at 36 km/h and τ = 1 s).
    """

    name = "gnss_position"
    Params = GnssParams
    equations = """
y = p + e (local ENU);  p from (lat, lon, h): WGS-84 → ECEF → ENU at the reference point
"""

    def _setup(self) -> None:
        dim = int(self.params.dim)
        self.required_states = ("px", "py", "pz")[:dim]
        self.meas_names = ("east", "north", "up")[:dim]
        self.meas_units = ("m",) * dim
        tau = float(self.params.latency)
        if not (np.isfinite(tau) and 0.0 <= tau <= 10.0):
            raise ModelError(f"sensor '{self.name}': latency must be between 0 and 10 s, got "
                             f"{self.params.latency!r}", where=self.where)
        if tau > 0.0:
            self.optional_states = ("v", "h", "vx", "vy", "vz")
            self.kernels = SensorKernels(lagged_position_h, lagged_position_H)
        else:
            self.kernels = SensorKernels(direct_h, direct_H)
        self.frame = LocalENU(self.params.ref_lat_deg, self.params.ref_lon_deg,
                              self.params.ref_alt)

    def _param_vector(self) -> Array:
        return np.array([float(self.params.latency), float(len(self.meas_names))])

    def indices(self, state_names: tuple[str, ...] | list[str]) -> Array:
        """As the base; with a latency the state must also have a velocity (v, h or vx, vy)."""
        idx = super().indices(state_names)
        if self.params.latency > 0 and state_names != self.required_states + \
                self.optional_states:
            names = set(state_names)
            if not ({"v", "h"} <= names or {"vx", "vy"} <= names):
                raise ModelError(
                    f"sensor '{self.name}': latency {self.params.latency} s needs the velocity "
                    f"(states v, h or vx, vy); the motion model has {', '.join(state_names)}",
                    where=self.where, hint="set latency: 0 or choose a model with a velocity")
        return idx

    def to_enu(self, lat_deg: Array, lon_deg: Array, alt: Array) -> Array:
        """Measurement (…, dim) from geodetic fixes [deg, deg, m]."""
        return self.frame.to_enu(lat_deg, lon_deg, alt)[..., : len(self.meas_names)]
