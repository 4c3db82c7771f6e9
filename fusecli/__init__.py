"""fuse: sensor-fusion log processing (read → calibrate → filter/smooth → write).

The Python API (``fusecli.api``, loaded on first use so the CLI starts fast)::

    import fusecli
    res = fusecli.run("configs/ahrs.yaml", "log.csv", filter__smoother="none")
    res.trajectory, res.report, res.write("out/")
    calib = fusecli.calibrate("log.csv")

Errors are ``fusecli.FuseError`` subclasses (``InputError``, ``ConfigError`` …).
"""

from typing import Any

from fusecli.errors import (
    ConfigError,
    FuseError,
    InputError,
    ModelError,
    NumericalError,
    OutputError,
)

__version__ = "0.1.0"

_API = ("run", "calibrate", "Result")


def __getattr__(name: str) -> Any:
    """Load the API functions lazily (``fusecli.run``, ``fusecli.calibrate``, ``Result``)."""
    if name in _API:
        from fusecli import api

        return getattr(api, name)
    raise AttributeError(f"module 'fusecli' has no attribute {name!r}")


__all__ = ["ConfigError", "FuseError", "InputError", "ModelError", "NumericalError",
           "OutputError", "Result", "__version__", "calibrate", "run"]
