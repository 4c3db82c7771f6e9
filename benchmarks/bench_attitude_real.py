"""Attitude accuracy on real recordings with optical truth: fuse vs VQF on RepoIMU.

Run: ``python benchmarks/bench_attitude_real.py [--files 02a_1 02b_2 …] [--set key=value …]``.

For each ``../shared/data/repoimu/pendulum_*.csv`` (three-segment pendulum, Vicon truth) it runs,
side by side in this process:

* fuse ``configs/ahrs.yaml`` (9-D) and ``configs/imu.yaml`` (6-D) through the library call that
  ``fuse run`` makes, the RTS-smoothed and the online (filtered) estimate of one run each, with
  ``model.params.gyro_point_samples=true``: the data set's README says its rows are point
  samples and its truth is aligned so (``--held-gyro`` runs the default, held convention);
* VQF online (``VQF.updateBatch``) and offline (``offlineVQF``), 9-D and 6-D, with the protocol of
  the data set's ``baseline.py``: the IMU rows linearly interpolated onto a 1 kHz grid;
* gyro-only strapdown integration from the true initial attitude (the floor every estimator must
  beat).

Metric (issue 10): e = q_est ⊗ q_ref⁻¹ (world frame); total = 2·acos|e_w|, inclination =
2·acos√(e_w² + e_z²); the estimate at each truth stamp is the first output row at or after it;
one constant heading offset per file (circular mean of the yaw of e) is removed first — the truth's
heading is arbitrary per file — then the RMS in degrees over all scored samples.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "repoimu"
FILES = ("02a_1", "02a_2", "02a_3", "02b_1", "02b_2", "02b_3")


CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def errors(q_est: np.ndarray, q_ref: np.ndarray) -> tuple[float, float]:
    """(total, inclination) RMS in degrees after removing one constant heading offset (the
    circular mean of the error's yaw, as the data set's baseline.py does)."""
    from fusecli.evaluate import attitude_errors
    from fusecli.simulate.imu_realistic import heading_offset, remove_heading

    q_est = q_est / np.linalg.norm(q_est, axis=1, keepdims=True)
    total, _, incl = attitude_errors(remove_heading(q_est, heading_offset(q_est, q_ref)), q_ref)
    return (float(np.degrees(np.sqrt(np.mean(total**2)))),
            float(np.degrees(np.sqrt(np.mean(incl**2)))))


def at_stamps(t_out_ns: np.ndarray, q: np.ndarray, t_ref_ns: np.ndarray) -> np.ndarray:
    """The estimate at each reference stamp: the first output row at or after it."""
    k = np.searchsorted(t_out_ns, t_ref_ns, side="left")
    return q[np.minimum(k, t_out_ns.size - 1)]


def load(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """IMU table (N, 10: t, acc, gyr, mag) and truth (t_ns, q) of one recording."""
    imu = np.genfromtxt(DATA / f"pendulum_{name}.csv", delimiter=",", names=True)
    tru = np.genfromtxt(DATA / f"pendulum_{name}.truth.csv", delimiter=",", names=True)
    cols = ["t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z", "mag_x", "mag_y", "mag_z"]
    tab = np.stack([imu[c] for c in cols], axis=1)
    t_ref = np.round(tru["t"] * 1e9).astype(np.int64)
    q_ref = np.stack([tru[c] for c in ("qw", "qx", "qy", "qz")], axis=1)
    return tab, t_ref, q_ref, np.round(imu["t"] * 1e9).astype(np.int64)


def fuse_runs(path: Path, overrides: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """fuse 9-D and 6-D, smoothed and online: {label: (t_ns, q)}."""
    from fusecli.config import load_config
    from fusecli.pipeline import run

    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for dim, cfg_name in (("9D", "ahrs.yaml"), ("6D", "imu.yaml")):
        cfg = load_config(ROOT / "configs" / cfg_name, overrides)
        res = run(cfg, [str(path)])
        q_s = res.quaternion
        assert q_s is not None and res.filtered_x is not None
        out[f"fuse RTS {dim}"] = (res.t_ns, q_s)
        out[f"fuse online {dim}"] = (res.t_ns, res.filtered_x[:, :4])
    return out


def vqf_runs(tab: np.ndarray, t_imu_ns: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """VQF online/offline 9-D/6-D on the 1 kHz grid of the data set's baseline protocol."""
    import vqf

    t = tab[:, 0]
    last = np.concatenate([np.diff(t) > 0, [True]])
    k = np.round((t - t[0]) * 1000.0).astype(np.int64)
    tg = t[0] + np.arange(k[-1] + 1) / 1000.0
    x = np.stack([np.interp(tg, t[last], tab[last, j]) for j in range(1, 10)], axis=1)
    acc, gyr, mag = (np.ascontiguousarray(x[:, j:j + 3]) for j in (0, 3, 6))
    t_grid = t_imu_ns[0] + np.arange(k[-1] + 1, dtype=np.int64) * 1_000_000
    on9 = vqf.VQF(1e-3).updateBatch(gyr, acc, mag)
    on6 = vqf.VQF(1e-3).updateBatch(gyr, acc)
    off = vqf.offlineVQF(gyr, acc, mag, 1e-3)
    return {"VQF online 9D": (t_grid, on9["quat9D"]), "VQF online 6D": (t_grid, on6["quat6D"]),
            "VQF offline 9D": (t_grid, off["quat9D"]), "VQF offline 6D": (t_grid, off["quat6D"])}


