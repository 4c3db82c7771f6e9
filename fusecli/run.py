"""Compatibility alias of ``fusecli.pipeline`` (the pipeline module was ``fusecli.run``).

``from fusecli.run import run, write_outputs`` keeps working for old scripts (it is the
pipeline's ``run(cfg, paths)``); new code imports ``fusecli.pipeline``. Importing this module
rebinds the attribute ``fusecli.run``, so the module itself is made callable: ``fusecli.run(
config, log, **overrides)`` is the Python API function (``fusecli.api.run``) either way.
"""

import sys
import types
from typing import Any

from fusecli.pipeline import (  # noqa: F401
    compare_with_reference,
    detect_rests,
    load_calibration_for,
    run,
    to_ned,
    write_outputs,
)


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from fusecli.api import run as api_run

        return api_run(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
