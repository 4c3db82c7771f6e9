"""The estimate as a ROS 2 MCAP file (``trajectory.mcap``) for Foxglove, RViz (via a bag) and ROS.

==============  =============================  =================================================
topic           message type                   content
==============  =============================  =================================================
/fuse/odom      nav_msgs/msg/Odometry          pose (position, body-to-world orientation) and
                                               twist (in the child frame) with their covariance
/tf             tf2_msgs/msg/TFMessage         ``frame_id`` → ``child_frame_id`` at each stamp
/fuse/fix       sensor_msgs/msg/NavSatFix      the estimated position as latitude/longitude/alt,
                                               only when the ENU origin is known (report.json's
                                               ``enu_reference``) and the state has a position
(inputs)        as in the input                with ``output.mcap_inputs: true``: the input
                                               MCAP / rosbag2 topics copied verbatim (schemas,
                                               encodings, stamps; not /tf, /tf_static), ROS 1
                                               bag topics re-serialised as CDR, other inputs
                                               (CSV, stdin) as ``fuse convert`` writes the
                                               streams fuse read (Imu, NavSatFix …)
==============  =============================  =================================================

The copied inputs are registered first, so reading the file back names their streams as the
input's (acc, gyr, odom, gnss …); the MCAP reader skips the ``/fuse/`` topics unless mapped, so
``fuse run CONFIG trajectory.mcap`` replays the run from the one file.

Frames follow REP 103/105: ``frame_id`` (default ``map``) is the ENU world frame, whatever
``output.frame`` says for the text files; ``child_frame_id`` (default ``base_link``) is the
body (sensor) frame. The estimate is written at ``rate_hz`` (``output.mcap_rate``, 10 Hz by
default; ``null`` writes every estimate); the inputs are copied at their own rate. Measured on a
1 h, 400 Hz AHRS run (1.44 M estimates), CPU time of writing / file size: 10 Hz 0.5 s / 4 MB,
20 Hz 1.0 s / 8 MB, 50 Hz 2.5 s / 20 MB, every estimate 21 s / 156 MB (zstd chunks). The cost
is the mcap writer's ~7 µs per message (its Python record building); the messages themselves
are built column-wise from one serialised template (``mcap_writer._Msgs``).

Covariance: the diagonal the filter reports (RunResult.std), row-major 6×6 over (x, y, z,
rotation about x, y, z of ``frame_id``). The attitude engine's world-frame tilt and heading
error σ fill the rotation block; planar models' heading σ fills rotation about z. The twist
block of a world-frame velocity state is rotated into the child frame (a full 3×3 block,
R^T diag(σ²) R). A quantity the state does not estimate has variance −1 on the diagonal (the
"not provided" marker of sensor_msgs/Imu; e.g. the position of an attitude-only run).

An MCAP metadata record ``fuse`` names the frames, the rate, the ENU origin and the topics.
"""

from __future__ import annotations

import json
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np

from fusecli.io.mcap_writer import (
    RawChannel,
    RawMessages,
    _header,
    _Msgs,
    channels,
    write_channels,
)
from fusecli.log import SensorLog
from fusecli.results import RunResult

TOPICS = {"odom": "/fuse/odom", "tf": "/tf", "fix": "/fuse/fix"}
DEFAULT_RATE_HZ = 10.0  # = config OutputConfig.mcap_rate
#: state names of a position, a world-frame velocity, a speed along the heading, a heading
_POSITIONS = (("px", "py", "pz"), ("x", "y", "z"), ("px", "py"), ("x", "y"))
_VELOCITIES = (("vx", "vy", "vz"), ("vx", "vy"))
_HEADINGS = ("h", "psi", "yaw", "heading")  # fusecli.heading.HEADING_STATES
_NOT_GIVEN = -1.0


def decimate(t_ns: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Indices of the first sample in each 1/rate tick (all samples when rate is None)."""
    if rate_hz is None or len(t_ns) == 0:
        return np.arange(len(t_ns))
    tick = np.floor((t_ns - t_ns[0]) * 1e-9 * rate_hz).astype(np.int64)
    return np.flatnonzero(np.concatenate(([True], np.diff(tick) > 0)))


def _std(result: RunResult, name: str, sel: np.ndarray) -> np.ndarray | None:
    if name in result.state_names:
        return result.std[sel, result.state_names.index(name)]
    if name in result.extra:
        return np.asarray(result.extra[name])[sel]
    return None


def _first(names: tuple[tuple[str, ...], ...], have: tuple[str, ...]) -> tuple[str, ...]:
    return next((c for c in names if all(n in have for n in c)), ())


def _rotmats(q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) body-to-world rotation matrices of (N, 4) w x y z quaternions."""
    w, x, y, z = (q[:, i] for i in range(4))
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], 1)


