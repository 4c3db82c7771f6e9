"""``fuse simulate``: generate a sensor log with known truth from the simulators."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from fusecli.errors import ConfigError
from fusecli.io.csv_writer import write_canonical_csv
from fusecli.log import SensorLog, make_stream

SCENARIOS = ("phone",)


def truth_path(out: Path) -> Path:
    """The companion truth file of a simulated log: ``NAME.truth.csv`` beside ``NAME.csv``."""
    return out.with_name(out.name.removesuffix(".csv") + ".truth.csv")


@click.command("simulate")
@click.argument("scenario", type=click.Choice(SCENARIOS))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Log file to write (canonical CSV); the truth goes to NAME.truth.csv.")
@click.option("--duration", type=float, default=60.0, show_default=True, help="Seconds.")
@click.option("--rate", type=float, default=100.0, show_default=True,
              help="IMU rate in Hz (the magnetometer runs at a quarter of it).")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
def command(scenario: str, output: str, duration: float, rate: float, seed: int) -> None:
    """Simulate a sensor log with known truth (canonical CSV + NAME.truth.csv).

    \b
    Scenarios:
      phone  handheld phone: rests, slow and fast rotations, translations, gyro bias,
             noise, a magnetic disturbance
    \b
    Examples:
      fuse simulate phone -o sample_logs/phone.csv --duration 60 --rate 100 --seed 1
    """
    if duration <= 0 or rate <= 0:
        raise ConfigError("--duration and --rate must be positive", where="fuse simulate")
    from fusecli.simulate.imu import simulate_imu

    sim = simulate_imu(duration, rate, seed, mag_rate_hz=rate / 4,
                       mag_disturbance=(0.6 * duration, 0.7 * duration, 30.0))
    log = SensorLog(sources=[f"simulate:{scenario}"])
    log.add("acc", make_stream("acc", sim.t_ns, sim.acc, "xyz", "m/s^2"))
    log.add("gyr", make_stream("gyr", sim.t_ns, sim.gyr, "xyz", "rad/s"))
    log.add("mag", make_stream("mag", sim.t_mag_ns, sim.mag, "xyz", "uT"))
    truth = SensorLog(sources=[f"simulate:{scenario}:truth"])
    truth.add("ori", make_stream("ori", sim.t_ns, sim.q, "wxyz", "1", frame="world"))
    truth.add("bgyr", make_stream("bgyr", sim.t_ns, sim.bias, "xyz", "rad/s"))
    truth.add("moving", make_stream("moving", sim.t_ns, sim.moving.astype(float), ("v",), "1"))
    out = Path(output)
    write_canonical_csv(log, out)
    write_canonical_csv(truth, truth_path(out))
    n_dist = int(np.count_nonzero(sim.mag_disturbed))
    click.echo(f"fuse: wrote {out} ({len(sim.t_ns)} IMU samples, {len(sim.t_mag_ns)} mag samples,"
               f" {n_dist} disturbed) and {truth_path(out)}", err=True)
