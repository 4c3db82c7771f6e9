"""Tests of the Rerun writer: the .rrd is read back with ``rerun.chunk.RrdReader``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from fusecli.io import rerun_writer as rw
from fusecli.log import SensorLog, Stream
from fusecli.results import RunResult, SensorStats

T0 = 1_600_000_000_000_000_000
XYZ = ("x", "y", "z")


def _quats(n: int, rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def make_result(n: int = 60, *, seed: int = 1, position: bool = True) -> RunResult:
    """A small RunResult with every optional part filled with random (but known) data."""
    rng = np.random.default_rng(seed)
    t = T0 + np.cumsum(rng.integers(5_000_000, 15_000_000, n)).astype(np.int64)
    q = _quats(n, rng)
    pos = rng.standard_normal((n, 3)).cumsum(axis=0) if position else None
    bg = rng.standard_normal((n, 3)) * 1e-3
    bg_sd = np.abs(rng.standard_normal((n, 3))) * 1e-4
    names: tuple[str, ...] = ("qw", "qx", "qy", "qz")
    cols = [q]
    if pos is not None:
        names += ("px", "py", "pz", "vx", "vy", "vz")
        cols += [pos, rng.standard_normal((n, 3))]
    names += ("bgyro_x", "bgyro_y", "bgyro_z", "psi")
    cols += [bg, rng.standard_normal((n, 1))]
    x = np.hstack(cols)
    std = np.abs(rng.standard_normal(x.shape))
    t_acc = t[::2]
    acc = rng.standard_normal((t_acc.size, 3))
    raw = SensorLog({"acc": Stream(t_acc, acc, XYZ, "m/s^2"),
                     "gyr": Stream(t, rng.standard_normal((n, 3)), XYZ, "rad/s"),
                     "acc@/imu2/data": Stream(t[:10], rng.standard_normal((10, 1)), ("v",), "m")})
    cal = SensorLog({"acc": Stream(t_acc, acc * 1.01 - 0.02, XYZ, "m/s^2")})
    nis = rng.chisquare(3, t_acc.size)
    nis[3] = np.nan
    rejected = nis > 7.81
    rejected[[1, 5]] = True
    sensors = {
        "acc": SensorStats("acc", t_acc, nis, rejected, 7.81, 3,
                           innovation=rng.standard_normal((t_acc.size, 3)),
                           innovation_names=("acc_x", "acc_y", "acc_z")),
        "mag": SensorStats("mag", t[1::3], rng.chisquare(3, t[1::3].size),
                           np.zeros(t[1::3].size, bool), float("nan"), 3),
    }
    rests = [(int(t[5]), int(t[15])), (int(t[30]), int(t[40]))]
    stat = rng.chisquare(6, n)
    gnss_t = t[::10]
    truth = {"position": (t, (pos if pos is not None else np.zeros((n, 3))) + 0.1),
             "quaternion": (t, q)}
    return RunResult(
        t_ns=t, state_names=names, x=x, std=std, quaternion=q, position=pos,
        sensors=sensors, rests=rests, standstill_stat=(t, stat, 12.59),
        biases={"gyr": (bg, bg_sd)},
        gnss_enu=(gnss_t, rng.standard_normal((gnss_t.size, 3))),
        raw=raw, calibrated=cal, truth=truth, report={"answer": 42},
        warnings=["something odd", "another"],
    )


# ---------------------------------------------------------------------------------------------
# Reading the file back


def _flat(col: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """Values of a list<…> column flattened to the innermost numbers."""
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    while pa.types.is_list(arr.type) or pa.types.is_fixed_size_list(arr.type) \
            or pa.types.is_large_list(arr.type):
        arr = pc.list_flatten(arr)
    return arr.to_numpy(zero_copy_only=False)


class Rec:
    """The recording store of an .rrd: per entity, time-indexed and static columns."""

    def __init__(self, path: Path):
        reader = RrdReader(path)
        self.reader = reader
        self.timed: dict[str, list[pa.RecordBatch]] = {}
        self.static: dict[str, dict[str, list]] = {}
        self.chunks: dict[str, int] = {}
        for ch in reader.store().stream().to_chunks():
            rb = ch.to_record_batch()
            ep = ch.entity_path
            if ch.is_static:
                d = self.static.setdefault(ep, {})
                for name in rb.schema.names:
                    if name != "rerun.controls.RowId":
                        d[name] = rb.column(name).to_pylist()[-1]
            else:
                self.timed.setdefault(ep, []).append(rb)
                self.chunks[ep] = self.chunks.get(ep, 0) + 1

    @property
    def entities(self) -> set[str]:
        return set(self.timed) | set(self.static)

    def times(self, ep: str) -> np.ndarray:
        t = np.concatenate([rb.column("time").to_numpy() for rb in self.timed[ep]])
        return t

    def values(self, ep: str, component: str = "Scalars:scalars") -> np.ndarray:
        """(rows, k) values of a component, rows sorted by time."""
        parts, rows = [], 0
        for rb in self.timed[ep]:
            parts.append(_flat(rb.column(component)))
            rows += rb.num_rows
        v = np.concatenate(parts).reshape(rows, -1)
        order = np.argsort(self.times(ep), kind="stable")
        return v[order]

    def sorted_times(self, ep: str) -> np.ndarray:
        return np.sort(self.times(ep), kind="stable")

    def names(self, ep: str, archetype: str = "SeriesLines") -> list[str]:
        return list(self.static[ep][f"{archetype}:names"])


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Rec, Path]:
    r = make_result()
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    assert rw.write_recording(r, path, app_id="fuse_test", title="my run")
    return r, Rec(path), path


def _ts(t: np.ndarray) -> np.ndarray:
    return np.asarray(t, np.int64).astype("datetime64[ns]")


# ---------------------------------------------------------------------------------------------
# Content


def test_expected_entities_exist(written: tuple[RunResult, Rec, Path]) -> None:
    _, rec, _ = written
    expected = {
        "/world", "/world/path", "/world/body", "/world/gnss", "/world/truth/path",
        "/signals/raw/acc", "/signals/raw/gyr", "/signals/calibrated/acc",
        "/estimate/state/quaternion", "/estimate/state/position", "/estimate/state/velocity",
        "/estimate/state/psi", "/estimate/std", "/estimate/bias/gyr",
        "/innovations/acc/nis", "/innovations/acc/gate", "/innovations/acc/rejected",
        "/innovations/acc/innovation", "/innovations/mag/nis",
        "/standstill/statistic", "/standstill/threshold", "/standstill/at_rest",
        "/standstill/events", "/truth/position", "/truth/quaternion",
        "/run/report", "/run/warnings",
    }
    assert expected <= rec.entities, expected - rec.entities
    # a stream name with '/' stays one entity-path part
    assert f"/signals/raw/{rw.entity_part('acc@/imu2/data')}" in rec.entities
    # the bias state group equals result.biases["gyr"]: written once, under estimate/bias
    assert "/estimate/state/bias_gyro" not in rec.entities
    # no gate line without gating, no rejected points without rejections
    assert "/innovations/mag/gate" not in rec.entities
    assert "/innovations/mag/rejected" not in rec.entities


def test_signals_round_trip_per_stream(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    for kind, log in (("raw", r.raw), ("calibrated", r.calibrated)):
        assert log is not None
        for name, s in log.items():
            ep = f"/signals/{kind}/{rw.entity_part(name)}"
            v = rec.values(ep)
            assert v.shape == s.values.shape
            np.testing.assert_array_equal(v, s.values)
            np.testing.assert_array_equal(rec.sorted_times(ep), _ts(s.t_ns))
            assert rec.names(ep) == [f"{kind} {c} [{s.unit}]" for c in s.components]


def test_timeline_is_datetime64_ns(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    t = rec.times("/estimate/state/quaternion")
    assert t.dtype == np.dtype("datetime64[ns]")
    np.testing.assert_array_equal(np.sort(t), _ts(r.t_ns))
    assert rec.reader.store().schema() is not None


def test_states_grouped_and_values(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    groups = {"quaternion": ["qw", "qx", "qy", "qz"], "position": ["px", "py", "pz"],
              "velocity": ["vx", "vy", "vz"], "psi": ["psi"]}
    for label, cols in groups.items():
        ep = f"/estimate/state/{label}"
        want = np.stack([r.column(c) for c in cols], axis=1)
        np.testing.assert_array_equal(rec.values(ep), want)
    assert rec.names("/estimate/state/quaternion") == ["w", "x", "y", "z"]
    np.testing.assert_array_equal(rec.values("/estimate/std"), r.std)
    assert len(rec.names("/estimate/std")) == len(r.state_names)


def test_bias_mean_and_sigma_band(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    mean, sd = r.biases["gyr"]
    v = rec.values("/estimate/bias/gyr")
    assert v.shape == (r.n, 9)
    np.testing.assert_allclose(v[:, :3], mean)
    np.testing.assert_allclose(v[:, 3:6], mean + sd)
    np.testing.assert_allclose(v[:, 6:], mean - sd)
    names = rec.names("/estimate/bias/gyr")
    assert names[:3] == ["x", "y", "z"] and names[3] == "x+σ" and names[6] == "x−σ"


def test_nis_gate_and_rejected(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    s = r.sensors["acc"]
    nis = rec.values("/innovations/acc/nis")[:, 0]
    np.testing.assert_array_equal(nis, s.nis)  # NaN included, in place
    np.testing.assert_array_equal(rec.sorted_times("/innovations/acc/nis"), _ts(s.t_ns))
    gate = rec.values("/innovations/acc/gate")[:, 0]
    np.testing.assert_array_equal(gate, [s.gate, s.gate])
    np.testing.assert_array_equal(rec.sorted_times("/innovations/acc/gate"),
                                  _ts(s.t_ns[[0, -1]]))
    rej = rec.values("/innovations/acc/rejected")[:, 0]
    assert rej.size == int(s.rejected.sum())
    np.testing.assert_array_equal(rej, s.nis[s.rejected])
    np.testing.assert_array_equal(rec.sorted_times("/innovations/acc/rejected"),
                                  _ts(s.t_ns[s.rejected]))
    assert "SeriesPoints:names" in rec.static["/innovations/acc/rejected"]
    assert s.innovation is not None
    np.testing.assert_array_equal(rec.values("/innovations/acc/innovation"), s.innovation)


def test_attitude_transform_round_trips(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    assert r.quaternion is not None and r.position is not None
    q = rec.values("/world/body", "Transform3D:quaternion")
    assert q.shape == (r.n, 4)
    i = r.n // 3
    w, x, y, z = r.quaternion[i]
    np.testing.assert_allclose(q[i], [x, y, z, w], rtol=1e-6, atol=1e-7)  # xyzw in Rerun
    np.testing.assert_allclose(q, r.quaternion[:, [1, 2, 3, 0]], rtol=1e-6, atol=1e-7)
    p = rec.values("/world/body", "Transform3D:translation")
    np.testing.assert_allclose(p, r.position, rtol=1e-6, atol=1e-5)
    assert "TransformAxes3D:axis_length" in rec.static["/world/body"]


def test_world_static_parts(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    assert r.position is not None and r.gnss_enu is not None
    vc = rec.static["/world"]["ViewCoordinates:xyz"]
    assert vc == rr.ViewCoordinates.RIGHT_HAND_Z_UP.as_arrow_array().to_pylist()  # R, F, U
    strip = np.asarray(rec.static["/world/path"]["LineStrips3D:strips"][0])
    np.testing.assert_allclose(strip, r.position, rtol=1e-6, atol=1e-5)
    pts = np.asarray(rec.static["/world/gnss"]["Points3D:positions"])
    np.testing.assert_allclose(pts, r.gnss_enu[1], rtol=1e-6, atol=1e-6)
    truth = np.asarray(rec.static["/world/truth/path"]["LineStrips3D:strips"][0])
    np.testing.assert_allclose(truth, r.truth["position"][1], rtol=1e-6, atol=1e-5)


def test_standstill_step_and_events(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    assert r.standstill_stat is not None
    t_stat, stat, threshold = r.standstill_stat
    np.testing.assert_array_equal(rec.values("/standstill/statistic")[:, 0], stat)
    np.testing.assert_array_equal(rec.sorted_times("/standstill/statistic"), _ts(t_stat))
    np.testing.assert_array_equal(rec.values("/standstill/threshold")[:, 0],
                                  [threshold, threshold])
    step_t = rec.sorted_times("/standstill/at_rest").astype(np.int64)
    step_v = rec.values("/standstill/at_rest")[:, 0]
    for t0, t1 in r.rests:  # 1 inside each interval, 0 just outside
        inside = (step_t >= t0) & (step_t <= t1)
        assert inside.sum() == 2 and (step_v[inside] == 1).all()
        assert step_v[step_t == t0 - 1] == 0 and step_v[step_t == t1 + 1] == 0
    policy = rec.static["/standstill/at_rest"]["SeriesLines:aggregation_policy"]
    assert policy == [rr.components.AggregationPolicy.Off.value]  # averaging blurs the step
    ev_t = rec.sorted_times("/standstill/events").astype(np.int64)
    np.testing.assert_array_equal(ev_t, np.sort(np.ravel(r.rests)))
    texts = [s for rb in rec.timed["/standstill/events"]
             for s in _flat(rb.column("TextLog:text"))]
    assert sum(s.startswith("rest starts") for s in texts) == len(r.rests)


def test_truth_report_warnings_title(written: tuple[RunResult, Rec, Path]) -> None:
    r, rec, _ = written
    np.testing.assert_array_equal(rec.values("/truth/quaternion"), r.truth["quaternion"][1])
    assert rec.names("/truth/quaternion") == ["truth w", "truth x", "truth y", "truth z"]
    report = rec.static["/run/report"]["TextDocument:text"][0]
    assert "42" in report and "| acc |" in report
    warns = list(_flat(rec.timed["/run/warnings"][0].column("TextLog:text")))
    assert warns == r.warnings
    props = rec.static["/__properties"]
    assert any("my run" in str(v) for k, v in props.items() if "name" in k.lower())


def test_blueprint_store_in_file(written: tuple[RunResult, Rec, Path]) -> None:
    _, rec, _ = written
    (recording,) = rec.reader.recordings()
    blueprints = rec.reader.blueprints()
    assert len(blueprints) == 1
    assert blueprints[0].application_id == recording.application_id == "fuse_test"
    views: dict[str, tuple[str, str]] = {}
    containers: dict[str, str] = {}
    series_ids: set[str] = set()
    ranged_ids: set[str] = set()
    for ch in rec.reader.store(store=blueprints[0]).stream().to_chunks():
        rb = ch.to_record_batch()
        cols = set(rb.schema.names)
        row = {n: rb.column(n).to_pylist()[-1] for n in cols}
        if row.get("ViewBlueprint:class_identifier") == ["TimeSeries"]:
            series_ids.add(ch.entity_path)
        if "TimeAxis:view_range" in cols:  # whole-run x range, not the linked cursor window
            assert "TimeAxis:link" not in cols
            ranged_ids.add(ch.entity_path.removesuffix("/TimeAxis"))
        if "ViewBlueprint:class_identifier" in cols:
            views[row["ViewBlueprint:display_name"][0]] = (
                row["ViewBlueprint:class_identifier"][0], row["ViewBlueprint:space_origin"][0])
        if "ContainerBlueprint:display_name" in cols:
            containers[row["ContainerBlueprint:display_name"][0]] = ch.entity_path
    assert views["3-D (ENU)"] == ("3D", "/world")
    assert views["acc NIS"][0] == "TimeSeries"
    assert views["gyr bias ±σ"][0] == "TimeSeries"
    assert {"Estimate", "Biases ±σ", "Innovations / NIS", "Signals", "Stand-still",
            "Run"} <= set(containers)
    assert series_ids and series_ids == ranged_ids


# ---------------------------------------------------------------------------------------------
# Variants


def test_attitude_only_result(tmp_path: Path) -> None:
    r = make_result(50, position=False)
    path = tmp_path / "att.rrd"
    assert rw.write_recording(r, path)
    rec = Rec(path)
    assert r.quaternion is not None
    q = rec.values("/world/body", "Transform3D:quaternion")
    np.testing.assert_allclose(q, r.quaternion[:, [1, 2, 3, 0]], rtol=1e-6, atol=1e-7)
    assert all("Transform3D:translation" not in rb.schema.names
               for rb in rec.timed["/world/body"])
    strip = np.asarray(rec.static["/world/path"]["LineStrips3D:strips"][0])
    np.testing.assert_array_equal(strip, 0.0)  # the path of the origin
    assert "/estimate/state/position" not in rec.entities


def test_chunked_and_decimated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rw, "CHUNK_ROWS", 7)
    monkeypatch.setattr(rw, "MAX_PATH_POINTS", 10)
    r = make_result(50)
    path = tmp_path / "chunks.rrd"
    assert rw.write_recording(r, path)
    rec = Rec(path)
    assert rec.chunks["/estimate/state/position"] == -(-50 // 7)
    assert r.position is not None
    np.testing.assert_array_equal(rec.values("/estimate/state/position"), r.position)
    strip = np.asarray(rec.static["/world/path"]["LineStrips3D:strips"][0])
    assert len(strip) <= 10
    np.testing.assert_allclose(strip[[0, -1]], r.position[[0, -1]], rtol=1e-6, atol=1e-5)


def test_minimal_result_without_optional_parts(tmp_path: Path) -> None:
    t = T0 + np.arange(5, dtype=np.int64) * 1_000_000
    r = RunResult(t_ns=t, state_names=("v",), x=np.arange(5.0).reshape(5, 1),
                  std=np.ones((5, 1)))
    path = tmp_path / "min.rrd"
    assert rw.write_recording(r, path)
    rec = Rec(path)
    np.testing.assert_array_equal(rec.values("/estimate/state/v")[:, 0], np.arange(5.0))
    assert not any(e.startswith("/world/") for e in rec.entities)
    assert len(rec.reader.blueprints()) == 1


# ---------------------------------------------------------------------------------------------
# RERUN=off and failures


@pytest.mark.parametrize("value", ["off", "OFF", "0", "false", "no", " Off "])
def test_rerun_off_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                  value: str) -> None:
    monkeypatch.setenv("RERUN", value)
    path = tmp_path / "off.rrd"
    assert rw.write_recording(make_result(50), path) is False
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["on", "1", "true", ""])
def test_rerun_on_values_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               value: str) -> None:
    monkeypatch.setenv("RERUN", value)
    path = tmp_path / "on.rrd"
    assert rw.write_recording(make_result(50), path) is True
    assert path.stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["on.rrd"]


def test_failure_mid_write_keeps_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "run.rrd"
    assert rw.write_recording(make_result(50, seed=3), path)
    before = path.read_bytes()

    def boom(*_: object) -> None:
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(rw, "_log_innovations", boom)  # after the world and signals were sent
    with pytest.raises(RuntimeError, match="disk on fire"):
        rw.write_recording(make_result(70, seed=4), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]
    Rec(path)  # still a readable recording


def test_failure_on_new_path_leaves_nothing(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rw, "build_blueprint", lambda _r: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        rw.write_recording(make_result(50), tmp_path / "new.rrd")
    assert list(tmp_path.iterdir()) == []


def test_global_recording_untouched(tmp_path: Path) -> None:
    before = rr.get_global_data_recording()
    assert rw.write_recording(make_result(50), tmp_path / "g.rrd")
    assert rr.get_global_data_recording() is before


# ---------------------------------------------------------------------------------------------
# Helpers


def test_state_groups() -> None:
    names = ("px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az", "qw", "qx", "qy", "qz",
             "omega_x", "omega_y", "omega_z", "bacc_x", "bacc_y", "bacc_z",
             "bgyro_x", "bgyro_y", "bgyro_z")
    g = rw.state_groups(names)
    assert list(g) == ["position", "velocity", "acceleration", "quaternion",
                       "angular_velocity", "bias_acc", "bias_gyro"]
    assert g["quaternion"] == [(9, "w"), (10, "x"), (11, "y"), (12, "z")]
    assert rw.state_groups(("px", "py", "psi")) == {"position": [(0, "x"), (1, "y")],
                                                    "psi": [(2, "psi")]}
    # a lone axis-like name is not a group
    assert rw.state_groups(("px", "v", "h")) == {"px": [(0, "px")], "v": [(1, "v")],
                                                 "h": [(2, "h")]}


def test_rest_step() -> None:
    t, v = rw.rest_step([(100, 200), (10, 20)])
    np.testing.assert_array_equal(t, [9, 10, 20, 21, 99, 100, 200, 201])
    np.testing.assert_array_equal(v, [0, 1, 1, 0, 0, 1, 1, 0])
    t, v = rw.rest_step([])
    assert t.size == 0 and v.size == 0


def test_roll_pitch_yaw_series_of_3d_attitude(written: tuple[RunResult, Rec, Path]) -> None:
    from scipy.spatial.transform import Rotation

    r, rec, _ = written
    assert r.quaternion is not None
    assert rec.names("/estimate/attitude") == ["roll [deg]", "pitch [deg]", "yaw [deg]"]
    rpy = Rotation.from_quat(r.quaternion[:, [1, 2, 3, 0]]).as_euler("xyz", degrees=True)
    np.testing.assert_allclose(rec.values("/estimate/attitude"), rpy, atol=1e-9)
    np.testing.assert_array_equal(rec.sorted_times("/estimate/attitude"), _ts(r.t_ns))
    _, q = r.truth["quaternion"]
    truth_rpy = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("xyz", degrees=True)
    np.testing.assert_allclose(rec.values("/truth/quaternion_rpy"), truth_rpy, atol=1e-9)


def test_planar_body_turns_and_course_series(tmp_path: Path) -> None:
    from fusecli.heading import course, yaw_quaternion

    n = 40
    t = T0 + np.arange(n, dtype=np.int64) * 100_000_000
    ang = np.linspace(0.0, 3.0, n)
    v = np.column_stack([np.cos(ang), np.sin(ang)]) * 5.0
    pos = np.column_stack([np.cumsum(v, axis=0) * 0.1, np.zeros(n)])
    x = np.column_stack([pos[:, :2], v])
    q = yaw_quaternion(course(v[:, 0], v[:, 1]))  # what the engine gives a CV model
    r = RunResult(t_ns=t, state_names=("px", "py", "vx", "vy"), x=x, std=np.ones_like(x),
                  quaternion=q, position=pos)
    assert rw.write_recording(r, tmp_path / "cv.rrd")
    rec = Rec(tmp_path / "cv.rrd")
    xyzw = rec.values("/world/body", "Transform3D:quaternion")
    np.testing.assert_allclose(xyzw, q[:, [1, 2, 3, 0]], atol=1e-7)
    assert rec.names("/estimate/attitude") == ["yaw [deg]"]  # no heading state: the course
    np.testing.assert_allclose(rec.values("/estimate/attitude")[:, 0], np.degrees(ang),
                               atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Issue 14: seconds timeline, references, display rate


def _shifted(r: RunResult, t0: int) -> RunResult:
    """The result on a non-epoch clock: every stamp moved so the run starts near ``t0``."""
    import dataclasses

    d = int(r.t_ns[0]) - t0

    def log(lg: SensorLog | None) -> SensorLog | None:
        if lg is None:
            return None
        return SensorLog({k: Stream(s.t_ns - d, s.values, s.components, s.unit)
                          for k, s in lg.items()})

    sensors = {k: dataclasses.replace(s, t_ns=s.t_ns - d) for k, s in r.sensors.items()}
    truth = {k: (t - d, v) for k, (t, v) in r.truth.items()}
    stat = r.standstill_stat
    return dataclasses.replace(
        r, t_ns=r.t_ns - d, raw=log(r.raw), calibrated=log(r.calibrated), sensors=sensors,
        truth=truth, rests=[(a - d, b - d) for a, b in r.rests],
        standstill_stat=None if stat is None else (stat[0] - d, *stat[1:]),
        gnss_enu=None if r.gnss_enu is None else (r.gnss_enu[0] - d, r.gnss_enu[1]))


def test_a_log_without_epoch_stamps_gets_seconds_from_the_start(tmp_path: Path) -> None:
    r = _shifted(make_result(50), 2_000_000_000)  # a device clock at 2 s
    assert rw.write_recording(r, tmp_path / "s.rrd")
    rec = Rec(tmp_path / "s.rrd")
    t = rec.sorted_times("/estimate/state/quaternion")
    assert t.dtype == np.dtype("timedelta64[ns]")  # a duration timeline, not 1970 dates
    t0 = rw.time_origin(r)
    assert t0 is not None and t0 == min(int(r.t_ns[0]), int(r.raw["acc"].t_ns[0]))
    np.testing.assert_array_equal(t.astype(np.int64), r.t_ns - t0)
    assert rec.sorted_times("/signals/raw/gyr").astype(np.int64)[0] == r.raw["gyr"].t_ns[0] - t0
    # the epoch fixture keeps its timestamp timeline (test_timeline_is_datetime64_ns)
    assert rw.time_origin(make_result(50)) is None


def test_the_devices_own_orientation_is_labelled_a_reference(tmp_path: Path) -> None:
    r = make_result(50)
    q = r.truth.pop("quaternion")
    r.truth["ori"] = q
    r.report["reference_orientation"] = {"stream": "ori", "rms_total_deg": 1.0}
    assert rw.write_recording(r, tmp_path / "ref.rrd")
    rec = Rec(tmp_path / "ref.rrd")
    assert not any(e.startswith("/truth/ori") for e in rec.entities)
    assert {"/reference/device_orientation", "/reference/device_orientation_rpy"} <= rec.entities
    assert all("loose reference" in n for n in rec.names("/reference/device_orientation_rpy"))
    np.testing.assert_allclose(rec.values("/reference/device_orientation"), q[1])
    # a truth named "ori" that report.json does not call a reference stays truth
    r.report.pop("reference_orientation")
    assert rw.write_recording(r, tmp_path / "truth.rrd")
    assert "/truth/ori" in Rec(tmp_path / "truth.rrd").entities


def _fast_result(seconds: float = 10.0, rate: float = 400.0) -> RunResult:
    n = int(seconds * rate)
    rng = np.random.default_rng(2)
    t = T0 + (np.arange(n) * (1e9 / rate)).astype(np.int64)
    q = _quats(n, rng)
    nis = rng.chisquare(3, n)
    nis[1234] = 500.0  # one spike, not rejected
    rejected = np.zeros(n, bool)
    rejected[::97] = True
    raw = SensorLog({"gyr": Stream(t, rng.normal(size=(n, 3)), XYZ, "rad/s")})
    return RunResult(t_ns=t, state_names=("qw", "qx", "qy", "qz"), x=q, std=np.ones((n, 4)),
                     quaternion=q, raw=raw,
                     sensors={"acc": SensorStats("acc", t, nis, rejected, float("nan"), 3)})


@pytest.mark.parametrize("signals", ["display", "full", "off"])
def test_display_rate_thins_series_and_signals_follow_the_option(tmp_path: Path,
                                                                 signals: str) -> None:
    r = _fast_result()
    path = tmp_path / f"{signals}.rrd"
    assert rw.write_recording(r, path, max_rate_hz=100.0, signals=signals)
    rec = Rec(path)
    n = r.n
    for ep in ("/estimate/state/quaternion", "/estimate/attitude", "/world/body",
               "/innovations/acc/nis"):
        assert len(rec.times(ep)) == 1000, ep  # 10 s at 100 Hz (from 4000 samples)
    nis = rec.values("/innovations/acc/nis")[:, 0]
    assert nis.max() == 500.0  # the bin's largest NIS: the spike is kept
    assert len(rec.times("/innovations/acc/rejected")) == int(r.sensors["acc"].rejected.sum())
    if signals == "off":
        assert not any(e.startswith("/signals") for e in rec.entities)
    else:
        assert len(rec.times("/signals/raw/gyr")) == (n if signals == "full" else 1000)
    full = tmp_path / "every.rrd"
    assert rw.write_recording(r, full, max_rate_hz=None)
    assert len(Rec(full).times("/estimate/state/quaternion")) == n
    if signals == "display":  # everything at a quarter of the rate: a much smaller file
        assert full.stat().st_size > 2.4 * path.stat().st_size
