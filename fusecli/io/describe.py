"""What makes a run's outputs explain themselves: the report.json entries about the run.

* ``columns`` — unit, frame and meaning of every trajectory.csv column (the CSV stays plain:
  one header line, no comments);
* ``fuse`` — fuse's version; ``config_resolved`` — the configuration as run (defaults merged,
  ``--set`` applied); ``overrides`` — the keys ``--set`` changed and their values;
* per sensor, the gate both as the configured probability (the χ² quantile accepted,
  ``gate_probability``, and ``1 −`` it, ``gate_false_alarm``) and as the χ² threshold on the
  NIS (``gate_chi2``; ``gate`` keeps that number for older readers);
* ``local_frame`` — the world axes (ENU or NED) and the geodetic origin (lat/lon/alt) of the
  local frame, when the run has one (a GNSS stream in latitude/longitude).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fusecli.results import RunResult

#: units of the attitude engine's states (fusecli.engines.attitude.STATE_NAMES)
_ATTITUDE_UNITS = {"qw": "1", "qx": "1", "qy": "1", "qz": "1",
                   "bgx": "rad/s", "bgy": "rad/s", "bgz": "rad/s"}


def _unit_by_name(name: str) -> str:
    """A unit guessed from a state's name (for models that do not list their units)."""
    n = name.lower()
    if n in ("qw", "qx", "qy", "qz") or n.startswith(("k", "scale")):
        return "1"
    if n in ("x", "y", "z") or (n.startswith("p") and n[1:] in ("x", "y", "z")):
        return "m"
    if n == "v" or (n.startswith("v") and n[1:] in ("x", "y", "z")):
        return "m/s"
    if n.startswith("a") and n[1:] in ("x", "y", "z"):
        return "m/s^2"
    if n in ("h", "psi", "phi", "theta", "yaw", "heading"):
        return "rad"
    if n.startswith(("omega", "bg", "bgyro")):
        return "rad/s"
    if n.startswith(("bacc", "ba")):
        return "m/s^2"
    if n.startswith("bmag"):
        return "uT"
    return ""


def state_units(result: RunResult, model: str, params: Mapping[str, Any] | None) -> list[str]:
    """The unit of each state of the result (the model's own list where it has one)."""
    names = list(result.state_names)
    if model == "attitude":
        return [_ATTITUDE_UNITS.get(n, _unit_by_name(n)) for n in names]
    from fusecli.errors import FuseError
    from fusecli.models.registry import MODELS, create_model

    if model in MODELS:
        try:  # the run built it already: this cannot fail on a config that ran
            m = create_model(model, dict(params or {}), where="model")
        except FuseError:
            m = None
        units = list(getattr(m, "state_units", ()) or ())
        if list(getattr(m, "state_names", ())) == names and len(units) == len(names):
            return units
    return [_unit_by_name(n) for n in names]


def _frame_of(name: str, world: str, euler: bool = True) -> str:
    n = name.lower()
    if n == "theta" and not euler:  # planar_ins: the IMU's pitch, not turned by NED
        return "pitch about the body's y (left) axis, positive nose down (sensor axes)"
    if n in ("qw", "qx", "qy", "qz"):
        return f"body-to-world quaternion (Hamilton, w x y z), world {world}"
    if n in ("x", "y", "z") or (len(n) == 2 and n[0] in "pva" and n[1] in "xyz"):
        return f"world {world}"
    if n in ("h", "psi", "yaw", "heading"):
        if world == "NED":  # fusecli.pipeline.to_ned: ψ = π/2 − h
            return "heading about the world's down axis, clockwise from x (north), NED"
        return "heading about the world's up axis, counter-clockwise from x (east), ENU"
    if n in ("phi", "theta"):
        return f"Euler angle (R = R_z(psi) R_y(theta) R_x(phi)), world {world}"
    if n in ("omega", "curv"):  # planar yaw rate / curvature: the sign follows the heading's
        return ("about the world's down axis, NED" if world == "NED"
                else "about the world's up axis, ENU")
    if n.startswith(("omega", "b")) and n[-1:] in "xyz":
        return "body (sensor axes)"
    if n == "v":
        return "speed along the body's forward axis"
    return ""


