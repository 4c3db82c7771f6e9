"""The Python API: ``fusecli.run`` and ``fusecli.calibrate`` for notebooks and scripts.

::

    import fusecli

    res = fusecli.run("configs/ahrs.yaml", "sample_logs/phone.csv", filter__smoother="none")
    res.trajectory            # pandas DataFrame: t (s), the states, std_<state> (as trajectory.csv)
    res.report["sensors"]     # the dict written as report.json
    res.write("out/")         # the files of fuse run -o out/ (trajectory.*, report.*, .rrd)

``config`` is a path, YAML text, a dict of sections, or a loaded ``fusecli.config.Config``;
``log`` a path, a list of paths (merged into one log, as ``fuse run`` does), a pandas DataFrame
in the canonical layout (``t`` seconds or ``t_ns``, then ``acc_x … gyr_z``, ``mag_*``,
``wheel_<name>``, ``gnss_lat``…, SI units, NaN = no sample) or a ``fusecli.log.SensorLog``.

Overrides are the ``--set`` of ``fuse run``: ``filter__smoother="none"`` (``__`` stands for the
dot) or ``set={"filter.smoother": "none"}`` for keys that are not Python names; both may be
combined (``set`` first, keyword arguments after). Values are YAML like on the command line
(``"none"``, ``"1e-3"``) or Python values (numbers, booleans, lists, dicts).

User mistakes raise the same ``fusecli.errors.FuseError`` subclasses as the CLI (whose one-line
message ``fuse`` prints before exiting 2). ``fuse run`` is a thin layer over this module.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from fusecli import pipeline
from fusecli.config import Config, load_config
from fusecli.errors import ConfigError, InputError
from fusecli.log import SensorLog
from fusecli.results import RunResult

if TYPE_CHECKING:
    import pandas as pd

    from fusecli.calibration.result import Calibration

Say = Callable[[str], None]


def _quiet(_msg: str) -> None:
    return None


# ------------------------------------------------------------------------------- config


def override_strings(set: Mapping[str, Any] | None = None,
                     **overrides: Any) -> list[str]:
    """``--set`` strings (``key=value``) of a ``set`` dict and ``a__b=value`` keyword args."""
    items: list[tuple[str, Any]] = list((set or {}).items())
    items += [(k.replace("__", "."), v) for k, v in overrides.items()]
    out = []
    for key, value in items:
        if not isinstance(key, str) or not key.strip(". "):
            raise ConfigError(f"override key {key!r} is not a config key", where="set",
                              hint="e.g. set={'filter.smoother': 'none'} or "
                                   "filter__smoother='none'")
        text = value if isinstance(value, str) else json.dumps(_plain(value))
        out.append(f"{key}={text}")
    return out


def _plain(value: Any) -> Any:
    """A Python value as JSON-ready (numpy scalars and arrays, tuples → lists)."""
    import numpy as np

    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def as_config(config: Config | str | Path | Mapping[str, Any],
              overrides: Sequence[str] = ()) -> Config:
    """A validated Config from a path, YAML text, a dict of sections or a Config.

    A ``str`` is YAML text when it holds a newline or does not name a file (and is not a
    ``.yaml``/``.yml`` name); otherwise it is a path. A Config is re-validated only when
    overrides are given (from its resolved YAML).
    """
    if isinstance(config, Config):
        if not overrides:
            return config
        return load_config(config.source, list(overrides), text=config.to_yaml())
    if isinstance(config, Mapping):
        import yaml

        text = yaml.safe_dump(_plain(dict(config)), sort_keys=False)
        return load_config("<config>", list(overrides), text=text)
    if isinstance(config, Path):
        return load_config(config, list(overrides))
    if isinstance(config, str):
        if _is_yaml_text(config):
            return load_config("<config>", list(overrides), text=config)
        return load_config(config, list(overrides))
    raise ConfigError(f"config must be a path, YAML text, a dict or a Config, not "
                      f"{type(config).__name__}", where="fusecli.run(config=…)")


def _is_yaml_text(s: str) -> bool:
    if "\n" in s or not s.strip():
        return "\n" in s
    if s.lower().endswith((".yaml", ".yml")):
        return False
    try:
        return not Path(s).exists()
    except OSError:
        return True


# ------------------------------------------------------------------------------- logs


def log_from_frame(df: pd.DataFrame, source: str = "<DataFrame>") -> SensorLog:
    """A SensorLog from a DataFrame in the canonical layout (the columns of a canonical CSV).

    Time: a column (or the index) ``t`` in seconds or ``t_ns`` in integer nanoseconds; then
    ``<stream>_<component>`` columns in SI units (``acc_x``, ``gyr_y``, ``wheel_rl``,
    ``gnss_lat`` …); NaN means "no sample of that sensor at this time". The stream checks and
    repairs are those of the canonical CSV reader.
    """
    import numpy as np

    from fusecli.io.csv_reader import (
        _VECTOR_KINDS,
        _add_stream,
        _time_ns,
        canonical_stream_columns,
    )
    from fusecli.io.table import Table
    from fusecli.log import STREAM_DEFAULTS

    if df.index.name in ("t", "t_ns"):
        df = df.reset_index()
    names = [str(c) for c in df.columns]
    if not names or names[0] not in ("t", "t_ns"):
        time_cols = [n for n in names if n in ("t", "t_ns")]
        if not time_cols:
            raise InputError("the DataFrame has no time column 't' (seconds) or 't_ns' "
                             "(integer nanoseconds)", where=source,
                             hint=f"columns: {', '.join(names[:12])}"
                                  + (" …" if len(names) > 12 else ""))
        names = [time_cols[0], *(n for n in names if n not in ("t", "t_ns"))]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(f"column {dup!r} appears twice in the DataFrame", where=source)
    columns: dict[str, np.ndarray] = {}
    missing: dict[str, np.ndarray] = {}
    for name in names:
        col = df[name]
        if name == "t_ns":
            if col.isna().any() or col.dtype.kind not in "iu":
                raise InputError("column 't_ns' must hold integer nanoseconds without gaps",
                                 where=source, hint="or give float seconds in a column 't'")
            columns[name] = col.to_numpy(dtype=np.int64)
            missing[name] = np.zeros(len(col), dtype=bool)
            continue
        try:
            values = col.to_numpy(dtype=np.float64, na_value=np.nan)
        except (TypeError, ValueError):
            raise InputError(f"column {name!r} is not numeric (dtype {col.dtype})",
                             where=source) from None
        columns[name] = values.copy()
        missing[name] = np.isnan(values)
    table = Table(source=source, names=names, columns=columns, missing=missing,
                  first_data_line=1, delimiter=",")
    groups = canonical_stream_columns(names[1:])
    if not groups:
        raise InputError("the DataFrame has no sensor columns (acc_x, gyr_x, …)", where=source)
    log = SensorLog(sources=[source])
    t_ns = _time_ns(table, names[0], 1.0 if names[0] == "t_ns" else 1e9, source,
                    fix="give float seconds in a column 't' or integer nanoseconds in 't_ns'",
                    inertial=bool(_VECTOR_KINDS & set(groups)), warnings=log.warnings)
    table.uses = {c: 1 for c in names}
    for stream, cols in groups.items():
        unit = STREAM_DEFAULTS.get(stream, ("1", None))[0]
        _add_stream(log, table, t_ns, stream, [c for c, _ in cols], [c for _, c in cols],
                    np.ones(len(cols)), unit, "body" if stream in _VECTOR_KINDS else "world",
                    drop_repeats=False)
    if not len(log):
        raise InputError("the DataFrame holds no samples", where=source)
    return log


def _log_arg(log: Any) -> list[str] | SensorLog:
    """The pipeline's log argument: a list of paths, or a SensorLog (from a DataFrame)."""
    if isinstance(log, SensorLog):
        return log
    if isinstance(log, str | Path):
        return [str(log)]
    if type(log).__name__ == "DataFrame" and hasattr(log, "columns"):
        return log_from_frame(log)
    if isinstance(log, Sequence) and log and all(isinstance(p, str | Path) for p in log):
        return [str(p) for p in log]
    raise InputError(f"log must be a path, a list of paths, a pandas DataFrame or a "
                     f"SensorLog, not {type(log).__name__}", where="fusecli.run(log=…)")


