"""Registry of the model library: the names used in YAML → model classes with metadata.

``create_model(name, params, where=...)`` builds a model from a YAML mapping; unknown names
or parameters and invalid choices raise ``ModelError`` naming the key, listing the valid
choices and suggesting the nearest name (difflib).

Motion models (state order):

* ``kinematic``  — p, v, a per axis: ``px[,py,pz], vx…, ax…`` (params dim, order, input)
* ``yaw``        — ``psi[, psi_dot[, psi_ddot]]`` (params order, input)
* ``euler``      — ``phi, theta, psi`` (gyro input ``gx gy gz``)
* ``quaternion`` — ``qw qx qy qz`` (gyro input)
* ``quaternion_double_integrated`` — ``qw qx qy qz omega_x omega_y omega_z``
* ``rigid_body`` — 22: ``p(3) v(3) a(3) q(4) omega(3) bacc(3) bgyro(3)``
* ``ct_cartesian`` — ``px py vx vy omega``;  ``ct_polar`` — ``px py v h omega``
* ``ct_body``    — ``psi curv`` (input ``vx``)
* ``odometry``   — ``px py psi`` (inputs ``vx yaw_rate``)
* ``vehicle_ct`` — ``px py v h omega bgz kl kr`` (ct_polar + gyro z bias + rear radius scales)
* ``vehicle_4w`` — ``px py v h omega bgz kfl kfr krl krr`` (ct_polar + bias + four radius scales)
* ``planar_ins`` — ``px py v h theta b_gy b_gz`` (inputs ``a_x a_y omega_x omega_y omega_z``)
* ``robot_ct``   — ``px py v h omega bgz kv kw`` (ct_polar + gyro z bias + odometry scales)

Sensor models: ``accelerometer``, ``gyroscope``, ``magnetometer``, ``gnss_position``,
``wheel_virtual_speed``, ``wheel_virtual_yaw_rate``, ``curvature``, ``quaternion_norm``,
``rear_wheel_speeds``, ``four_wheel_speeds``, ``yaw_rate_gyro``, ``odometry_twist``.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Mapping
from typing import Any

from fusecli.errors import ModelError
from fusecli.models.base import MotionModel, SensorModel
from fusecli.models.motion.coordinated_turn import CtBody, CtCartesian, CtPolar
from fusecli.models.motion.euler import Euler
from fusecli.models.motion.kinematics import Kinematic, Yaw
from fusecli.models.motion.odometry import Odometry
from fusecli.models.motion.planar_ins import PlanarIns
from fusecli.models.motion.quaternion import Quaternion, QuaternionDoubleIntegrated
from fusecli.models.motion.rigid_body import RigidBody
from fusecli.models.motion.robot import RobotCt
from fusecli.models.motion.vehicle import VehicleCt, VehicleFourWheel
from fusecli.models.sensors.gnss import GnssPosition
from fusecli.models.sensors.inertial import Accelerometer, Gyroscope, Magnetometer, QuaternionNorm
from fusecli.models.sensors.odometry_twist import OdometryTwist
from fusecli.models.sensors.vehicle import FourWheelSpeeds, RearWheelSpeeds, YawRateGyro
from fusecli.models.sensors.wheels import Curvature, WheelVirtualSpeed, WheelVirtualYawRate


@dataclasses.dataclass(frozen=True)
class ParamInfo:
    """One model parameter: default, description, allowed choices, unit."""

    name: str
    default: Any
    doc: str
    choices: tuple[str, ...] | None
    unit: str


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """Registry entry: name, kind ("motion" / "sensor"), class and metadata."""

    name: str
    kind: str
    cls: type
    summary: str

    @property
    def params(self) -> dict[str, ParamInfo]:
        """Parameters with defaults and descriptions (from the model's Params dataclass)."""
        out = {}
        for f in dataclasses.fields(self.cls.Params):
            out[f.name] = ParamInfo(f.name, f.default, f.metadata.get("doc", ""),
                                    f.metadata.get("choices"), f.metadata.get("unit", ""))
        return out

    def default(self) -> MotionModel | SensorModel:
        """An instance with default parameters."""
        return self.cls()

    @property
    def states(self) -> tuple[str, ...]:
        """State names of the default instance (sensors: the states they read)."""
        return self.default().state_names

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input names of the default instance (empty for sensors)."""
        return getattr(self.default(), "input_names", ())


def _spec(cls: type, kind: str) -> ModelSpec:
    return ModelSpec(cls.name, kind, cls, (cls.__doc__ or "").strip().splitlines()[0])


MODELS: dict[str, ModelSpec] = {
    s.name: s
    for s in [
        *(_spec(c, "motion") for c in (Kinematic, Yaw, Euler, Quaternion,
                                       QuaternionDoubleIntegrated, RigidBody, CtCartesian,
                                       CtPolar, CtBody, Odometry)),
        *(_spec(c, "sensor") for c in (Accelerometer, Gyroscope, Magnetometer, GnssPosition,
                                       WheelVirtualSpeed, WheelVirtualYawRate, Curvature,
                                       QuaternionNorm)),
        _spec(VehicleCt, "motion"),
        _spec(VehicleFourWheel, "motion"),
        *(_spec(c, "sensor") for c in (RearWheelSpeeds, FourWheelSpeeds, YawRateGyro)),
        *(_spec(c, "motion") for c in (PlanarIns, RobotCt)),
        _spec(OdometryTwist, "sensor"),
    ]
}


def _nearest(word: str, choices: typing.Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    return f"did you mean '{close[0]}'? " if close else ""


def _coerce(value: Any, default: Any, key: str, where: str | None) -> Any:
    """Convert a YAML value to the type of the field's default."""
    try:
        if isinstance(default, tuple):
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                return float(value)
            return tuple(float(v) for v in value)
        if isinstance(default, bool):
            return bool(value)
        if isinstance(default, int):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(default, float):
            if isinstance(value, (list, tuple)):
                return tuple(float(v) for v in value)
            return float(value)
        if isinstance(default, str):
            return str(value)
    except (TypeError, ValueError):
        raise ModelError(
            f"parameter '{key}' has value {value!r}, expected {type(default).__name__}"
            f" like {default!r}", where=where) from None
    return value


def create_model(
    name: str, params: Mapping[str, Any] | None = None, *, where: str | None = None
) -> MotionModel | SensorModel:
    """Build a registered model from its name and a parameter mapping (YAML)."""
    spec = MODELS.get(name)
    if spec is None:
        raise ModelError(
            f"unknown model '{name}'", where=where,
            hint=f"{_nearest(str(name), MODELS)}valid models: {', '.join(MODELS)}")
    info = spec.params
    kwargs: dict[str, Any] = {}
    for key, value in (params or {}).items():
        if key not in info:
            raise ModelError(
                f"unknown parameter '{key}' for model '{name}'",
                where=f"{where}.{key}" if where else key,
                hint=f"{_nearest(str(key), info)}valid parameters: {', '.join(info)}")
        pwhere = f"{where}.{key}" if where else key
        kwargs[key] = _coerce(value, info[key].default, key, pwhere)
        choices = info[key].choices
        if choices and str(kwargs[key]) not in choices:
            raise ModelError(
                f"invalid value {value!r} for parameter '{key}' of model '{name}'",
                where=pwhere,
                hint=f"{_nearest(str(value), choices)}valid choices: {', '.join(choices)}")
    return spec.cls(spec.cls.Params(**kwargs), where=where)


def motion_models() -> list[str]:
    """Names of the registered motion models."""
    return [n for n, s in MODELS.items() if s.kind == "motion"]


def sensor_models() -> list[str]:
    """Names of the registered sensor models."""
    return [n for n, s in MODELS.items() if s.kind == "sensor"]
