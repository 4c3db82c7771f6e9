"""Estimation engines: config + calibrated log → RunResult.

``attitude`` is the compiled error-state EKF for orientation; any other ``model.name`` is a
model of the registry run by the generic filters (``fusecli.engines.generic``).
"""

from __future__ import annotations

from collections.abc import Callable

from fusecli.config import Config
from fusecli.log import SensorLog
from fusecli.results import RunResult

Engine = Callable[[Config, SensorLog], RunResult]


def get_engine(model_name: str) -> Engine:
    """The engine that runs ``model.name``."""
    if model_name == "attitude":
        from fusecli.engines.attitude import run_engine

        return run_engine
    from fusecli.engines.generic import run_engine as run_generic

    return run_generic