# ------------------------------------------------------------------------------- result


@dataclass
class Result:
    """The outcome of ``fusecli.run``: the estimate, its report, and how to write it."""

    result: RunResult  #: the estimate as computed (world frame ENU)
    config: Config
    inputs: list[Any] = field(default_factory=list)  #: files read (never overwritten)
    _frame: Any = field(default=None, repr=False)

    def __repr__(self) -> str:
        r = self.result
        return (f"Result(model={self.config.model_name!r}, samples={r.n}, "
                f"states={list(r.state_names)}, sensors={list(r.sensors)}, "
                f"warnings={len(r.warnings)})")

    @property
    def report(self) -> dict[str, Any]:
        """The dict written as report.json (timings, NIS and rejections per sensor, rests …)."""
        return self.result.report

    @property
    def warnings(self) -> list[str]:
        """What the run warned about (the CLI prints these as ``fuse: warning: …``)."""
        return self.result.warnings

    @property
    def output(self) -> RunResult:
        """The result in the frame of the written files (``output.frame``: ENU or NED)."""
        return pipeline.to_ned(self.result) if self.config.output.frame == "NED" else self.result

    @property
    def trajectory(self) -> pd.DataFrame:
        """The trajectory as trajectory.csv holds it: ``t`` (s), ``t_ns`` (exact int64
        stamps, for logs with epoch stamps, as in the file), states, ``std_<state>``."""
        if self._frame is None:
            import numpy as np
            import pandas as pd

            from fusecli.io.trajectory import time_columns

            out = self.output
            cols: dict[str, Any] = {"t": out.t_ns * 1e-9}
            if "t_ns" in time_columns(out):
                cols["t_ns"] = np.asarray(out.t_ns, np.int64)
            for j, name in enumerate(out.state_names):
                cols[name] = out.x[:, j]
            for j, name in enumerate(out.state_names):
                cols[f"std_{name}"] = out.std[:, j]
            cols.update(out.extra)
            self._frame = pd.DataFrame(cols)
        return self._frame

    @property
    def t_ns(self) -> Any:
        """The output stamps, int64 nanoseconds (exact, also for epoch times)."""
        return self.result.t_ns

    def write(self, outdir: str | Path, *, rerun: bool = True, say: Say = _quiet,
              command: str | None = None) -> dict[str, str]:
        """Write the files of ``fuse run -o outdir`` (trajectory.csv/.tum/.mcap, report.json/.html,
        recording.rrd as the config's ``output`` says, and manifest.json), all or none.

        Refuses an output folder that is a file or would replace one of the inputs; returns
        {what: path} of the files written (and the manifest).
        """
        from fusecli.io.outputs import check_output_arg, refuse_inputs
        from fusecli.io.staging import check_output_folder, planned_targets

        check_output_arg(str(outdir))
        check_output_folder(outdir)
        refuse_inputs(planned_targets(outdir), self.inputs)
        return pipeline.write_outputs(self.result, self.config, outdir, rerun=rerun, say=say,
                                      inputs=self.inputs, command=command)

    def write_csv(self, path: str | Path | IO[bytes]) -> None:
        """Write only trajectory.csv (a path, ``-`` for stdout, or a binary stream)."""
        from fusecli.io.trajectory import write_trajectory_csv

        write_trajectory_csv(self.output, path)


