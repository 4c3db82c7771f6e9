"""Compile (or load) the numba kernels most tests need, in two processes side by side,
before pytest-xdist starts its workers (``tests/conftest.py``): otherwise both workers and
the fuse processes the tests start compile the same kernels at the same time on a cold
cache (a fresh clone, a new numba). With a warm cache this takes a few seconds.

    python -m tests.warm_kernels PART   (PART 0 or 1; each a share of the work)
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
S, C = REPO / "sample_logs", REPO / "configs"
#: (config, log, overrides) run through fusecli.run, per part (about equal compile work)
RUNS = {
    0: [("ahrs.yaml", "phone.csv", {}), ("rigid_body.yaml", "phone.csv", {}),
        ("tracking_cv.yaml", "target.csv", {})],
    1: [("imu.yaml", "phone.csv", {}), ("tracking_ct.yaml", "target.csv", {}),
        ("vehicle.yaml", "car.csv", {"sensors.gnss.params.latency": 0,
                                     "sensors.wheels.params.track_front": 1.62}),
        ("odometry.yaml", "car.csv", {})],
}
#: the registry-scope modules of tests/filters (one per filter type), per part
REGISTRY = {0: ("ekf",), 1: ("ukf", "pf")}


def warm(part: int) -> None:
    """Run this part's configs and registry-scope filters once (nothing is written)."""
    import numpy as np

    import fusecli
    from fusecli.filters import codegen
    from fusecli.filters.runner import run_filter
    from fusecli.filters.spec import FilterSpec, PFParams, SensorBinding
    from fusecli.filters.testing import make_log
    from fusecli.models.registry import create_model

    warnings.filterwarnings("ignore")
    for cfg, log, sets in RUNS[part]:
        fusecli.run(C / cfg, S / log, set=sets)
    codegen.set_scope("registry")
    motion = create_model("ct_polar")
    sensor = create_model("gnss_position", {"dim": 2})
    t = np.arange(1, 6, dtype=np.int64) * 50_000_000
    log = make_log({"gnss": (t, np.zeros((5, 2)))})
    for kind in REGISTRY[part]:
        spec = FilterSpec(type=kind, pf=PFParams(n_particles=10))
        run_filter(log, motion, [SensorBinding("gnss", sensor=sensor)], spec,
                   np.array([0.0, 0.0, 1.0, 0.1, 0.0]), 0.1 * np.eye(5))


if __name__ == "__main__":
    warm(int(sys.argv[1]))
