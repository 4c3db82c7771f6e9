"""The calibration document (YAML) and applying it to a log.

Parameters use the x-io Fusion form so they carry to firmware:

* inertial (``gyr``, ``acc``): ``calibrated = misalignment @ (sensitivity * (raw − offset))``;
  the gyro offset may vary in time (``bias_track``: knots ``t_s`` on the log's time axis and
  ``offset`` rows, linear in between, held outside);
* magnetometer: ``calibrated = soft_iron @ (raw − hard_iron)``; when a per-axis polynomial
  nonlinearity generalises (block cross-validation), a ``nonlinear`` sub-section holds fuse's
  extended fit (its own hard/soft iron plus k2, k3, scale), which fuse applies in preference —
  firmware without it uses the plain x-io fields;
* wheels: per-wheel ``radius`` (m) beside the ``nominal_radius`` the log's angular speeds were
  computed with; applying scales each wheel's rad/s by radius/nominal so a model with the
  nominal radius sees the calibrated speed.

An ellipsoid fit y_cal = W (y − b) maps to offset = b, sensitivity = diag W and
misalignment = W · diag(1/diag W) (so misalignment has a unit diagonal).

Schema (every section optional; ``not_calibrated`` says what is missing and why)::

    fuse_calibration: 1
    sources: [log paths]
    gyr:  {offset, offset_std, sensitivity, misalignment, noise_std, bias_track?, allan?}
    acc:  {offset, offset_std, sensitivity, misalignment, noise_std?, quality}
    mag:  {hard_iron, hard_iron_std, soft_iron, field_magnitude, quality,
           nonlinear?: {hard_iron, soft_iron, k2, k3, scale, spread_after, note}}
    wheels: {nominal_radius, radius: {name: m}, radius_std: {name: m}, ratio, quality}
    standstill: {intervals_s, noise_source, params}
    not_calibrated: {what: why}
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from fusecli.errors import ConfigError
from fusecli.log import SensorLog, Stream

VERSION = 1


@dataclass
class InertialCalibration:
    """misalignment @ (sensitivity * (raw − offset)), with an optional time-varying offset."""

    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sensitivity: np.ndarray = field(default_factory=lambda: np.ones(3))
    misalignment: np.ndarray = field(default_factory=lambda: np.eye(3))
    offset_std: np.ndarray | None = None
    noise_std: np.ndarray | None = None
    bias_track_t_s: np.ndarray | None = None
    bias_track: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def offset_at(self, t_ns: np.ndarray) -> np.ndarray:
        """Offset per stamp (N, 3): the bias track if present, else the constant offset."""
        if self.bias_track is None or self.bias_track_t_s is None:
            return np.broadcast_to(self.offset, (len(t_ns), 3))
        t = np.asarray(t_ns, dtype=np.float64) * 1e-9
        return np.stack(
            [np.interp(t, self.bias_track_t_s, self.bias_track[:, j]) for j in range(3)], 1
        )

    def apply(self, t_ns: np.ndarray, raw: np.ndarray) -> np.ndarray:
        """Calibrated samples (N, 3)."""
        return (self.sensitivity * (raw - self.offset_at(t_ns))) @ self.misalignment.T


@dataclass
class MagNonlinear:
    """fuse's extended magnetometer model: soft_iron @ n(raw − hard_iron), with the per-axis
    polynomial n(d) = d + scale·(k2 ⊙ (d/scale)² + k3 ⊙ (d/scale)³), fitted jointly."""

    hard_iron: np.ndarray
    soft_iron: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    scale: float
    spread_after: float | None = None
    note: str = ""

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """Calibrated samples (N, 3)."""
        from fusecli.calibration.ellipsoid import apply_nonlinearity

        d = apply_nonlinearity(raw - self.hard_iron, self.k2, self.k3, self.scale)
        return d @ self.soft_iron.T


@dataclass
class MagCalibration:
    """soft_iron @ (raw − hard_iron) (x-io form); fuse applies ``nonlinear`` when present."""

    hard_iron: np.ndarray
    soft_iron: np.ndarray
    field_magnitude: float
    hard_iron_std: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    nonlinear: MagNonlinear | None = None

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """Calibrated samples (N, 3)."""
        if self.nonlinear is not None:
            return self.nonlinear.apply(raw)
        return (raw - self.hard_iron) @ self.soft_iron.T


@dataclass
class WheelCalibration:
    """Per-wheel radii against the nominal radius used for the log's angular speeds."""

    nominal_radius: float
    radius: dict[str, float]
    radius_std: dict[str, float] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Calibration:
    """Everything ``fuse calibrate`` found, and what it could not calibrate."""

    gyr: InertialCalibration | None = None
    acc: InertialCalibration | None = None
    mag: MagCalibration | None = None
    wheels: WheelCalibration | None = None
    standstill: dict[str, Any] | None = None
    not_calibrated: dict[str, str] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)