def gyro_only(tab: np.ndarray, t_imu_ns: np.ndarray, t_ref: np.ndarray,
              q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Strapdown integration of the gyro (each sample held over the interval before it) from
    the true attitude at the first truth stamp."""
    from scipy.spatial.transform import Rotation

    k0 = int(np.searchsorted(t_imu_ns, t_ref[0]))
    t = t_imu_ns[k0:]
    w = tab[k0:, 4:7]
    dt = np.diff(t) * 1e-9
    steps = Rotation.from_rotvec(w[1:] * dt[:, None])
    q = np.empty((t.size, 4))
    r = Rotation.from_quat(q_ref[0, [1, 2, 3, 0]])
    q[0] = r.as_quat()[[3, 0, 1, 2]]
    for i, s in enumerate(steps):
        r = r * s
        q[i + 1] = r.as_quat()[[3, 0, 1, 2]]
    return t, q


def tilt_nees(tab: np.ndarray, t_imu: np.ndarray, t_ref: np.ndarray, q_ref: np.ndarray,
              point: bool) -> float:
    """Mean NEES (2 dof, expected 2) of the online tilt error against the filter's tilt
    covariance, after removing the heading offset (the truth's heading is arbitrary)."""
    from fusecli.evaluate import quat_multiply
    from fusecli.filters.attitude import AttitudeParams, run_attitude
    from fusecli.simulate.imu_realistic import heading_offset, remove_heading

    keep = np.concatenate([np.diff(t_imu) > 0, [True]])
    t, x = t_imu[keep], tab[keep]
    r = run_attitude(t, x[:, 4:7], t, x[:, 1:4], t, x[:, 7:10], full_cov=True,
                     params=AttitudeParams(gyro_point_samples=point))
    assert r.P is not None
    k = np.minimum(np.searchsorted(t, t_ref), t.size - 1)
    qe = r.q[k] / np.linalg.norm(r.q[k], axis=1, keepdims=True)
    psi = heading_offset(qe, q_ref)
    d = quat_multiply(q_ref, remove_heading(qe, psi) * CONJ)  # truth ⊗ est⁻¹ = Exp(δθ)
    d *= np.sign(d[:, :1])
    err = 2.0 * d[:, 1:3]
    c, s_ = np.cos(-psi), np.sin(-psi)
    Rz = np.array([[c, -s_], [s_, c]])
    P = np.einsum("ij,kjl,ml->kim", Rz, r.P[k][:, :2, :2], Rz)
    return float(np.mean(np.einsum("ki,kij,kj->k", err, np.linalg.inv(P), err)))


LABELS = ("fuse RTS 9D", "fuse online 9D", "VQF offline 9D", "VQF online 9D",
          "fuse RTS 6D", "fuse online 6D", "VQF offline 6D", "VQF online 6D", "gyro only")


def main() -> int:
    """Print the per-recording table and the means."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", nargs="*", default=list(FILES))
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    help="config override for both fuse configs, e.g. model.params.acc_noise=1")
    ap.add_argument("--no-vqf", action="store_true", help="fuse only (faster tuning loops)")
    ap.add_argument("--held-gyro", action="store_true",
                    help="fuse's default gyro convention instead of the data set's point samples")
    args = ap.parse_args()
    if not args.held_gyro:
        args.overrides.insert(0, "model.params.gyro_point_samples=true")
    if not DATA.is_dir():
        print(f"no RepoIMU data at {DATA}", file=sys.stderr)
        return 2
    rows: dict[str, dict[str, tuple[float, float]]] = {}
    nees: dict[str, float] = {}
    t_fuse = t_vqf = 0.0
    for name in args.files:
        tab, t_ref, q_ref, t_imu = load(name)
        t0 = time.perf_counter()
        est = fuse_runs(DATA / f"pendulum_{name}.csv", args.overrides)
        t1 = time.perf_counter()
        if not args.no_vqf:
            est.update(vqf_runs(tab, t_imu))
        t_fuse += t1 - t0
        t_vqf += time.perf_counter() - t1
        est["gyro only"] = gyro_only(tab, t_imu, t_ref, q_ref)
        rows[name] = {lab: errors(at_stamps(t, q, t_ref), q_ref) for lab, (t, q) in est.items()}
        nees[name] = tilt_nees(tab, t_imu, t_ref, q_ref, not args.held_gyro)
    labels = [lab for lab in LABELS if lab in next(iter(rows.values()))]
    print("RMS error [deg], total / inclination, one heading offset removed per recording; "
          f"fuse overrides: {' '.join(args.overrides) or 'none'}")
    print("| recording | " + " | ".join(labels) + " |")
    print("|---" * (len(labels) + 1) + "|")
    for name, r in rows.items():
        print(f"| {name} | " + " | ".join(f"{r[lab][0]:.2f} / {r[lab][1]:.2f}" for lab in labels)
              + " |")
    mean = {lab: np.mean([r[lab] for r in rows.values()], axis=0) for lab in labels}
    print("| **mean** | " + " | ".join(f"**{mean[lab][0]:.2f} / {mean[lab][1]:.2f}**"
                                      for lab in labels) + " |")
    print(f"(fuse: {t_fuse:.1f} s for {2 * len(rows)} runs incl. reading; VQF {t_vqf:.1f} s)")
    print("fuse online 9-D tilt NEES, mean (2 dof: 2; the truth's own 0.2–0.4° error inflates "
          "it where σ is small): " + ", ".join(f"{n} {v:.2f}" for n, v in nees.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