def _pose_twist(result: RunResult, sel: np.ndarray) -> dict[str, np.ndarray]:
    """Position, orientation, twist and their covariance blocks at the selected samples."""
    n = len(sel)
    names = result.state_names
    pos = np.zeros((n, 3))
    pos_var = np.full((n, 3), _NOT_GIVEN)
    if result.position is not None:
        pos = np.asarray(result.position, float)[sel]
    pcols = _first(_POSITIONS, names)
    for i, c in enumerate(pcols):
        pos_var[:, i] = result.std[sel, names.index(c)] ** 2
    pos_var[~np.isfinite(pos_var)] = _NOT_GIVEN
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    if result.quaternion is not None:
        q = np.asarray(result.quaternion, float)[sel]
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    rot_var = np.full((n, 3), _NOT_GIVEN)
    tilt = [_std(result, k, sel) for k in ("std_tilt_x", "std_tilt_y", "std_heading")]
    if all(s is not None for s in tilt):
        rot_var[:] = np.column_stack(tilt) ** 2
    else:
        head = next((h for h in _HEADINGS if h in names), None)
        if head is not None:
            rot_var[:, 2] = result.std[sel, names.index(head)] ** 2
    R = _rotmats(q)
    lin = np.zeros((n, 3))
    lin_cov = np.zeros((n, 3, 3))
    lin_cov[:, [0, 1, 2], [0, 1, 2]] = _NOT_GIVEN
    vcols = _first(_VELOCITIES, names)
    if vcols:
        v = np.zeros((n, 3))
        var = np.zeros((n, 3))
        for i, c in enumerate(vcols):
            v[:, i] = result.x[sel, names.index(c)]
            var[:, i] = result.std[sel, names.index(c)] ** 2
        lin = np.einsum("nji,nj->ni", R, v)  # world → body: Rᵀ v
        lin_cov = np.einsum("nki,nk,nkj->nij", R, var, R)  # Rᵀ diag(σ²) R
        if len(vcols) == 2:  # planar: vertical velocity not estimated
            lin_cov[:, 2, :] = lin_cov[:, :, 2] = 0.0
            lin_cov[:, 2, 2] = _NOT_GIVEN
    elif "v" in names:
        lin[:, 0] = result.x[sel, names.index("v")]
        lin_cov[:, 0, 0] = result.std[sel, names.index("v")] ** 2
    ang = np.zeros((n, 3))
    ang_var = np.full((n, 3), _NOT_GIVEN)
    rates = ("omega_x", "omega_y", "omega_z")
    if all(r in names for r in rates):
        for i, r in enumerate(rates):
            ang[:, i] = result.x[sel, names.index(r)]
            ang_var[:, i] = result.std[sel, names.index(r)] ** 2
    elif "omega" in names:  # planar yaw rate: body z = world z
        ang[:, 2] = result.x[sel, names.index("omega")]
        ang_var[:, 2] = result.std[sel, names.index("omega")] ** 2
    for v in (rot_var, ang_var, lin_cov):  # a std the file lacks (NaN): not given
        v[~np.isfinite(v)] = _NOT_GIVEN
    return {"pos": pos, "pos_var": pos_var, "q": q, "rot_var": rot_var, "lin": lin,
            "lin_cov": lin_cov, "ang": ang, "ang_var": ang_var, "has_pos": np.array(
                result.position is not None), "pos_dims": np.array(len(pcols))}


def _stamps(m: _Msgs, t_ns: np.ndarray, prefix: str = "") -> None:
    sec, nsec = np.divmod(np.asarray(t_ns, np.int64), 1_000_000_000)
    m.set(f"{prefix}header.stamp.sec", sec)
    m.set(f"{prefix}header.stamp.nanosec", nsec)