def from_ellipsoid(offset: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split y_cal = W (y − b) into the x-io (offset, sensitivity, misalignment) form."""
    s = np.diag(W).copy()
    return np.asarray(offset, float), s, W / s[None, :]


def _py(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return _py(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {str(k): _py(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_py(v) for v in x]
    if isinstance(x, float):
        return float(f"{x:.10g}")
    return x


def to_dict(c: Calibration) -> dict[str, Any]:
    """The YAML document as plain Python."""
    d: dict[str, Any] = {"fuse_calibration": VERSION, "sources": list(c.sources)}
    for name in ("gyr", "acc"):
        ic: InertialCalibration | None = getattr(c, name)
        if ic is None:
            continue
        s: dict[str, Any] = {
            "offset": ic.offset,
            "sensitivity": ic.sensitivity,
            "misalignment": ic.misalignment,
        }
        if ic.offset_std is not None:
            s["offset_std"] = ic.offset_std
        if ic.noise_std is not None:
            s["noise_std"] = ic.noise_std
        if ic.bias_track is not None:
            s["bias_track"] = {"t_s": ic.bias_track_t_s, "offset": ic.bias_track}
        s.update(ic.extra)
        d[name] = s
    if c.mag is not None:
        d["mag"] = {
            "hard_iron": c.mag.hard_iron,
            "soft_iron": c.mag.soft_iron,
            "field_magnitude": c.mag.field_magnitude,
            **({"hard_iron_std": c.mag.hard_iron_std} if c.mag.hard_iron_std is not None else {}),
            **c.mag.extra,
        }
        nl = c.mag.nonlinear
        if nl is not None:
            d["mag"]["nonlinear"] = {
                "hard_iron": nl.hard_iron, "soft_iron": nl.soft_iron, "k2": nl.k2, "k3": nl.k3,
                "scale": nl.scale, "spread_after": nl.spread_after, "note": nl.note,
            }
    if c.wheels is not None:
        d["wheels"] = {
            "nominal_radius": c.wheels.nominal_radius,
            "radius": c.wheels.radius,
            "radius_std": c.wheels.radius_std,
            **c.wheels.extra,
        }
    if c.standstill is not None:
        d["standstill"] = c.standstill
    d["not_calibrated"] = dict(c.not_calibrated)
    return _py(d)


def dump_calibration(c: Calibration) -> str:
    """The calibration document as YAML text."""
    return yaml.safe_dump(to_dict(c), sort_keys=False, default_flow_style=None, width=100,
                          allow_unicode=True)


def _loc(d: Any, key: str, fallback: str) -> str:
    """``file:line key.path`` of a key of a YAML mapping read with line numbers, else fallback."""
    from fusecli.yamlio import YDict, where

    if isinstance(d, YDict) and key in d.key_lines:
        return where(d, key)
    return fallback


#: largest condition number of a misalignment / soft-iron matrix (beyond it, it is singular)
MAX_CONDITION = 1e8


#: largest magnitude of a calibration number (offsets, scales, radii): beyond any sensor
#: (an offset of 1e300 made the filter non-finite: exit 3 instead of naming the key)
MAX_VALUE = 1e6


def _vec(d: dict, key: str, where: str, shape: tuple[int, ...], default: Any = None, *,
         positive: bool = False, nonnegative: bool = False, invertible: bool = False,
         bounded: bool = True) -> Any:
    if key in d:
        where = _loc(d, key, where)
    if key not in d:
        if default is not None:
            return np.asarray(default, dtype=np.float64)
        raise ConfigError(f"missing key {key!r}", where=where, hint="see `fuse calibrate --help`")
    try:
        a = np.asarray(d[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{key!r} must be numbers, got {d[key]!r}", where=where) from None
    if shape and a.shape != shape:
        raise ConfigError(f"{key!r} must have shape {shape}, got {a.shape}", where=where)
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{key!r} holds non-finite values", where=where,
                          hint="every entry must be a finite number")
    if bounded and a.size and float(np.abs(a).max()) > MAX_VALUE:
        raise ConfigError(f"{key!r} holds {float(np.abs(a).max()):.3g}, beyond any sensor "
                          f"(at most {MAX_VALUE:g})", where=where,
                          hint="check the unit and the exponent; re-run `fuse calibrate`")
    if positive and not np.all(a > 0):
        raise ConfigError(f"{key!r} must be > 0, got {np.array2string(a, precision=6)}",
                          where=where, hint="a sensitivity or length of 0 or below is "
                                            "not physical; re-run `fuse calibrate`")
    if nonnegative and not np.all(a >= 0):
        raise ConfigError(f"{key!r} must be >= 0, got {np.array2string(a, precision=6)}",
                          where=where)
    if invertible:
        cond = float(np.linalg.cond(a))
        if not (np.isfinite(cond) and cond < MAX_CONDITION):
            raise ConfigError(f"{key!r} is singular (condition number {cond:.3g}), not an "
                              "invertible 3x3 matrix", where=where,
                              hint="use the identity for none; re-run `fuse calibrate`")
    return a


def _section(doc: dict, name: str, src: str) -> dict | None:
    s = doc.get(name)
    if s is None:
        return None
    if not isinstance(s, dict):
        raise ConfigError(f"{name!r} must be a mapping", where=f"{src}: {name}")
    return s


#: the top-level keys of a calibration document (sections keep extra entries: quality, notes)
_TOP_KEYS = {"fuse_calibration", "sources", "gyr", "acc", "mag", "wheels", "standstill",
             "not_calibrated"}


def from_dict(doc: Any, src: str = "<calibration>") -> Calibration:
    """Validate a parsed calibration document; errors name the file and the key."""
    if not isinstance(doc, dict) or "fuse_calibration" not in doc:
        raise ConfigError(
            "not a fuse calibration file (no 'fuse_calibration' key)",
            where=src,
            hint="write one with `fuse calibrate LOG -o calib.yaml`",
        )
    version = doc["fuse_calibration"]
    if isinstance(version, str) and version.strip() == str(VERSION):
        raise ConfigError(f"fuse_calibration must be the number {VERSION}, not the string "
                          f"{version!r}", where=_loc(doc, "fuse_calibration", src),
                          hint=f"write fuse_calibration: {VERSION} without quotes")
    if isinstance(version, bool) or version != VERSION:
        raise ConfigError(f"unknown calibration format version {version!r} (this fuse reads "
                          f"version {VERSION})", where=_loc(doc, "fuse_calibration", src),
                          hint=f"set fuse_calibration: {VERSION}, or re-write it with "
                               "`fuse calibrate LOG -o calib.yaml`")
    from fusecli.yamlio import YDict, check_keys

    if isinstance(doc, YDict):
        check_keys(doc, _TOP_KEYS, "the calibration file")
    c = Calibration(sources=list(doc.get("sources") or []))
    for name in ("gyr", "acc"):
        s = _section(doc, name, src)
        if s is None:
            continue
        w = f"{src}: {name}"
        ic = InertialCalibration(
            offset=_vec(s, "offset", f"{w}.offset", (3,), np.zeros(3)),
            sensitivity=_vec(s, "sensitivity", f"{w}.sensitivity", (3,), np.ones(3),
                             positive=True),
            misalignment=_vec(s, "misalignment", f"{w}.misalignment", (3, 3), np.eye(3),
                              invertible=True),
        )
        if "offset_std" in s:
            ic.offset_std = _vec(s, "offset_std", f"{w}.offset_std", (3,), nonnegative=True)
        if "noise_std" in s:
            ic.noise_std = _vec(s, "noise_std", f"{w}.noise_std", (3,), nonnegative=True)
        if "bias_track" in s:
            bt = s["bias_track"]
            if not isinstance(bt, dict):
                raise ConfigError("'bias_track' must be a mapping", where=f"{w}.bias_track")
            ic.bias_track_t_s = _vec(bt, "t_s", f"{w}.bias_track.t_s", (), bounded=False)
            ic.bias_track = _vec(bt, "offset", f"{w}.bias_track.offset", ()).reshape(-1, 3)
            if len(ic.bias_track) != len(np.atleast_1d(ic.bias_track_t_s)):
                raise ConfigError(
                    "bias_track t_s and offset lengths differ", where=f"{w}.bias_track"
                )
            ic.bias_track_t_s = np.atleast_1d(ic.bias_track_t_s)
            if np.any(np.diff(ic.bias_track_t_s) <= 0):
                raise ConfigError("bias_track t_s must increase (one offset per time, in "
                                  "order)", where=_loc(bt, "t_s", f"{w}.bias_track.t_s"),
                                  hint="sort the entries by time; re-run `fuse calibrate`")
        setattr(c, name, ic)
    s = _section(doc, "mag", src)
    if s is not None:
        w = f"{src}: mag"
        c.mag = MagCalibration(
            hard_iron=_vec(s, "hard_iron", f"{w}.hard_iron", (3,)),
            soft_iron=_vec(s, "soft_iron", f"{w}.soft_iron", (3, 3), np.eye(3), invertible=True),
            field_magnitude=float(_vec(s, "field_magnitude", f"{w}.field_magnitude", (), 0.0,
                                       nonnegative=True)),
        )
        nl = s.get("nonlinear")
        if nl is not None:
            if not isinstance(nl, dict):
                raise ConfigError("'nonlinear' must be a mapping", where=f"{w}.nonlinear")
            wn = f"{w}.nonlinear"
            c.mag.nonlinear = MagNonlinear(
                hard_iron=_vec(nl, "hard_iron", f"{wn}.hard_iron", (3,)),
                soft_iron=_vec(nl, "soft_iron", f"{wn}.soft_iron", (3, 3), invertible=True),
                k2=_vec(nl, "k2", f"{wn}.k2", (3,)),
                k3=_vec(nl, "k3", f"{wn}.k3", (3,)),
                scale=float(_vec(nl, "scale", f"{wn}.scale", ())),
                spread_after=nl.get("spread_after"),
                note=str(nl.get("note", "")),
            )
    s = _section(doc, "wheels", src)
    if s is not None:
        w = f"{src}: wheels"
        radius = s.get("radius")
        if not isinstance(radius, dict) or not radius:
            raise ConfigError("'radius' must map wheel names to metres", where=f"{w}.radius")
        try:
            rad = {str(k): float(v) for k, v in radius.items()}
        except (TypeError, ValueError):
            raise ConfigError("wheel radii must be numbers", where=f"{w}.radius") from None
        for k, r in rad.items():
            if not (np.isfinite(r) and r > 0):
                raise ConfigError(f"wheel radius {k!r} must be a finite number > 0 [m], not {r}",
                                  where=_loc(radius, k, f"{w}.radius.{k}"))
        c.wheels = WheelCalibration(
            nominal_radius=float(_vec(s, "nominal_radius", f"{w}.nominal_radius", (),
                                      positive=True)),
            radius=rad,
        )
    c.standstill = doc.get("standstill")
    nc = doc.get("not_calibrated") or {}
    c.not_calibrated = {str(k): str(v) for k, v in nc.items()} if isinstance(nc, dict) else {}
    return c


def load_calibration(source: str | Path | TextIO) -> Calibration:
    """Read a calibration YAML from a path, ``-`` (stdin) or an open text stream."""
    import sys

    from fusecli.yamlio import MAX_BYTES, load_yaml, load_yaml_text

    if isinstance(source, io.TextIOBase) or hasattr(source, "read"):
        src = getattr(source, "name", "<stream>")
        try:
            text = source.read(MAX_BYTES + 1)  # type: ignore[union-attr]
        except UnicodeDecodeError:
            raise ConfigError("is not UTF-8 text (binary data?), not a calibration YAML",
                              where=str(src)) from None
        doc = load_yaml_text(text, str(src))
    elif str(source) == "-":
        try:
            text = sys.stdin.read(MAX_BYTES + 1)
        except UnicodeDecodeError:
            raise ConfigError("is not UTF-8 text (binary data?), not a calibration YAML",
                              where="<stdin>") from None
        src = "<stdin>"
        doc = load_yaml_text(text, src)
    else:
        p = Path(source)
        if p.is_dir():
            raise ConfigError("is a folder, not a calibration file", where=str(p),
                              hint="pass the calib.yaml written by `fuse calibrate`")
        if not p.is_file():
            raise ConfigError("calibration file not found", where=str(p))
        src = str(p)
        doc = load_yaml(p)
    return from_dict(doc, src)


def apply_calibration(log: SensorLog, calib: Calibration) -> SensorLog:
    """A new log with gyr/acc/mag/wheels calibrated; other streams are shared unchanged."""
    out = SensorLog(dict(log.streams), list(log.sources), list(log.warnings), dict(log.meta))
    notes: list[str] = []
    for name in ("gyr", "acc"):
        ic: InertialCalibration | None = getattr(calib, name)
        if ic is not None and name in log:
            s = log[name]
            out.streams[name] = Stream(
                s.t_ns, ic.apply(s.t_ns, s.values), s.components, s.unit, s.frame
            )
            notes.append(name)
    if calib.mag is not None and "mag" in log:
        s = log["mag"]
        out.streams["mag"] = Stream(
            s.t_ns, calib.mag.apply(s.values), s.components, s.unit, s.frame
        )
        notes.append("mag")
    if calib.wheels is not None and "wheels" in log:
        s = log["wheels"]
        k = np.array(
            [
                calib.wheels.radius.get(c, calib.wheels.nominal_radius)
                / calib.wheels.nominal_radius
                for c in s.components
            ]
        )
        out.streams["wheels"] = Stream(s.t_ns, s.values * k, s.components, s.unit, s.frame)
        notes.append("wheels")
    out.meta["calibrated"] = notes
    return out
