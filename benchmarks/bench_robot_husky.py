"""Robot (IMU + wheel odometry + GNSS) on the real Husky log — no truth: residuals and closure.

Runs ``configs/robot.yaml`` on ``../shared/data/husky_mcap`` (mapping
``configs/inputs/husky.yaml``) and prints

* the GNSS residuals (NIS: mean, median, share over the 95 % χ²(2) bound, rejected), with the
  fixes' own covariance as R (and, for comparison, with one constant ``std`` of 1.2 m — the
  fixes' median σ — or 3 m);
* the loop's closure: how far the drive's end is from its start by GNSS (mean of the first and
  last 5 fixes), by the fused track, and by three dead reckonings from the same start — the
  wheel odometry alone (its twist integrated: what the controller reports as its pose), the
  odometry speed with the gyro's yaw rate, and the odometry speed with the IMU's own
  orientation quaternion (its yaw); each dead-reckoned track is rotated about the start by the
  one heading that best fits the GNSS track (the map heading is unknown to it);
* the RMS distance of each track to the GNSS fixes, and the heading difference between the
  fused track and the IMU's orientation (one constant offset removed).

    python benchmarks/bench_robot_husky.py [--set key=value ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "husky_mcap"
MAPPING = REPO / "configs" / "inputs" / "husky.yaml"
#: the IMU's forward axis in its own frame (the mapping's new x = −z)
IMU_FORWARD = np.array([0.0, 0.0, -1.0])


def _dead_reckon(t_ns: np.ndarray, v: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Positions (n, 2) from speed and heading (trapezoid in the increments)."""
    dt = np.diff(t_ns) * 1e-9
    vm = 0.5 * (v[1:] + v[:-1])
    hm = h[:-1] + 0.5 * np.diff(h)
    step = np.column_stack([vm * np.cos(hm) * dt, vm * np.sin(hm) * dt])
    return np.vstack([np.zeros(2), np.cumsum(step, axis=0)])