def _odometry(t: np.ndarray, d: dict[str, np.ndarray], frame: str, child: str) -> _Msgs:
    m = _Msgs("nav_msgs/msg/Odometry", len(t), {"header": _header(frame),
                                                "child_frame_id": child})
    _stamps(m, t)
    for i, c in enumerate("xyz"):
        m.set(f"pose.pose.position.{c}", d["pos"][:, i])
        m.set("pose.covariance", d["pos_var"][:, i], 7 * i)
        m.set("pose.covariance", d["rot_var"][:, i], 21 + 7 * i)
        m.set(f"twist.twist.linear.{c}", d["lin"][:, i])
        m.set(f"twist.twist.angular.{c}", d["ang"][:, i])
        m.set("twist.covariance", d["ang_var"][:, i], 21 + 7 * i)
        for j in range(3):
            m.set("twist.covariance", d["lin_cov"][:, i, j], 6 * i + j)
    for i, c in enumerate("wxyz"):
        m.set(f"pose.pose.orientation.{c}", d["q"][:, i])
    return m


def _tf(t: np.ndarray, d: dict[str, np.ndarray], frame: str, child: str) -> _Msgs:
    m = _Msgs("tf2_msgs/msg/TFMessage", len(t), {"transforms": [{
        "header": _header(frame), "child_frame_id": child,
        "transform": {"rotation": {"w": 1.0}}}]})
    _stamps(m, t, "transforms[0].")
    for i, c in enumerate("xyz"):
        m.set(f"transforms[0].transform.translation.{c}", d["pos"][:, i])
    for i, c in enumerate("wxyz"):
        m.set(f"transforms[0].transform.rotation.{c}", d["q"][:, i])
    return m


def _navsatfix(t: np.ndarray, d: dict[str, np.ndarray], ref: dict[str, Any], child: str
               ) -> _Msgs:
    from fusecli.models.sensors.gnss import LocalENU

    enu = LocalENU(float(ref["lat_deg"]), float(ref["lon_deg"]), float(ref.get("alt_m") or 0.0))
    lat, lon, alt = enu.to_lla(d["pos"])
    var = d["pos_var"]
    known = bool((var >= 0).all())
    m = _Msgs("sensor_msgs/msg/NavSatFix", len(t), {
        "header": _header(child), "status": {"status": 0, "service": 1},
        "position_covariance_type": 2 if known else 0})  # DIAGONAL_KNOWN, else UNKNOWN
    _stamps(m, t)
    m.set("latitude", lat)
    m.set("longitude", lon)
    m.set("altitude", alt)
    for i in range(3):  # East, North, Up
        m.set("position_covariance", np.where(var[:, i] >= 0, var[:, i], 0.0), 4 * i)
    return m


def write_trajectory_mcap(result: RunResult, path: str | Path, *, frame_id: str = "map",
                          child_frame_id: str = "base_link",
                          rate_hz: float | None = DEFAULT_RATE_HZ, inputs: bool = False,
                          enu_reference: dict[str, Any] | None = None,
                          compression: str = "zstd") -> dict[str, int]:
    """Write the estimate (Odometry, /tf, NavSatFix) and optionally the inputs to an MCAP file.

    Not atomic by itself: ``fuse run`` hands it a staged path (``fusecli.io.staging``), ``fuse
    convert`` an ``atomic_path``. Returns the message count per topic.
    """
    sel = decimate(result.t_ns, rate_hz)
    t = np.asarray(result.t_ns, np.int64)[sel]
    d = _pose_twist(result, sel)
    chans: list[tuple[str, np.ndarray, _Msgs]] = []
    raw: list[tuple[list[RawChannel], RawMessages]] = []
    with ExitStack() as stack:
        if inputs and result.raw is not None:
            copied = _copy_sources(result.raw.sources, stack)
            if copied is not None:
                raw = copied
            else:  # CSV, stdin …: the streams as fuse read them
                skipped: list[str] = []
                chans.extend(channels(result.raw, {}, lenient=True, skipped_out=skipped))
                if skipped:  # e.g. local x/y/z GNSS: no ROS 2 type fuse reads back
                    result.warnings.append(
                        "trajectory.mcap: input streams without a ROS 2 message type not "
                        f"copied ({', '.join(skipped)}): the file does not replay the run")
        if len(t):
            chans.append((TOPICS["odom"], t, _odometry(t, d, frame_id, child_frame_id)))
            chans.append((TOPICS["tf"], t, _tf(t, d, frame_id, child_frame_id)))
            if enu_reference and result.position is not None:
                chans.append((TOPICS["fix"], t, _navsatfix(t, d, enu_reference,
                                                           child_frame_id)))
        if not chans and not raw:
            raise ValueError("the result has no samples to write")
        counts = _write(path, chans, raw, compression, _meta(
            frame_id, child_frame_id, rate_hz, enu_reference, chans, raw))
    return counts