def run(config: Config | str | Path | Mapping[str, Any], log: Any, *,
        calibration: str | Path | IO[str] | Calibration | None = None,
        mapping: str | Path | Mapping[str, Any] | None = None,
        set: Mapping[str, Any] | None = None,
        progress: Say | None = None, **overrides: Any) -> Result:
    """Run the config's models and filter over a log (``fuse run`` without writing).

    ``config``: a path, YAML text, a dict of sections or a Config. ``log``: a path, a list
    of paths (one log), a canonical DataFrame or a SensorLog. ``calibration``: a ``fuse
    calibrate`` file or a Calibration from ``fusecli.calibrate``. ``mapping``: the
    ``--input`` layout (path or dict). ``set`` / ``**overrides``: ``--set`` keys
    (``filter__smoother="none"``). ``progress``: called with each progress message.
    Returns a Result; user mistakes raise ``fusecli.FuseError`` subclasses.
    """
    cfg = as_config(config, override_strings(set, **overrides))
    logs = _log_arg(log)
    calib_arg: Any = calibration
    if isinstance(calibration, Path):
        calib_arg = str(calibration)
    res = pipeline.run(cfg, logs, calibration=calib_arg,
                       mapping=None if mapping is None else _mapping_arg(mapping),
                       say=progress or _quiet)
    inputs = [] if isinstance(logs, SensorLog) else list(logs)
    for extra in (cfg.source, mapping, calibration):
        if isinstance(extra, str | Path) and str(extra) not in ("<config>", "-"):
            inputs.append(str(extra))
    return Result(result=res, config=cfg, inputs=inputs)


def _mapping_arg(mapping: Any) -> Any:
    """An --input mapping given as a path or a dict, validated like the CLI's."""
    if isinstance(mapping, str | Path):
        from fusecli.config import load_input_mapping

        return load_input_mapping(mapping)
    return mapping


def calibrate(log: Any, *, config: str | Path | Mapping[str, Any] | None = None,
              mapping: str | Path | Mapping[str, Any] | None = None,
              progress: Say | None = None) -> Calibration:
    """Calibrate the sensors of a log (as ``fuse calibrate``); returns a Calibration.

    ``config`` is a ``fuse calibrate --config`` file or the dict of its ``calibrate:``
    section; ``fusecli.calibration.result.dump_calibration`` turns the result into the YAML
    that ``fuse run --calibration`` and ``fusecli.run(..., calibration=…)`` read.
    """
    from fusecli.calibration.pipeline import calibrate_log
    from fusecli.config import CalibrateConfig, load_calibrate_config
    from fusecli.io import read_log

    if config is None:
        cfg: Any = CalibrateConfig()
    elif isinstance(config, str | Path):
        cfg = load_calibrate_config(config)
    else:
        cfg = dict(config)
    logs = _log_arg(log)
    if isinstance(logs, SensorLog):
        sensor_log = logs
    else:
        m = _mapping_arg(mapping) if mapping is not None else getattr(cfg, "input", None)
        sensor_log = read_log(logs, m)
    return calibrate_log(sensor_log, cfg, progress=progress)


__all__ = ["Result", "as_config", "calibrate", "log_from_frame", "override_strings", "run"]