def _fit_rotation(track: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The track rotated about its start by the angle that best fits ref (least squares)."""
    a, b = track - track[0], ref - ref[0]
    ang = np.arctan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]),
                     np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    c, s = np.cos(ang), np.sin(ang)
    return ref[0] + a @ np.array([[c, s], [-s, c]])


def _at(t_ns: np.ndarray, t_src: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t_ns, t_src, xy[:, j]) for j in (0, 1)])


def _imu_yaw(q: np.ndarray) -> np.ndarray:
    """Heading of the robot's forward axis from the IMU's orientation (w x y z, to world)."""
    from scipy.spatial.transform import Rotation

    f = Rotation.from_quat(q[:, [1, 2, 3, 0]]).apply(IMU_FORWARD)
    return np.unwrap(np.arctan2(f[:, 1], f[:, 0]))


def evaluate(overrides: tuple[str, ...] = ()) -> dict:
    """Run robot.yaml on the Husky log; residuals, closure and comparisons (a dict)."""
    from fusecli.config import load_config
    from fusecli.heading import wrap_angle
    from fusecli.io import read_log
    from fusecli.pipeline import run

    cfg = load_config(REPO / "configs" / "robot.yaml", list(overrides))
    log = read_log([DATA], MAPPING)
    res = run(cfg, log)
    g = res.gnss_enu
    assert g is not None
    tg, pg = g[0], g[1][:, :2]
    start, end = pg[:5].mean(axis=0), pg[-5:].mean(axis=0)
    gnss_closure = end - start
    st = res.sensors["gnss"]
    acc = ~st.rejected
    nis = st.nis[acc]
    out: dict = {"gnss": {"fixes": len(st.nis), "rejected": int(st.rejected.sum()),
                          "nis_mean": float(np.nanmean(nis)),
                          "nis_median": float(np.nanmedian(nis)),
                          "over_chi2_95": float(np.mean(nis > 5.991))},
                 "gnss_closure_m": float(np.linalg.norm(gnss_closure)),
                 "states_end": {k: float(res.column(k)[-1]) for k in ("kv", "kw", "bgz")}}
    tracks = {"fused": _at(tg, res.t_ns, res.position[:, :2])}
    odom = log["odom"]
    to, vx, wz = odom.t_ns, odom.column("vx"), odom.column("wz")
    h0 = float(res.column("h")[0])
    tracks["odometry alone"] = _dead_reckon(to, vx, h0 + np.concatenate(
        [[0.0], np.cumsum(0.5 * (wz[1:] + wz[:-1]) * np.diff(to) * 1e-9)]))
    gyr = log["gyr"]
    hg = np.interp(to, gyr.t_ns, np.concatenate([[0.0], np.cumsum(
        0.5 * (gyr.column("z")[1:] + gyr.column("z")[:-1]) * np.diff(gyr.t_ns) * 1e-9)]))
    tracks["odometry speed + gyro"] = _dead_reckon(to, vx, h0 + hg)
    ori = read_log([DATA])["ori"]  # the device's frame: the mapping does not read it
    yaw = _imu_yaw(ori.values)
    tracks["odometry speed + IMU orientation"] = _dead_reckon(
        to, vx, np.interp(to, ori.t_ns, yaw))
    rows = {}
    for name, tr in tracks.items():
        at = tr if name == "fused" else _fit_rotation(_at(tg, to, tr), pg)
        closure = at[-5:].mean(axis=0) - at[:5].mean(axis=0)
        rows[name] = {"closure_m": float(np.linalg.norm(closure)),
                      "closure_vs_gnss_m": float(np.linalg.norm(closure - gnss_closure)),
                      "rms_to_gnss_m": float(np.sqrt(np.mean(np.sum((at - pg) ** 2, axis=1))))}
    out["tracks"] = rows
    # heading: fused vs the IMU's orientation, one constant offset removed
    hf = np.interp(ori.t_ns, res.t_ns, res.column("h"))
    d = wrap_angle(yaw - hf)
    off = float(np.arctan2(np.mean(np.sin(d)), np.mean(np.cos(d))))
    out["imu_heading_offset_deg"] = float(np.degrees(off))
    out["imu_heading_rms_deg"] = float(np.degrees(np.sqrt(np.mean(wrap_angle(d - off) ** 2))))
    out["distance_m"] = float(np.sum(np.abs(vx[1:]) * np.diff(to) * 1e-9))
    # the same without the fixes' covariance: one constant std for every fix
    from fusecli.log import SensorLog, Stream

    fix = log["gnss"]
    plain = Stream(fix.t_ns, fix.values[:, :3], fix.components[:3], fix.unit, fix.frame)
    out["constant_std"] = {}
    for std in (1.2, 3.0):
        r2 = run(load_config(REPO / "configs" / "robot.yaml",
                             [*overrides, f"sensors.gnss.std={std}"]),
                 SensorLog({**log.streams, "gnss": plain}, list(log.sources)))
        s2 = r2.sensors["gnss"]
        n2 = s2.nis[~s2.rejected]
        est = _at(r2.gnss_enu[0], r2.t_ns, r2.position[:, :2])
        cl = est[-5:].mean(axis=0) - est[:5].mean(axis=0)
        out["constant_std"][std] = {"nis_mean": float(np.nanmean(n2)),
                                    "over_chi2_95": float(np.mean(n2 > 5.991)),
                                    "rejected": int(s2.rejected.sum()),
                                    "closure_vs_gnss_m": float(np.linalg.norm(
                                        cl - gnss_closure))}
    return out


def main() -> None:
    """Print the benchmark."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], help="config override key=value")
    a = ap.parse_args()
    r = evaluate(tuple(a.set))
    g = r["gnss"]
    print(f"distance driven (odometry): {r['distance_m']:.0f} m")
    print(f"GNSS NIS (R from the fixes' covariance): mean {g['nis_mean']:.2f} (χ²(2): 2), "
          f"median {g['nis_median']:.2f} (1.39), over the 95 % bound {100 * g['over_chi2_95']:.1f}"
          f" % (5 %), rejected {g['rejected']} of {g['fixes']}")
    for std, c in r["constant_std"].items():
        print(f"  with one std {std} m for every fix instead: NIS mean {c['nis_mean']:.2f}, over "
              f"the bound {100 * c['over_chi2_95']:.1f} %, rejected {c['rejected']}, closure vs "
              f"GNSS {c['closure_vs_gnss_m']:.1f} m")
    print(f"states at the end: {r['states_end']}")
    print(f"the drive's end is {r['gnss_closure_m']:.1f} m from its start by GNSS")
    print(f"{'track':36s} {'end-start m':>11s} {'vs GNSS m':>10s} {'RMS to GNSS m':>14s}")
    for name, row in r["tracks"].items():
        print(f"{name:36s} {row['closure_m']:11.1f} {row['closure_vs_gnss_m']:10.1f} "
              f"{row['rms_to_gnss_m']:14.1f}")
    print(f"IMU orientation vs fused heading: offset {r['imu_heading_offset_deg']:.1f}°, "
          f"RMS after removing it {r['imu_heading_rms_deg']:.1f}°")


if __name__ == "__main__":
    main()