def _meta(frame_id: str, child_frame_id: str, rate_hz: float | None,
          enu_reference: dict[str, Any] | None, chans: list, raw: list) -> dict[str, str]:
    """The ``fuse`` metadata record: frames, rate, origin, topics."""
    topics = {topic: m.msgtype for topic, _, m in chans}
    for rc, _ in raw:
        topics.update({c.topic: c.schema_name for c in rc})
    return {"frame_id": frame_id, "child_frame_id": child_frame_id,
            "world": "ENU (REP 103)", "orientation": "body-to-world",
            "rate_hz": "every estimate" if rate_hz is None else f"{rate_hz:g}",
            "topics": json.dumps(topics), "enu_reference": json.dumps(enu_reference or None),
            "not_estimated": "variance -1 on the covariance diagonal"}


def _write(path: str | Path, chans: list, raw: list, compression: str,
           meta: dict[str, str]) -> dict[str, int]:
    """Write the file; the message count per topic."""
    counted: list[tuple[list[RawChannel], RawMessages]] = []
    tally: dict[str, int] = {}
    for rc, msgs in raw:
        counted.append((rc, _counting(rc, msgs, tally)))
    write_channels(path, chans, compression=compression, metadata={"fuse": meta}, raw=counted)
    counts = dict(tally)
    for topic, stamps, _ in chans:
        counts[topic] = counts.get(topic, 0) + len(stamps)
    return counts


def _counting(rc: list[RawChannel], msgs: RawMessages, tally: dict[str, int]) -> RawMessages:
    for m in msgs:
        topic = rc[m[2]].topic
        tally[topic] = tally.get(topic, 0) + 1
        yield m


#: input topics never copied: a second transform tree would fight the estimate's /tf
_NOT_COPIED = {"/tf", "/tf_static", *TOPICS.values()}


def _copy_sources(sources: list[str], stack: ExitStack
                  ) -> list[tuple[list[RawChannel], RawMessages]] | None:
    """Verbatim copies of the input files' topics (MCAP files, rosbag2 bags), or None when an
    input is something else (then the streams are written as ROS 2 messages instead)."""
    out = []
    for src in sources:
        p = Path(src)
        if not p.exists():
            return None
        if p.is_file() and p.suffix.lower() == ".mcap":
            copied = _mcap_source(p, stack)
        elif p.is_dir() or p.suffix.lower() == ".db3":
            copied = _rosbag2_source(p, stack)
        elif p.is_file() and p.suffix.lower() == ".bag":
            copied = _rosbag1_source(p, stack)
        else:
            copied = None
        if copied is None:
            return None
        out.append(copied)
    return out or None


def _mcap_source(p: Path, stack: ExitStack) -> tuple[list[RawChannel], RawMessages] | None:
    from mcap.reader import make_reader

    f = stack.enter_context(p.open("rb"))
    try:
        reader = make_reader(f)
        summary = reader.get_summary()
    except Exception:  # no summary (a cut file): not copied verbatim
        return None
    if summary is None:
        return None
    chans, index = [], {}
    for ch in summary.channels.values():
        if ch.topic in _NOT_COPIED:
            continue
        sc = summary.schemas.get(ch.schema_id)
        index[ch.id] = len(chans)
        chans.append(RawChannel(ch.topic, ch.message_encoding, sc.name if sc else "",
                                sc.encoding if sc else "", bytes(sc.data) if sc else b"",
                                dict(ch.metadata)))

    def messages() -> RawMessages:
        for _, ch, msg in reader.iter_messages(log_time_order=True):
            i = index.get(ch.id)
            if i is not None:
                yield msg.log_time, msg.publish_time, i, bytes(msg.data)

    return chans, messages()


