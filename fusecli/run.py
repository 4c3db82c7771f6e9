"""Compatibility alias of ``fusecli.pipeline`` (the pipeline module was ``fusecli.run``).

``from fusecli.run import run, write_outputs`` keeps working for old scripts; new code imports
``fusecli.pipeline``. The Python API function is ``fusecli.run`` (see ``fusecli.api``).
"""

from fusecli.pipeline import (  # noqa: F401
    compare_with_reference,
    detect_rests,
    load_calibration_for,
    run,
    to_ned,
    write_outputs,
)