def column_descriptions(result: RunResult, *, model: str,
                        params: Mapping[str, Any] | None = None,
                        world: str = "ENU") -> dict[str, dict[str, str]]:
    """``{column: {unit, frame, description}}`` of every trajectory.csv column, in order."""
    from fusecli.io.trajectory import time_columns

    cols: dict[str, dict[str, str]] = {}
    tcols = time_columns(result)
    cols["t"] = {"unit": "s", "frame": "time",
                 "description": "stamp in seconds on the log's own time axis"
                 + (" (epoch seconds; t_ns is exact)" if "t_ns" in tcols else "")}
    if "t_ns" in tcols:
        cols["t_ns"] = {"unit": "ns", "frame": "time",
                        "description": "the exact stamp, integer nanoseconds (the log's epoch)"}
    units = state_units(result, model, params)
    euler = {"phi", "theta", "psi"} <= set(result.state_names)
    for name, unit in zip(result.state_names, units, strict=True):
        cols[name] = {"unit": unit, "frame": _frame_of(name, world, euler),
                      "description": "estimated state"
                      + (" (smoothed)" if result.filtered_x is not None else "")}
    for name, unit in zip(result.state_names, units, strict=True):
        cols[f"std_{name}"] = {"unit": unit, "frame": _frame_of(name, world, euler),
                               "description": f"standard deviation of {name}"
                               + (" (first order)" if name in _ATTITUDE_UNITS
                                  and name.startswith("q") else "")}
    for name in result.extra:
        if name in ("std_tilt_x", "std_tilt_y", "std_heading"):
            axis = {"std_tilt_x": "x", "std_tilt_y": "y",
                    "std_heading": "z (down)" if world == "NED" else "z (up)"}[name]
            cols[name] = {"unit": "rad", "frame": f"world {world}",
                          "description": f"standard deviation of the attitude error about the "
                                         f"world {axis} axis (q_true = Exp(δθ) ⊗ q)"}
        else:
            cols[name] = {"unit": _unit_by_name(name.removeprefix("std_")), "frame": "",
                          "description": "additional output"}
    return cols


def overrides_of(tree: Any) -> dict[str, Any]:
    """The keys a ``--set`` changed (outermost only) and their resolved values."""
    from fusecli.yamlio import OVERRIDDEN

    out: dict[str, Any] = {}

    def walk(node: Any, path: str) -> None:
        if not isinstance(node, dict):
            return
        lines = getattr(node, "key_lines", {})
        for k, v in node.items():
            p = f"{path}.{k}" if path else str(k)
            made_for_a_path = getattr(v, "source", None) == "--set"  # --set a.b=1 made 'a'
            if lines.get(k) == OVERRIDDEN and not made_for_a_path:
                out[p] = plain(v)
            else:
                walk(v, p)

    walk(tree, "")
    return out


def plain(node: Any) -> Any:
    """A YAML tree as JSON-able values (non-finite numbers as YAML's ``.inf``/``.nan``)."""
    if isinstance(node, dict):
        return {str(k): plain(v) for k, v in node.items()}
    if isinstance(node, list | tuple):
        return [plain(v) for v in node]
    if isinstance(node, float) and not math.isfinite(node):
        return ".nan" if math.isnan(node) else (".inf" if node > 0 else "-.inf")
    if isinstance(node, np.generic):
        return plain(node.item())
    return node


def gate_entry(gate: float, dof: int) -> dict[str, Any]:
    """The gate as probability (χ² quantile accepted), false-alarm rate and χ² threshold."""
    if not np.isfinite(gate) or gate <= 0 or dof < 1:
        return {"gate_probability": None, "gate_false_alarm": None, "gate_chi2": None}
    from scipy.special import gammainc, gammaincc  # χ² cdf/sf (scipy.stats costs 1 s import)

    return {"gate_probability": float(gammainc(0.5 * dof, 0.5 * gate)),
            "gate_false_alarm": float(gammaincc(0.5 * dof, 0.5 * gate)),
            "gate_chi2": float(gate)}


def local_frame(report: Mapping[str, Any], world: str) -> dict[str, Any]:
    """The world axes and, when known, the geodetic origin of the local frame."""
    ref = report.get("enu_reference")
    if isinstance(ref, Mapping) and {"lat_deg", "lon_deg"} <= set(ref):
        origin = {"lat_deg": ref["lat_deg"], "lon_deg": ref["lon_deg"],
                  "alt_m": ref.get("alt_m", 0.0)}
        note = ("positions are metres in the tangent plane at this point (WGS-84, "
                "ellipsoidal height)")
    else:
        origin = None
        note = ("not geo-referenced (no latitude/longitude in the log): positions, if any, "
                "are metres from the filter's initial position")
    return {"axes": world, "origin": origin, "note": note,
            "gravity": "(0, 0, -9.81) m/s^2 in ENU" if world == "ENU" else
                       "(0, 0, +9.81) m/s^2 in NED"}


def run_description(result: RunResult, cfg: Any) -> dict[str, Any]:
    """The report.json entries that say which fuse ran which configuration (see module doc)."""
    from fusecli import __version__

    world = getattr(cfg.output, "frame", "ENU")
    doc: dict[str, Any] = {
        "fuse": {"version": __version__},
        "config_resolved": plain(getattr(cfg, "tree", {})),
        "overrides": overrides_of(getattr(cfg, "tree", {})),
        "local_frame": local_frame(result.report, world),
    }
    return doc


def sensor_summaries(result: RunResult) -> dict[str, dict[str, Any]]:
    """``SensorStats.summary()`` of each sensor with the gate as probability and χ² value."""
    return {k: {**v.summary(), **gate_entry(float(v.gate), int(v.dof))}
            for k, v in result.sensors.items()}