def _rosbag2_source(p: Path, stack: ExitStack) -> tuple[list[RawChannel], RawMessages] | None:
    from fusecli.io.bag_reader import _msgdef, bag_kind

    if bag_kind(p) != "ros2":
        return None
    from rosbags.rosbag2 import Reader

    bag = stack.enter_context(Reader(p))
    chans, index, stores = [], {}, {}
    for conn in bag.connections:
        if conn.topic in _NOT_COPIED:
            continue
        enc, text = _msgdef(conn, "ros2", stores)
        index[conn.id] = len(chans)
        chans.append(RawChannel(conn.topic, "cdr", conn.msgtype, enc, text.encode(),
                                {"offered_qos_profiles": ""}))
    wanted = [c for c in bag.connections if c.id in index]

    def messages() -> RawMessages:
        for conn, t, data in bag.messages(connections=wanted):
            yield t, t, index[conn.id], bytes(data)

    return chans, messages()


def trajectory_from_log(log: SensorLog) -> RunResult | None:
    """A RunResult from a trajectory.csv read as a log (``fuse convert trajectory.csv -o x.mcap``).

    A trajectory table has single-column streams named after states (``qw qx qy qz``, ``px py``
    or ``x y`` …) on one time axis, plus the ``std`` stream of their ``std_`` columns. None for
    anything else (a sensor log).
    """
    states = [(k, s) for k, s in log.items() if k != "std"]
    if not states or any(s.components != (k,) for k, s in states):
        return None
    names = tuple(k for k, _ in states)
    has_q = all(c in names for c in ("qw", "qx", "qy", "qz"))
    pcols = _first(_POSITIONS, names)
    if not has_q and not pcols:
        return None
    t = states[0][1].t_ns
    if any(len(s) != len(t) or not np.array_equal(s.t_ns, t) for _, s in states):
        return None
    x = np.column_stack([s.values[:, 0] for _, s in states])
    std = np.full_like(x, np.nan)
    extra: dict[str, np.ndarray] = {}
    if "std" in log and np.array_equal(log["std"].t_ns, t):
        sd = log["std"]
        for j, c in enumerate(sd.components):
            if c in names:
                std[:, names.index(c)] = sd.values[:, j]
            else:
                extra[f"std_{c}"] = sd.values[:, j]
    if has_q:
        quat = x[:, [names.index(c) for c in ("qw", "qx", "qy", "qz")]]
    else:  # Euler or planar states: the quaternion fuse run writes for them
        from fusecli.heading import state_orientation

        quat = state_orientation({n: x[:, i] for i, n in enumerate(names)})
    pos = None
    if pcols:
        pos = np.column_stack([x[:, names.index(c)] for c in pcols]
                              + [np.zeros(len(t))] * (3 - len(pcols)))
    return RunResult(t_ns=t, state_names=names, x=x, std=std, quaternion=quat, position=pos,
                     extra=extra)


def _rosbag1_source(p: Path, stack: ExitStack) -> tuple[list[RawChannel], RawMessages] | None:
    """A ROS 1 bag's topics re-serialised as CDR (rosbags: ROS 1 → message → CDR, ~50–90 µs a
    message), each with the ros2msg text of its own definition (std_msgs/Header keeps seq)."""
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from fusecli.io.bag_reader import bag_kind

    if bag_kind(p) != "ros1":
        return None
    bag = stack.enter_context(Reader(p))
    ts = get_typestore(Stores.ROS1_NOETIC)
    types: dict = {}
    for conn in bag.connections:
        data = getattr(conn.msgdef, "data", "")
        if data:
            types.update(get_types_from_msg(data, conn.msgtype))
    ts.register(types)
    chans, index = [], {}
    for conn in bag.connections:
        if conn.topic in _NOT_COPIED:
            continue
        try:
            text, _ = ts.generate_msgdef(conn.msgtype, ros_version=2)
        except Exception:  # a type without a definition: not copied
            continue
        index[conn.id] = len(chans)
        chans.append(RawChannel(conn.topic, "cdr", conn.msgtype, "ros2msg", text.encode(),
                                {"offered_qos_profiles": ""}))
    wanted = [c for c in bag.connections if c.id in index]

    def messages() -> RawMessages:
        for conn, t, data in bag.messages(connections=wanted):
            msg = ts.deserialize_ros1(data, conn.msgtype)
            yield t, t, index[conn.id], bytes(ts.serialize_cdr(msg, conn.msgtype))

    return chans, messages()
