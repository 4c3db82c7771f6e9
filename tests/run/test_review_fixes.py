"""Regression tests for bugs found in the review of the outputs, batch and API (issue 14 era)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fusecli.pipeline import to_ned
from fusecli.results import RunResult
from tests.helpers import run_cli


def _result(names: tuple[str, ...], x: np.ndarray, **kw: object) -> RunResult:
    n = len(x)
    return RunResult(t_ns=np.arange(n, dtype=np.int64) * 10_000_000, state_names=names,
                     x=x, std=np.abs(x) + 0.1, **kw)  # type: ignore[arg-type]


def test_ned_output_turns_velocities_and_accelerations_too() -> None:
    # px py pz vx vy vz ax ay az: every world vector goes east/north/up -> north/east/down
    rng = np.random.default_rng(1)
    names = ("px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az")
    x = rng.normal(size=(5, 9))
    out = to_ned(_result(names, x, filtered_x=x + 1.0))
    for k in (0, 3, 6):  # each triplet
        e, n, u = x[:, k], x[:, k + 1], x[:, k + 2]
        np.testing.assert_array_equal(out.x[:, k:k + 3], np.column_stack([n, e, -u]))
        np.testing.assert_array_equal(out.filtered_x[:, k:k + 3],
                                      np.column_stack([n + 1.0, e + 1.0, -u - 1.0]))
        np.testing.assert_array_equal(out.std[:, k], np.abs(n) + 0.1)


def test_ned_output_planar_velocity_pair_and_tilt_sigmas_swap() -> None:
    names = ("px", "py", "vx", "vy", "omega")
    x = np.arange(10.0).reshape(2, 5)
    extra = {"std_tilt_x": np.array([1.0, 1.0]), "std_tilt_y": np.array([2.0, 2.0])}
    out = to_ned(_result(names, x, extra=extra))
    np.testing.assert_array_equal(out.x[:, :4], x[:, [1, 0, 3, 2]])
    np.testing.assert_array_equal(out.x[:, 4], -x[:, 4])  # the course rate: about down
    np.testing.assert_array_equal(out.extra["std_tilt_x"], [2.0, 2.0])
    np.testing.assert_array_equal(out.extra["std_tilt_y"], [1.0, 1.0])


def test_ned_output_planar_heading_is_clockwise_from_north() -> None:
    # h counter-clockwise from east → ψ = π/2 − h clockwise from north; ω and the biases
    names = ("px", "py", "v", "h", "omega", "bgz")
    x = np.array([[0.0, 0.0, 5.0, 0.3, 0.1, 0.01], [1.0, 2.0, 5.0, 7.0, -0.2, 0.01]])
    out = to_ned(_result(names, x.copy(), filtered_x=x.copy()))
    for a in (out.x, out.filtered_x):
        np.testing.assert_allclose(a[:, 3], np.pi / 2 - x[:, 3], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(a[:, 4], -x[:, 4])
        np.testing.assert_array_equal(a[:, [2, 5]], x[:, [2, 5]])  # speed, sensor bias
    np.testing.assert_array_equal(out.std[:, 3], np.abs(x[:, 3]) + 0.1)


def test_ned_output_euler_angles_are_those_of_the_ned_quaternion() -> None:
    from scipy.spatial.transform import Rotation

    from fusecli.heading import roll_pitch_yaw

    e = np.array([[0.1, -0.2, 0.3], [0.0, 0.05, 2.0]])
    q = Rotation.from_euler("xyz", e).as_quat()[:, [3, 0, 1, 2]]
    out = to_ned(_result(("phi", "theta", "psi"), e.copy(), quaternion=q))
    np.testing.assert_allclose(out.x, roll_pitch_yaw(out.quaternion), atol=1e-12)
    fwd = Rotation.from_euler("xyz", out.x).apply([1.0, 0, 0])  # body x: north, east, down
    fwd_enu = Rotation.from_euler("xyz", e).apply([1.0, 0, 0])
    np.testing.assert_allclose(fwd, fwd_enu[:, [1, 0, 2]] * [1, 1, -1], atol=1e-12)


def test_ned_planar_trajectory_scores_like_the_enu_one(tmp_path: Path) -> None:
    repo = Path(__file__).resolve().parents[2]
    rms = {}
    for frame in ("ENU", "NED"):
        out = tmp_path / frame
        r = run_cli(["run", str(repo / "configs/tracking_ct.yaml"),
                     str(repo / "sample_logs/target.csv"), "-o", str(out), "--no-rerun", "-q",
                     "--set", f"output.frame={frame}"])
        assert r.code == 0, r.err
        r = run_cli(["evaluate", str(out / "trajectory.csv"),
                     str(repo / "sample_logs/target.truth.csv"), "--json"])
        assert r.code == 0, r.err
        rms[frame] = json.loads(r.out)
    assert rms["NED"].keys() == rms["ENU"].keys()
    for key, enu in rms["ENU"].items():  # numbers to 1e-6, the rest (None, text) equal
        ned = rms["NED"][key]
        if isinstance(enu, float):
            assert ned == pytest.approx(enu, rel=1e-6), key
        else:
            assert ned == enu, key
    assert rms["ENU"]["attitude_heading_deg"] < 20.0  # a heading was scored


def _odom(path: Path) -> list:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [d for _, ch, _, d in reader.iter_decoded_messages() if ch.topic == "/fuse/odom"]


@pytest.mark.parametrize("frame", ["ENU", "NED"])
def test_convert_of_a_ned_trajectory_writes_enu_mcap(tmp_path: Path, frame: str) -> None:
    # a trajectory.csv of an output.frame NED run: trajectory.mcap's frame is ENU (REP 103)
    from scipy.spatial.transform import Rotation

    enu = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    q_enu = Rotation.from_euler("xz", [[10.0, 30.0], [-20.0, 60.0]], degrees=True)
    pos, rot = enu, q_enu
    if frame == "NED":
        c = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        pos, rot = enu @ c.T, Rotation.from_matrix(c) * q_enu
    xyzw = rot.as_quat()
    rows = ["t,px,py,pz,qw,qx,qy,qz"] + [
        ",".join(str(v) for v in (i * 0.1, *pos[i], xyzw[i, 3], *xyzw[i, :3])) for i in range(2)]
    (tmp_path / "trajectory.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "report.json").write_text(json.dumps({"frame": frame}))
    out = tmp_path / "x.mcap"
    r = run_cli(["convert", str(tmp_path / "trajectory.csv"), "-o", str(out), "-q"])
    assert r.code == 0, r.err
    msgs = _odom(out)
    got = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                    for m in msgs])
    np.testing.assert_allclose(got, enu, atol=1e-12)
    o = [m.pose.pose.orientation for m in msgs]
    got_rot = Rotation.from_quat([[q.x, q.y, q.z, q.w] for q in o])
    np.testing.assert_allclose((got_rot * q_enu.inv()).magnitude(), 0.0, atol=1e-9)


def test_ned_output_turns_the_logs_reference_orientation_like_the_estimate() -> None:
    # report.html / recording.rrd draw a phone's ORI beside the estimate: same world frame
    q = np.array([[0.9, 0.1, -0.3, 0.2], [0.5, 0.5, 0.5, 0.5]])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    names = ("qw", "qx", "qy", "qz")
    t = np.array([0, 10_000_000], np.int64)
    out = to_ned(_result(names, q.copy(), quaternion=q.copy(), truth={"ori": (t, q.copy())}))
    np.testing.assert_allclose(out.truth["ori"][1], out.quaternion, atol=1e-15)
    assert not np.allclose(out.truth["ori"][1], q)


def _fake_done(job: object, out: Path) -> None:
    """An output folder holding a complete run of the job (manifest + report.json)."""
    out.mkdir(parents=True)
    (out / "report.json").write_text("{}")
    (out / "manifest.json").write_text(json.dumps({
        "fuse_manifest": 1, "run": "r", "files": {"report.json": {"run": "r", "bytes": 2}},
        "command": job.command}))  # type: ignore[attr-defined]


def test_batch_redoes_a_folder_log_whose_file_changed_in_place(tmp_path: Path) -> None:
    import os

    from fusecli import batch

    log = tmp_path / "logs" / "bag"
    log.mkdir(parents=True)
    (log / "metadata.yaml").write_text("x")
    (log / "data.mcap").write_bytes(b"x")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("x")
    (job,), _ = batch.plan_jobs(str(cfg), [str(log)], str(tmp_path / "out"))
    _fake_done(job, Path(job.outdir))
    for p in (cfg, log, log / "metadata.yaml", log / "data.mcap"):
        os.utime(p, (1000, 1000))
    os.utime(Path(job.outdir) / "manifest.json", (2000, 2000))
    assert batch.is_up_to_date(job)
    os.utime(log / "data.mcap", (3000, 3000))  # rewritten in place: the folder's time stays
    assert not batch.is_up_to_date(job)


def test_batch_under_rerun_off_records_no_rerun(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    from fusecli import batch

    log = tmp_path / "a.csv"
    log.write_text("t\n")
    monkeypatch.setenv("RERUN", "off")
    (job,), _ = batch.plan_jobs("c.yaml", [str(log)], str(tmp_path / "out"))
    assert not job.rerun and job.command.endswith("--no-rerun")
    monkeypatch.setenv("RERUN", "on")
    (job2,), _ = batch.plan_jobs("c.yaml", [str(log)], str(tmp_path / "out"))
    assert job2.rerun and job2.command != job.command  # so RERUN=off outputs are not reused


def test_api_trajectory_has_t_ns_for_epoch_stamps_like_the_csv(tmp_path: Path) -> None:
    import pandas as pd

    from fusecli.api import Result, as_config
    from fusecli.io.trajectory import write_trajectory_csv
    from tests.conftest import REPO

    t = 1_432_235_497_988_949_113 + np.arange(3, dtype=np.int64) * 33_333_337
    rr = RunResult(t_ns=t, state_names=("px", "py"), x=np.ones((3, 2)), std=np.ones((3, 2)))
    res = Result(result=rr, config=as_config(REPO / "configs/tracking_cv.yaml"))
    write_trajectory_csv(rr, tmp_path / "trajectory.csv")
    csv = pd.read_csv(tmp_path / "trajectory.csv")
    assert list(res.trajectory.columns) == list(csv.columns)
    assert res.trajectory["t_ns"].tolist() == t.tolist() == csv["t_ns"].tolist()


def test_a_bag_folder_is_the_files_its_metadata_lists(tmp_path: Path) -> None:
    # `fuse run CFG bag/ -o bag/` (or fuse batch … -o PARENT) puts trajectory.mcap beside the
    # bag's own .mcap: the bag must still read as the recording, not as fuse's output
    from fusecli.io import read_log
    from fusecli.io.sniff import bag_folder
    from fusecli.io.trajectory_mcap import write_trajectory_mcap
    from tests.io._mcap_fixtures import write_imu_only

    w = write_imu_only(tmp_path / "bag", 50)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    rr = RunResult(t_ns=np.arange(3, dtype=np.int64), state_names=("qw", "qx", "qy", "qz"),
                   x=q, std=np.ones((3, 4)), quaternion=q)
    write_trajectory_mcap(rr, tmp_path / "bag" / "a_trajectory.mcap")  # sorts first
    assert bag_folder(tmp_path / "bag") == ("mcap", [tmp_path / "bag" / "bag.mcap"])
    log = read_log(tmp_path / "bag")
    np.testing.assert_allclose(log["acc"].values, w.values["acc"])


def test_batch_refuses_to_write_into_a_bag_folder_log(tmp_path: Path) -> None:
    # OUTROOT = the folder holding a bag: OUTROOT/<bag> would be the bag folder itself
    from fusecli import batch
    from fusecli.errors import InputError

    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    with pytest.raises(InputError, match="that bag folder itself"):
        batch.plan_jobs("c.yaml", [str(bag)], str(tmp_path))
    (job,), _ = batch.plan_jobs("c.yaml", [str(bag)], str(tmp_path / "out"))
    assert job.outdir == str(tmp_path / "out" / "bag")


def test_trajectory_mcap_says_when_an_input_stream_is_not_copied(tmp_path: Path) -> None:
    # output.mcap_inputs on a CSV with local x/y GNSS: no ROS 2 type for it, so the file
    # does not replay the run (README: "one file replays the run") — report.json says so
    from fusecli.io.trajectory_mcap import write_trajectory_mcap
    from fusecli.log import SensorLog, Stream

    t = np.arange(20, dtype=np.int64) * 10_000_000
    raw = SensorLog(sources=[str(tmp_path / "log.csv")])  # not an MCAP/bag: re-serialised
    raw.add("gyr", Stream(t, np.zeros((20, 3)), ("x", "y", "z"), "rad/s", "body"))
    raw.add("gnss", Stream(t, np.ones((20, 2)), ("x", "y"), "m", "world"))
    (tmp_path / "log.csv").write_text("t\n")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (20, 1))
    rr = RunResult(t_ns=t, state_names=("qw", "qx", "qy", "qz"), x=q, std=np.ones((20, 4)),
                   quaternion=q, raw=raw)
    counts = write_trajectory_mcap(rr, tmp_path / "x.mcap", inputs=True)
    assert "/fuse/odom" in counts
    assert any("not copied (gnss)" in w for w in rr.warnings)


def test_batch_takes_a_log_named_with_glob_characters_as_it_is(tmp_path: Path) -> None:
    from fusecli import batch

    log = tmp_path / "run[1].csv"  # the shell passed it expanded: glob('run[1].csv') != it
    log.write_text("t\n")
    logs, notes = batch.expand_logs([str(log)], str(tmp_path / "out"))
    assert logs == [str(log)] and not notes


def test_recording_of_a_ned_run_has_ned_axes_and_gnss(tmp_path: Path) -> None:
    # output.frame NED: the path is NED, so the GNSS points and the view axes must be too
    import rerun as rr

    from fusecli.io import rerun_writer as rw
    from tests.io.test_rerun_writer import Rec, make_result

    r = to_ned(make_result())
    assert rw.write_recording(r, tmp_path / "x.rrd")
    rec = Rec(tmp_path / "x.rrd")
    assert rec.static["/world"]["ViewCoordinates:xyz"] == \
        rr.ViewCoordinates.FRD.as_arrow_array().to_pylist()
    pts = np.asarray(rec.static["/world/gnss"]["Points3D:positions"])
    enu = np.asarray(r.gnss_enu[1], np.float64)[:, :3]
    np.testing.assert_allclose(pts, np.column_stack([enu[:, 1], enu[:, 0], -enu[:, 2]]),
                               rtol=1e-6, atol=1e-6)


def test_ned_output_quaternion_stds_follow_the_turned_quaternion() -> None:
    # the attitude engine's std_q* are those of its world-frame σ (tilt x, y, heading) at q:
    # in NED, at the NED quaternion with the east/north tilts swapped
    from scipy.spatial.transform import Rotation

    from fusecli.engines.attitude import quaternion_std

    q = Rotation.from_euler("xyz", [[0.1, -0.4, 0.7], [0.5, 0.2, -2.0]]).as_quat()[:, [3, 0, 1, 2]]
    sig = np.array([[0.01, 0.03, 0.2], [0.02, 0.005, 0.1]])
    extra = {"std_tilt_x": sig[:, 0], "std_tilt_y": sig[:, 1], "std_heading": sig[:, 2]}
    names = ("qw", "qx", "qy", "qz")
    res = _result(names, q.copy(), quaternion=q.copy(), extra=extra)
    res.std[:] = quaternion_std(q, sig)
    out = to_ned(res)
    want = quaternion_std(out.quaternion, sig[:, [1, 0, 2]])
    np.testing.assert_allclose(out.std, want, rtol=1e-12)
    assert not np.allclose(out.std, res.std, rtol=1e-3)
