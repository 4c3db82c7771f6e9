"""The sensor log: named, multi-rate streams of timestamped samples in SI units.

A ``SensorLog`` maps stream names to ``Stream`` objects. Conventional names:

========  ====================  ==========================================================
name      unit                  components
========  ====================  ==========================================================
acc       m/s^2                 x y z (body frame = sensor axes)
gyr       rad/s                 x y z
mag       uT                    x y z
wheels    rad/s                 one per wheel, by name (e.g. fl fr rl rr); angular speeds
speed     m/s                   v
gnss      deg / m               lat lon [alt]  or  x y z (local ENU, metres)
odom      m, rad, m/s, rad/s    a peer's odometry: x y z qw qx qy qz vx vy vz wx wy wz
ori       1                     w x y z (unit quaternion, Hamilton, scalar first)
========  ====================  ==========================================================

Every stream has int64 nanosecond stamps ``t_ns`` of shape (N,), strictly increasing, and float64
``values`` of shape (N, k). Arrays are read-only: nothing downstream mutates a log.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np

from fusecli.errors import InputError

#: Default unit and components of the conventional stream names.
STREAM_DEFAULTS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "acc": ("m/s^2", ("x", "y", "z")),
    "gyr": ("rad/s", ("x", "y", "z")),
    "mag": ("uT", ("x", "y", "z")),
    "wheels": ("rad/s", None),
    "speed": ("m/s", ("v",)),
    "gnss": ("deg", ("lat", "lon", "alt")),
    "odom": ("mixed", None),
    "ori": ("1", ("w", "x", "y", "z")),
}


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Stream:
    """One sensor's samples: stamps (N,) int64 ns, values (N, k) float64, named components."""

    t_ns: np.ndarray
    values: np.ndarray
    components: tuple[str, ...]
    unit: str
    frame: str = "body"
    #: what the reader repaired: counts of "nonfinite", "out_of_order", "duplicates" dropped
    repairs: dict[str, int] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        t = np.ascontiguousarray(self.t_ns, dtype=np.int64)
        v = np.ascontiguousarray(self.values, dtype=np.float64)
        if v.ndim == 1:
            v = v.reshape(-1, 1)
        if t.ndim != 1 or v.ndim != 2 or v.shape[0] != t.shape[0]:
            raise ValueError(f"stream shapes disagree: t {t.shape}, values {v.shape}")
        if v.shape[1] != len(self.components):
            raise ValueError(f"{v.shape[1]} value columns but components {self.components}")
        object.__setattr__(self, "t_ns", _readonly(t))
        object.__setattr__(self, "values", _readonly(v))
        object.__setattr__(self, "components", tuple(self.components))

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def duration_s(self) -> float:
        """Time from first to last sample in seconds (0 for fewer than two samples)."""
        return float(self.t_ns[-1] - self.t_ns[0]) * 1e-9 if len(self) > 1 else 0.0

    @property
    def median_dt_s(self) -> float:
        """Median sample step in seconds (NaN for fewer than two samples)."""
        if len(self) < 2:
            return float("nan")
        return float(np.median(np.diff(self.t_ns))) * 1e-9

    def column(self, name: str) -> np.ndarray:
        """Values of one component by name."""
        try:
            return self.values[:, self.components.index(name)]
        except ValueError:
            raise KeyError(f"no component {name!r}; components are {self.components}") from None

    def between(self, t0_ns: int, t1_ns: int) -> Stream:
        """The samples with t0_ns <= t < t1_ns."""
        i0, i1 = np.searchsorted(self.t_ns, [t0_ns, t1_ns])
        return Stream(self.t_ns[i0:i1], self.values[i0:i1], self.components, self.unit, self.frame)

    def replace(self, **changes: object) -> Stream:
        """A copy with some fields changed (e.g. calibrated values)."""
        fields = {"t_ns": self.t_ns, "values": self.values, "components": self.components,
                  "unit": self.unit, "frame": self.frame, "repairs": self.repairs}
        fields.update(changes)
        return Stream(**fields)  # type: ignore[arg-type]


@dataclass
class SensorLog:
    """Named streams read from one or more files, with the warnings raised while reading."""

    streams: dict[str, Stream] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    meta: dict[str, object] = field(default_factory=dict)

    def __getitem__(self, name: str) -> Stream:
        try:
            return self.streams[name]
        except KeyError:
            have = ", ".join(self.streams) or "none"
            raise InputError(
                f"the log has no stream {name!r} (streams: {have})",
                where=", ".join(self.sources) or None,
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.streams

    def __iter__(self) -> Iterator[str]:
        return iter(self.streams)

    def __len__(self) -> int:
        return len(self.streams)

    def items(self) -> Iterator[tuple[str, Stream]]:
        """Iterate (name, stream) pairs."""
        return iter(self.streams.items())

    @property
    def t_start_ns(self) -> int:
        """Earliest stamp over all streams."""
        return min(int(s.t_ns[0]) for s in self.streams.values() if len(s))

    @property
    def t_end_ns(self) -> int:
        """Latest stamp over all streams."""
        return max(int(s.t_ns[-1]) for s in self.streams.values() if len(s))

    def add(self, name: str, stream: Stream, *, source: str = "") -> None:
        """Add a stream; a name already present is an InputError."""
        if name in self.streams:
            raise InputError(
                f"stream {name!r} comes from more than one file or mapping entry",
                where=source or None,
                hint="map each sensor from one file only",
            )
        self.streams[name] = stream

    def merge(self, other: SensorLog) -> None:
        """Add all streams, sources and warnings of another log."""
        for name, stream in other.items():
            self.add(name, stream, source=", ".join(other.sources))
        self.sources.extend(other.sources)
        self.warnings.extend(other.warnings)
        self.meta.update(other.meta)


def make_stream(
    name: str,
    t_ns: np.ndarray,
    values: np.ndarray,
    components: Sequence[str],
    unit: str,
    *,
    frame: str = "body",
    source: str = "",
    warnings: list[str] | None = None,
) -> Stream:
    """Build a clean stream: rows with non-finite values dropped, stamps sorted, duplicates dropped.

    Each repair is counted in a warning appended to ``warnings`` (naming source and stream), so
    nothing is dropped silently. Of rows sharing a stamp the first (in file order) is kept.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 1:
        v = v.reshape(-1, 1)
    notes: list[str] = []
    repairs: dict[str, int] = {}
    finite = np.isfinite(v).all(axis=1)
    if not finite.all():
        repairs["nonfinite"] = int((~finite).sum())
        notes.append(f"{repairs['nonfinite']} samples with NaN/inf values dropped")
        t, v = t[finite], v[finite]
    if t.size > 1:
        steps = np.diff(t)
        if (steps < 0).any():
            repairs["out_of_order"] = int((steps < 0).sum())
            notes.append(f"{repairs['out_of_order']} out-of-order stamps sorted")
            order = np.argsort(t, kind="stable")
            t, v = t[order], v[order]
            steps = np.diff(t)
        dup = steps == 0
        if dup.any():
            repairs["duplicates"] = int(dup.sum())
            notes.append(f"{repairs['duplicates']} samples with duplicate stamps dropped")
            keep = np.concatenate(([True], ~dup))
            t, v = t[keep], v[keep]
    if notes and warnings is not None:
        prefix = f"{source}: " if source else ""
        warnings.append(f"{prefix}stream {name!r}: " + "; ".join(notes))
    return Stream(t, v, tuple(components), unit, frame, repairs)
