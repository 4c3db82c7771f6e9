"""``fuse simulate``: generate a sensor log with known truth from the simulators."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click
import numpy as np

from fusecli.errors import ConfigError, OutputError
from fusecli.io.csv_writer import write_canonical_csv
from fusecli.log import SensorLog, make_stream

SCENARIOS = ("phone", "car", "walk", "target")


def truth_path(out: Path) -> Path:
    """The companion truth file of a simulated log: ``NAME.truth.csv`` beside ``NAME.csv``."""
    return out.with_name(out.name.removesuffix(".csv") + ".truth.csv")


def _phone(duration: float, rate: float, mag_rate: float | None, seed: int
           ) -> tuple[SensorLog, SensorLog, str]:
    from fusecli.simulate.imu import simulate_imu

    sim = simulate_imu(duration, rate, seed, mag_rate_hz=mag_rate or rate / 4,
                       mag_disturbance=(0.6 * duration, 0.7 * duration, 30.0))
    log = SensorLog(sources=["simulate:phone"])
    log.add("acc", make_stream("acc", sim.t_ns, sim.acc, "xyz", "m/s^2"))
    log.add("gyr", make_stream("gyr", sim.t_ns, sim.gyr, "xyz", "rad/s"))
    log.add("mag", make_stream("mag", sim.t_mag_ns, sim.mag, "xyz", "uT"))
    truth = SensorLog(sources=["simulate:phone:truth"])
    truth.add("ori", make_stream("ori", sim.t_ns, sim.q, "wxyz", "1", frame="world"))
    truth.add("bgyr", make_stream("bgyr", sim.t_ns, sim.bias, "xyz", "rad/s"))
    truth.add("moving", make_stream("moving", sim.t_ns, sim.moving.astype(float), ("v",), "1"))
    n_dist = int(np.count_nonzero(sim.mag_disturbed))
    return log, truth, (f"{len(sim.t_ns)} IMU samples, {len(sim.t_mag_ns)} mag samples "
                        f"({n_dist} disturbed)")


def _car(duration: float, rate: float, seed: int,
         **options: Any) -> tuple[SensorLog, SensorLog, str]:
    from fusecli.simulate.car import simulate_car

    sim = simulate_car(duration, seed, imu_rate=rate, **options)
    log = SensorLog(sources=["simulate:car"])
    log.add("wheels", make_stream("wheels", sim.t_wheel_ns, sim.wheels, ("fl", "fr", "rl", "rr"),
                                  "rad/s", frame="world"))
    log.add("gyr", make_stream("gyr", sim.t_imu_ns, sim.gyr, "xyz", "rad/s"))
    log.add("acc", make_stream("acc", sim.t_imu_ns, sim.acc, "xyz", "m/s^2"))
    log.add("gnss", make_stream("gnss", sim.t_gnss_ns, sim.gnss, ("lat", "lon", "alt"), "deg",
                                frame="world"))
    truth = SensorLog(sources=["simulate:car:truth"])
    pos = np.column_stack([sim.truth[:, :2], np.zeros(len(sim.truth))])
    truth.add("pos", make_stream("pos", sim.t_truth_ns, pos, "xyz", "m", frame="world"))
    truth.add("psi", make_stream("psi", sim.t_truth_ns, sim.truth[:, 2], ("v",), "rad"))
    truth.add("speed", make_stream("speed", sim.t_truth_ns, sim.truth[:, 3], ("v",), "m/s"))
    truth.add("yaw_rate", make_stream("yaw_rate", sim.t_truth_ns, sim.truth[:, 4], ("v",),
                                      "rad/s"))
    radii = np.array([[sim.radii[k] for k in ("fl", "fr", "rl", "rr")]])
    truth.add("radius", make_stream("radius", sim.t_truth_ns[:1], radii,
                                    ("fl", "fr", "rl", "rr"), "m"))
    ref = sim.reference
    truth.add("enu_ref", make_stream("enu_ref", sim.t_truth_ns[:1],
                                     [[ref.lat0_deg, ref.lon0_deg, ref.alt0]],
                                     ("lat", "lon", "alt"), "deg"))
    return log, truth, (f"{len(sim.t_wheel_ns)} wheel samples, {len(sim.t_gnss_ns)} GNSS fixes "
                        "(outage 60–85 %)")


def _walk(duration: float, rate: float, seed: int) -> tuple[SensorLog, SensorLog, str]:
    from fusecli.simulate.walk import simulate_walk

    steps = max(int(duration / 1.2), 4)
    sim = simulate_walk(steps, seed, rate=rate)
    log = SensorLog(sources=["simulate:walk"])
    log.add("acc", make_stream("acc", sim.t_ns, sim.acc, "xyz", "m/s^2"))
    log.add("gyr", make_stream("gyr", sim.t_ns, sim.gyr, "xyz", "rad/s"))
    truth = SensorLog(sources=["simulate:walk:truth"])
    truth.add("ori", make_stream("ori", sim.t_ns, sim.q, "wxyz", "1", frame="world"))
    truth.add("pos", make_stream("pos", sim.t_ns, sim.position, "xyz", "m", frame="world"))
    truth.add("stance", make_stream("stance", sim.t_ns, sim.stance.astype(float), ("v",), "1"))
    return log, truth, f"{sim.n_steps} strides, {len(sim.t_ns)} IMU samples"


def _target(duration: float, rate: float, seed: int) -> tuple[SensorLog, SensorLog, str]:
    from fusecli.simulate.target import simulate_target

    sim = simulate_target(duration, seed, rate=rate)
    log = SensorLog(sources=["simulate:target"])
    log.add("gnss", make_stream("gnss", sim.t_ns, sim.measured, ("x", "y"), "m", frame="world"))
    truth = SensorLog(sources=["simulate:target:truth"])
    pos = np.column_stack([sim.truth[:, :2], np.zeros(len(sim.truth))])
    truth.add("pos", make_stream("pos", sim.t_ns, pos, "xyz", "m", frame="world"))
    truth.add("ct", make_stream("ct", sim.t_ns, sim.truth[:, 2:], ("v", "h", "omega"), "1"))
    return log, truth, f"{len(sim.t_ns)} position measurements"


#: most samples of the main sensor one simulation may make (~10⁸ rows is several GB of CSV)
MAX_SAMPLES = 50_000_000


DEFAULT_RATES = {"phone": 100.0, "car": 100.0, "walk": 400.0, "target": 10.0}

#: highest --rate / --mag-rate: 10 kHz covers every real IMU (and the simulators' smoothing
#: costs grow with rate², a 1e7 Hz request would run for hours)
MAX_RATE_HZ = 10_000.0

#: shortest --duration [s] and fewest samples of the main sensor a simulation makes
MIN_DURATION_S = 1.0
MIN_SAMPLES = 10


def _check_args(scenario: str, output: str, duration: float, rate: float | None,
                mag_rate: float | None, seed: int = 0) -> None:
    """Refuse a bad output, seed, duration or rate before any work (all exit 2)."""
    from fusecli.io.outputs import check_output_arg

    check_output_arg(output)
    if output == "-":
        raise ConfigError("simulate writes two files (the log and NAME.truth.csv), not stdout",
                          where="-o/--output", hint="name a .csv file")
    if not output.lower().endswith(".csv"):
        stem = Path(output).stem or "sim"
        raise OutputError(f"simulate writes canonical CSV; {output!r} does not end in .csv",
                          where="-o/--output",
                          hint=f"write {stem}.csv, then e.g. `fuse convert {stem}.csv "
                               f"-o {Path(output).name}`")
    if seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, not {seed}", where="--seed",
                          hint="e.g. --seed 1")
    for name, value in (("--duration", duration), ("--rate", rate), ("--mag-rate", mag_rate)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{name} must be a finite number > 0, not {value}",
                              where="fuse simulate")
    for name, value in (("--rate", rate), ("--mag-rate", mag_rate)):
        if value is not None and value > MAX_RATE_HZ:
            raise ConfigError(f"{name} {value:g} Hz is above the physical range of the "
                              f"simulators (at most {MAX_RATE_HZ:g} Hz = 10 kHz)", where=name,
                              hint=f"use a rate <= {MAX_RATE_HZ:g}")
    hz = rate or DEFAULT_RATES[scenario]
    samples = duration * hz
    if duration < MIN_DURATION_S or samples < MIN_SAMPLES:
        need = max(MIN_DURATION_S, MIN_SAMPLES / hz)
        raise ConfigError(f"--duration {duration:g} s is too short: a simulation needs at "
                          f"least {MIN_DURATION_S:g} s and {MIN_SAMPLES} samples "
                          f"(at {hz:g} Hz: >= {need:g} s)", where="--duration",
                          hint=f"e.g. --duration {max(need, 10.0):g}")
    if samples > MAX_SAMPLES:
        raise ConfigError(f"--duration {duration:g} s at {hz:g} Hz makes "
                          f"{samples:.3g} samples, more than {MAX_SAMPLES:.0e}",
                          where="fuse simulate", hint="shorten --duration or lower --rate")


def _check_truth_target(path: Path) -> None:
    """Refuse to replace an existing ``NAME.truth.csv`` that is not a fuse canonical CSV.

    The truth file is an implied output (the user named only the log): a file there that
    fuse wrote (header ``t,...`` or ``t_ns,...``) is replaced with a warning, anything else
    is refused before any work.
    """
    if not path.exists():
        return
    try:
        with path.open("rb") as f:
            head = f.read(256).split(b"\n", 1)[0].strip()
    except OSError:
        head = b""
    if path.is_file() and (head.startswith(b"t,") or head.startswith(b"t_ns,")):
        return
    raise OutputError(f"the truth file {path} exists and is not a fuse truth CSV; "
                      "simulate would replace it", where="-o/--output",
                      hint="move that file away or choose another -o NAME.csv")


@click.command("simulate")
@click.argument("scenario", type=click.Choice(SCENARIOS))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Log file to write (canonical CSV); the truth goes to NAME.truth.csv.")
@click.option("--duration", type=float, default=60.0, show_default=True, help="Seconds.")
@click.option("--rate", type=float, default=None,
              help="Main sensor rate in Hz [phone 100, car IMU 100, walk 400, target 10].")
@click.option("--mag-rate", type=float, default=None,
              help="phone: magnetometer rate in Hz [default: a quarter of --rate].")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
def command(scenario: str, output: str, duration: float, rate: float | None,
            mag_rate: float | None, seed: int) -> None:
    """Simulate a sensor log with known truth (canonical CSV + NAME.truth.csv).

    \b
    Scenarios:
      phone   handheld phone: rests, slow and fast rotations, translations, gyro bias,
              noise, a magnetic disturbance (acc, gyr, mag)
      car     drive with turns and a stop: wheel speeds by teeth counting (quantised) with
              unequal radii, yaw-rate gyro, GNSS at 1 Hz with an outage (wheels, gyr, acc,
              gnss)
      walk    foot-mounted IMU, strides around a rectangle with stance phases (acc, gyr)
      target  a coordinated-turn target seen by a noisy position sensor (gnss x y)
    \b
    Examples:
      fuse simulate phone -o sample_logs/phone.csv --duration 60 --rate 100 --seed 1
      fuse simulate car -o car.csv --duration 180
    """
    _check_args(scenario, output, duration, rate, mag_rate, seed)
    _check_truth_target(truth_path(Path(output)))
    if scenario == "phone":
        log, truth, what = _phone(duration, rate or 100.0, mag_rate, seed)
    elif scenario == "car":
        log, truth, what = _car(duration, rate or 100.0, seed)
    elif scenario == "walk":
        log, truth, what = _walk(duration, rate or 400.0, seed)
    else:
        log, truth, what = _target(duration, rate or 10.0, seed)
    out = Path(output)
    if truth_path(out).exists():
        click.echo(f"fuse: warning: replacing the existing truth file {truth_path(out)} "
                   f"(the truth of {out} always goes to NAME.truth.csv)", err=True)
    write_pair(log, out, truth, truth_path(out))
    click.echo(f"fuse: wrote {out} ({what}) and {truth_path(out)}", err=True)


def write_pair(log: SensorLog, out: Path, truth: SensorLog, truth_out: Path) -> None:
    """Write the log and its truth both or neither: each goes to a temporary file first and
    both are renamed only once both are complete (Ctrl-C, SIGTERM or a full disk while
    writing leaves the previous files, or none, and no temporary file)."""
    from fusecli.io.atomic import atomic_open

    with atomic_open(out, "wb") as fh_log, atomic_open(truth_out, "wb") as fh_truth:
        write_canonical_csv(log, fh_log)
        write_canonical_csv(truth, fh_truth)
