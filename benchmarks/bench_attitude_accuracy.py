"""Attitude accuracy of fuse vs VQF, imufusion and Madgwick on simulations, and fuse vs VQF on
the real x-io log.

Run: ``python benchmarks/bench_attitude_accuracy.py [--seeds 8] [--seconds 120]``.
Error quaternion e = q_est ⊗ q_ref⁻¹ (world frame): total 2·acos|w|, heading 2·atan|z/w|,
inclination 2·acos√(w² + z²); RMS in degrees after a 3 s start-up, averaged over seeds.
Half the simulations carry a 20 µT magnetic disturbance for 15 s. The x-io log has no truth:
the table there is the RMS difference between fuse and VQF.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fusecli.filters.attitude import AttitudeParams, run_attitude
from fusecli.simulate.imu import quat_error_angles, simulate_imu
from fusecli.simulate.imu_realistic import (
    TRIAL_KINDS,
    heading_offset,
    hold_at,
    remove_heading,
    simulate_trial,
)

XIO = Path(__file__).resolve().parents[2] / "shared" / "data" / "xio_fusion" / "sensor_data.csv"


def rms_deg(x: np.ndarray) -> float:
    """RMS in degrees of angles in rad."""
    return float(np.degrees(np.sqrt(np.mean(x**2))))


def peers(gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray, rate: float) -> dict[str, np.ndarray]:
    """Quaternions (w, x, y, z, body-to-world ENU) of the peer filters."""
    out: dict[str, np.ndarray] = {}
    g, a, m = (np.ascontiguousarray(x) for x in (gyr, acc, mag))
    try:
        import vqf

        o = vqf.VQF(1.0 / rate).updateBatch(g, a, m)
        out["VQF 9D"] = o["quat9D"]
        out["VQF 6D"] = o["quat6D"]
        out["VQF offline 9D"] = vqf.offlineVQF(g, a, m, 1.0 / rate)["quat9D"]
    except ImportError:
        pass
    try:
        import imufusion

        ahrs = imufusion.Ahrs()
        s = imufusion.AhrsSettings()
        s.convention = imufusion.CONVENTION_ENU
        s.sample_rate = round(rate)
        ahrs.set_settings(s)
        gd, ag = np.degrees(g), a / 9.81
        q = np.empty((g.shape[0], 4))
        for k in range(g.shape[0]):
            ahrs.update(gd[k], ag[k], m[k])
            q[k] = ahrs.get_quaternion()
        out["imufusion"] = q
    except ImportError:
        pass
    try:
        from ahrs.filters import Madgwick

        out["Madgwick (ahrs)"] = Madgwick(gyr=g, acc=a, mag=m, frequency=rate).Q
    except ImportError:
        pass
    return out


def simulations(seeds: int, seconds: float) -> None:
    """Print the accuracy table on simulations."""
    rate = 285.0
    acc_rows: dict[str, list[list[float]]] = {}
    for seed in range(seeds):
        md = (40.0, 55.0, 20.0) if seed % 2 else None
        sim = simulate_imu(seconds, rate_hz=rate, seed=500 + seed, mag_rate_hz=None,
                           mag_disturbance=md)
        r = run_attitude(sim.t_ns, sim.gyr, sim.t_ns, sim.acc, sim.t_ns, sim.mag, smoother=True)
        r6 = run_attitude(sim.t_ns, sim.gyr, sim.t_ns, sim.acc,
                          params=AttitudeParams(use_mag=False), smoother=True)
        ests = {"fuse EKF 9D": r.q, "fuse RTS 9D": r.q_smooth, "fuse EKF 6D": r6.q,
                "fuse RTS 6D": r6.q_smooth}
        ests.update(peers(sim.gyr, sim.acc, sim.mag, rate))
        k = int(3 * rate)
        for name, q in ests.items():
            tot, hd, inc = quat_error_angles(q[k:], sim.q[k:])
            acc_rows.setdefault(name, []).append([rms_deg(tot), rms_deg(hd), rms_deg(inc)])
    print(f"simulations: {seeds} seeds × {seconds:.0f} s at {rate:.0f} Hz (phone-grade noise, "
          "rests, slow/fast rotations, translations; odd seeds with a mag disturbance)")
    print(f"{'estimator':22s} {'total':>7s} {'heading':>8s} {'incl.':>7s}   RMS error [deg]")
    for name, v in acc_rows.items():
        t, h, i = np.mean(v, axis=0)
        note = "  (6D: heading free)" if "6D" in name else (
            "  (own frame convention: heading not comparable)" if "Madgwick" in name else "")
        print(f"{name:22s} {t:7.2f} {h:8.2f} {i:7.2f}{note}")


SUITE_EST = ("fuse EKF 9D", "fuse RTS 9D", "VQF 9D", "VQF offline 9D", "fuse EKF 6D",
             "fuse RTS 6D", "VQF 6D", "VQF offline 6D")


def suite_trial(kind: str, seed: int, seconds: float, rate: float = 285.0,
                params9: AttitudeParams | None = None,
                params6: AttitudeParams | None = None) -> dict[str, list[float]]:
    """Errors of all suite estimators on one realistic trial.

    Returns per estimator [total, heading, incl, total*, heading*] RMS [deg] over the moving
    part, * after removing the mean heading offset of the trial. The magnetometer is handed to
    every estimator held at the gyro stamps (values repeat, as loggers at one rate write it).
    """
    import vqf

    sim = simulate_trial(kind, seed, seconds, rate)
    t = sim.t_ns
    g, a = np.ascontiguousarray(sim.gyr), np.ascontiguousarray(sim.acc)
    m = hold_at(sim.t_mag_ns, sim.mag, t)
    p9 = params9 if params9 is not None else AttitudeParams()
    p6 = params6 if params6 is not None else AttitudeParams(use_mag=False)
    r9 = run_attitude(t, g, t, a, t, m, params=p9, smoother=True)
    r6 = run_attitude(t, g, t, a, params=p6, smoother=True)
    on = vqf.VQF(1.0 / rate).updateBatch(g, a, m)
    off = vqf.offlineVQF(g, a, m, 1.0 / rate)
    est = {"fuse EKF 9D": r9.q, "fuse RTS 9D": r9.q_smooth, "VQF 9D": on["quat9D"],
           "VQF offline 9D": off["quat9D"], "fuse EKF 6D": r6.q, "fuse RTS 6D": r6.q_smooth,
           "VQF 6D": on["quat6D"], "VQF offline 6D": off["quat6D"]}
    mv = sim.moving
    out: dict[str, list[float]] = {}
    for name, q in est.items():
        tot, hd, inc = quat_error_angles(q[mv], sim.q[mv])
        qh = remove_heading(q, heading_offset(q, sim.q, mv))
        tot2, hd2, _ = quat_error_angles(qh[mv], sim.q[mv])
        out[name] = [rms_deg(tot), rms_deg(hd), rms_deg(inc), rms_deg(tot2), rms_deg(hd2)]
    out["_rej"] = [float(r9.acc_rejected.mean()), float(r9.mag_rejected.mean())]
    return out


def suite(seeds: int, seconds: float, kinds: tuple[str, ...] = TRIAL_KINDS,
          verbose: bool = True) -> dict[str, dict[str, np.ndarray]]:
    """Print the realistic-suite table: per trial kind and overall (mean over trials)."""
    try:
        import vqf  # noqa: F401
    except ImportError:
        print("vqf not installed: realistic suite skipped")
        return {}
    res: dict[str, dict[str, list[list[float]]]] = {}
    for kind in kinds:
        for seed in range(seeds):
            r = suite_trial(kind, seed, seconds)
            for name, v in r.items():
                res.setdefault(kind, {}).setdefault(name, []).append(v)
    table = {k: {n: np.mean(v, axis=0) for n, v in d.items()} for k, d in res.items()}
    allv = {n: np.mean([np.mean(res[k][n], axis=0) for k in res], axis=0) for n in SUITE_EST}
    if verbose:
        print(f"\nrealistic suite: {len(kinds)} trial kinds × {seeds} seeds × {seconds:.0f} s at "
              "285 Hz (RMS over the moving part [deg]; * = after removing the trial's mean "
              "heading offset; 6D rows: inclination only)")
        hdr = f"{'trial':17s}" + "".join(f" {n[:14]:>14s}" for n in SUITE_EST)
        for col, label in ((0, "total 9D"), (3, "total* 9D"), (2, "inclination")):
            print(f"\n[{label}]\n{hdr}")
            for kind in [*table, "ALL"]:
                row = table[kind] if kind != "ALL" else allv
                cells = []
                for n in SUITE_EST:
                    c = 2 if "6D" in n else col
                    cells.append(f" {row[n][c]:14.2f}")
                print(f"{kind:17s}" + "".join(cells))
        print("\n[heading 9D, heading* 9D]")
        for kind in [*table, "ALL"]:
            row = table[kind] if kind != "ALL" else allv
            print(f"{kind:17s}" + "".join(f" {row[n][1]:6.2f}/{row[n][4]:<7.2f}"
                                          for n in SUITE_EST[:4]))
        print("\nfuse 9D rejected fractions (acc, mag) per kind: " + ", ".join(
            f"{k} {table[k]['_rej'][0]:.0%}/{table[k]['_rej'][1]:.0%}" for k in table))
    table["ALL"] = allv
    return table


def xio() -> None:
    """Run fuse and VQF on the x-io log and print how far apart they are."""
    if not XIO.is_file():
        print(f"x-io log not found at {XIO}")
        return
    d = np.genfromtxt(XIO, delimiter=",", skip_header=1)
    t_ns = np.round(d[:, 0] * 1e9).astype(np.int64)
    keep = np.concatenate([[True], np.diff(t_ns) > 0])
    d, t_ns = d[keep], t_ns[keep]
    gyr = np.radians(d[:, 1:4])
    acc = d[:, 4:7] * 9.81
    mag = d[:, 7:10]
    rate = 1.0 / np.median(np.diff(d[:, 0]))
    r = run_attitude(t_ns, gyr, t_ns, acc, t_ns, mag, smoother=True)
    r6 = run_attitude(t_ns, gyr, t_ns, acc, params=AttitudeParams(use_mag=False))
    pe = peers(gyr, acc, mag, rate)
    print(f"\nx-io log {XIO.name}: {t_ns.size} samples, median rate {rate:.1f} Hz (VQF and the "
          "peers assume that constant rate; fuse uses the stamps)")
    print(f"acc rejected {r.acc_rejected.mean():.1%}, mag rejected {r.mag_rejected.mean():.1%}")
    k = int(3 * rate)
    print(f"{'pair':34s} {'total':>7s} {'heading':>8s} {'incl.':>7s}   RMS difference [deg]")
    pairs = [("fuse EKF 9D vs VQF 9D", r.q, pe.get("VQF 9D")),
             ("fuse RTS 9D vs VQF offline 9D", r.q_smooth, pe.get("VQF offline 9D")),
             ("fuse EKF 9D vs fuse RTS 9D", r.q, r.q_smooth),
             ("fuse EKF 6D vs VQF 6D (incl.)", r6.q, pe.get("VQF 6D")),
             ("VQF 9D vs imufusion", pe.get("VQF 9D"), pe.get("imufusion")),
             ("fuse EKF 9D vs imufusion", r.q, pe.get("imufusion"))]
    for name, a, b in pairs:
        if a is None or b is None:
            continue
        tot, hd, inc = quat_error_angles(a[k:], b[k:])
        print(f"{name:34s} {rms_deg(tot):7.2f} {rms_deg(hd):8.2f} {rms_deg(inc):7.2f}")
    print(f"fuse final gyro bias [deg/s]: {np.round(np.degrees(r.bias[-1]), 3)}")


def main() -> None:
    """Run the simulation table and the x-io comparison."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--suite-seeds", type=int, default=3)
    ap.add_argument("--suite-seconds", type=float, default=90.0)
    ap.add_argument("--only-suite", action="store_true")
    args = ap.parse_args()
    if not args.only_suite:
        simulations(args.seeds, args.seconds)
    suite(args.suite_seeds, args.suite_seconds)
    if not args.only_suite:
        xio()


if __name__ == "__main__":
    main()
