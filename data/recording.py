"""The `Recording`: one trial of one robot at one pose, as immutable arrays.

Units and conventions (docs/architecture.md, "Data model"):

- ``t`` seconds from the start of the recording, strictly increasing. It is held
  at 1 ns resolution (ROS time), so that it round-trips bit-exactly through the
  nanosecond stamps of an MCAP file.
- joint signals are ``(N, n)`` arrays: ``q`` rad, ``dq`` rad/s, ``tau_J`` the
  measured link-side torque in Nm (gravity included), ``tau_ext`` the robot's own
  filtered external-torque estimate with Franka's sign (it moves *with* tau_J:
  about tau_J minus the model torque).
- labels: ``contact`` 0/1 per sample, ``gesture`` per sample with the fixed map
  `GESTURES` (0 NC, 1 ST, 2 P, 3 G, 4 DT).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactbench.data.errors import RecordingError, UnknownRobotError
from contactbench.data.robots import DEFAULT_ROBOT, ROBOTS

#: Gesture class ids, fixed across the toolkit (Song et al. 2025 use NC, ST, P, G; DT is extra).
GESTURES: dict[int, str] = {0: "NC", 1: "ST", 2: "P", 3: "G", 4: "DT"}
GESTURE_IDS: dict[str, int] = {name: gid for gid, name in GESTURES.items()}

JOINT_SIGNALS = ("q", "dq", "q_d", "dq_d", "tau_J", "tau_J_d", "tau_ext")
REQUIRED_SIGNALS = ("q", "dq", "tau_J")
#: Magnitude bounds of the joint signals (`signal_bounds`): positions within the robot table's limits widened by
#: POSITION_MARGIN rad on each side (a continuous joint may be logged one turn beyond +-2 pi), velocities and
#: torques within LIMIT_FACTOR times the table's velocity and torque limits (filtering and estimation overshoot
#: the limits; ten times never happens on a working robot). A robot given by URDF only: |value| <= SIGNAL_BOUND.
POSITION_MARGIN = 2 * np.pi
LIMIT_FACTOR = 10.0
SIGNAL_BOUND = 1e6


@dataclass(frozen=True)
class RecordingMeta:
    """Where a recording comes from and what robot made it.

    Parameters
    ----------
    name : str
        Short identifier, unique within a dataset (e.g. ``"a4"``, ``"pose2-gestures-003"``).
    robot : str
        Robot name; a key of the robot table (`contactbench.data.robots.ROBOTS`) unless ``urdf`` is given.
    urdf : str or None
        Path of the robot's URDF when it is not a built-in robot.
    hand : bool or None
        Whether the Franka hand is mounted (``None`` when unknown).
    payload_kg : float
        Extra payload at the flange in kg, beyond the hand.
    pose : str or None
        Pose id; protocols split by it (``"1"`` .. ``"4"`` in the simulated data).
    source : str
        ``"sim"``, ``"real"`` or the path a file was imported from.
    trial : str or None
        Trial id within the pose.
    seed : int or None
        Seed of a simulated recording.
    fs : float or None
        Nominal sample rate in Hz; the median of 1/dt when ``None``.
    extra : dict
        Anything else (JSON-serialisable), e.g. the touched link of a real trial.
    """

    name: str
    robot: str = DEFAULT_ROBOT
    urdf: str | None = None
    hand: bool | None = None
    payload_kg: float = 0.0
    pose: str | None = None
    source: str = ""
    trial: str | None = None
    seed: int | None = None
    fs: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict, JSON-serialisable."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RecordingMeta:
        """Inverse of `to_dict`; unknown keys go to ``extra``. Every field is checked (metadata comes from files).

        Raises
        ------
        RecordingError
            A field of the wrong type or out of range, named.
        """
        if not isinstance(values, dict):
            raise RecordingError(f"recording metadata must be a JSON object, got {type(values).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        known = {k: v for k, v in values.items() if k in names}
        extra = known.pop("extra", None) or {}
        if not isinstance(extra, dict):
            raise RecordingError(f"recording metadata field 'extra' must be an object, got {type(extra).__name__}")
        extra = {**extra, **{k: v for k, v in values.items() if k not in names}}
        _check_meta(known, extra)
        return cls(**known, extra=extra)

    def to_json(self) -> str:
        """Compact JSON text (stored in the MCAP metadata record)."""
        return json.dumps(self.to_dict(), sort_keys=True)


def _check_meta(known: dict[str, Any], extra: dict[str, Any]) -> None:
    """Types and ranges of metadata read from a file."""
    import math

    def bad(key: str, what: str) -> RecordingError:
        return RecordingError(f"recording metadata key {key!r} {what}, got {known.get(key, extra.get(key))!r}"[:300])

    if not isinstance(known.get("name"), str) or not known["name"].strip():
        raise bad("name", "must be a non-empty string")
    for key in ("robot", "source"):
        if key in known and not isinstance(known[key], str):
            raise bad(key, "must be a string")
    for key in ("urdf", "pose", "trial"):
        if known.get(key) is not None and not isinstance(known[key], str):
            raise bad(key, "must be a string or null")
    if known.get("hand") not in (None, True, False):
        raise bad("hand", "must be true, false or null")
    for key, low in (("payload_kg", 0.0), ("fs", 0.0)):
        value = known.get(key)
        if value is None and key == "fs":
            continue
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value < low or (key == "fs" and value == 0):
            raise bad(key, "must be a finite number" + (" > 0" if key == "fs" else " >= 0"))
    if known.get("seed") is not None and (isinstance(known["seed"], bool) or not isinstance(known["seed"], int)):
        raise bad("seed", "must be a whole number or null")
    start = extra.get("start_time_ns", 0)
    if isinstance(start, bool) or not isinstance(start, int) or not 0 <= start < 2**63 // 2:
        raise bad("start_time_ns", "must be a whole number of nanoseconds in [0, 2^62)")
    names = extra.get("joint_names")
    if names is not None and (not isinstance(names, list) or not all(isinstance(n, str) for n in names)):
        raise bad("joint_names", "must be a list of strings")


@dataclass(frozen=True)
class Truth:
    """Simulator ground truth, one row per sample.

    Parameters
    ----------
    tau_ext : ndarray, shape (N, n)
        True external joint torque in Nm, De Luca sign (torque applied *to* the robot).
    link : ndarray of int, shape (N,)
        Index of the contacted link (1..7, 8 for the hand), 0 when free.
    force : ndarray, shape (N, 3)
        Applied net contact force in the base frame, N.
    """

    tau_ext: np.ndarray
    link: np.ndarray
    force: np.ndarray


@dataclass(frozen=True)
class Sample:
    """One time step of a recording, as a streaming detector receives it."""

    t: float
    q: np.ndarray
    dq: np.ndarray
    tau_J: np.ndarray
    q_d: np.ndarray | None = None
    dq_d: np.ndarray | None = None
    tau_J_d: np.ndarray | None = None
    tau_ext: np.ndarray | None = None


def signal_bounds(robot: str, signal: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(lowest, highest) value per joint a joint signal may hold on a robot of the table (None: not in the table).

    Positions (``q``, ``q_d``, rad): the joint limits widened by `POSITION_MARGIN`; velocities (``dq``, ``dq_d``,
    rad/s) and torques (``tau_J``, ``tau_J_d``, ``tau_ext``, Nm): +- `LIMIT_FACTOR` times the table's limits.
    """
    spec = ROBOTS.get(robot)
    if spec is None:
        return None
    if signal in ("q", "q_d"):
        return np.asarray(spec.lower) - POSITION_MARGIN, np.asarray(spec.upper) + POSITION_MARGIN
    limit = spec.velocity_limit if signal in ("dq", "dq_d") else spec.torque_limit
    if not limit:
        return None
    high = LIMIT_FACTOR * np.asarray(limit, dtype=np.float64)
    return -high, high


def safe_name(text: str, *, fallback: str = "recording") -> str:
    """A name that is one printable path component: characters other than letters, digits and ``._+-``
    become ``_``, leading dots are dropped, at most 100 characters (recording names become file names)."""
    cleaned = "".join(c if (c.isascii() and c.isalnum()) or c in "._+-" else "_" for c in str(text)).lstrip(".")
    return cleaned[:100] or fallback


def quantize_time(t: np.ndarray) -> np.ndarray:
    """Round seconds to whole nanoseconds (the resolution of ROS and MCAP stamps)."""
    return np.round(np.asarray(t, dtype=np.float64) * 1e9) / 1e9


#: Set while a reader builds recordings from arrays it decoded and keeps no other use of (`adopting`).
_ADOPTING: ContextVar[bool] = ContextVar("adopting", default=False)


@contextmanager
def adopting() -> Iterator[None]:
    """Recordings constructed inside keep C-ordered arrays of the right type as read-only views instead of
    copies: for readers that decoded the arrays themselves and drop them afterwards (a long bag's arrays
    are then in memory once, not twice). Nothing else may write to the arrays afterwards."""
    token = _ADOPTING.set(True)
    try:
        yield
    finally:
        _ADOPTING.reset(token)


def _frozen(values: Any, dtype: Any) -> np.ndarray:
    if _ADOPTING.get() and isinstance(values, np.ndarray) and values.dtype == dtype and values.flags.c_contiguous:
        array = values.view()
    else:
        array = np.array(values, dtype=dtype, copy=True, order="C")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Recording:
    """One trial: time, joint signals, optional labels, optional sim truth, metadata.

    Construction validates everything; a violation raises `RecordingError` naming
    the recording and the field. Arrays are copied and made read-only.

    Parameters
    ----------
    t : array_like, shape (N,)
        Seconds from the start, strictly increasing (kept at 1 ns resolution).
    q, dq, tau_J : array_like, shape (N, n)
        Measured joint position (rad), velocity (rad/s), link-side torque (Nm).
    q_d, dq_d, tau_J_d : array_like, shape (N, n), optional
        Desired position, velocity and torque (Franka: tau_J_d excludes gravity).
        Absent when the log does not hold them; never invented.
    tau_ext : array_like, shape (N, n), optional
        The robot's own external torque estimate, Franka sign.
    contact : array_like of {0, 1}, shape (N,), optional
        Ground-truth contact per sample.
    gesture : array_like of int, shape (N,), optional
        Ground-truth gesture per sample (`GESTURES`); 0 exactly where ``contact`` is 0.
    truth : Truth, optional
        Simulator ground truth.
    meta : RecordingMeta
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau_J: np.ndarray
    meta: RecordingMeta
    q_d: np.ndarray | None = None
    dq_d: np.ndarray | None = None
    tau_J_d: np.ndarray | None = None
    tau_ext: np.ndarray | None = None
    contact: np.ndarray | None = None
    gesture: np.ndarray | None = None
    truth: Truth | None = None

    def __post_init__(self) -> None:
        name = self.meta.name
        if self.meta.robot not in ROBOTS and not self.meta.urdf:
            raise UnknownRobotError(
                f"recording {name!r}: unknown robot {self.meta.robot!r} "
                f"(known: {', '.join(sorted(ROBOTS))}; otherwise give meta.urdf)"
            )
        t = np.asarray(self.t, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise RecordingError(f"recording {name!r}: field 't' must be 1-D with >= 2 samples, got shape {t.shape}")
        if not np.all(np.isfinite(t)):
            raise RecordingError(f"recording {name!r}: field 't' holds non-finite values")
        t = quantize_time(t)
        steps = np.diff(t)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0)) + 1
            raise RecordingError(
                f"recording {name!r}: field 't' is not strictly increasing at sample {k} "
                f"({t[k - 1]!r} s then {t[k]!r} s)"
            )
        object.__setattr__(self, "t", _frozen(t, np.float64))
        n_samples = t.size
        expected_joints = ROBOTS[self.meta.robot].n_joints if self.meta.robot in ROBOTS else None
        n_joints = None
        for signal in JOINT_SIGNALS:
            values = getattr(self, signal)
            if values is None:
                if signal in REQUIRED_SIGNALS:
                    raise RecordingError(f"recording {name!r}: field {signal!r} is required")
                continue
            array = np.asarray(values, dtype=np.float64)
            if array.ndim != 2 or array.shape[0] != n_samples:
                raise RecordingError(
                    f"recording {name!r}: field {signal!r} must have shape ({n_samples}, n_joints), got {array.shape}"
                )
            if n_joints is None:
                n_joints = array.shape[1]
                if expected_joints is not None and n_joints != expected_joints and not self.meta.urdf:
                    raise RecordingError(
                        f"recording {name!r}: field {signal!r} has {n_joints} joints, "
                        f"robot {self.meta.robot!r} has {expected_joints}"
                    )
            elif array.shape[1] != n_joints:
                raise RecordingError(
                    f"recording {name!r}: field {signal!r} has {array.shape[1]} joints, 'q' has {n_joints}"
                )
            if not np.all(np.isfinite(array)):
                bad = np.argwhere(~np.isfinite(array))[0]
                raise RecordingError(
                    f"recording {name!r}: field {signal!r} holds a non-finite value at sample {bad[0]}, "
                    f"joint {bad[1] + 1}"
                )
            self._check_magnitude(signal, array)
            object.__setattr__(self, signal, _frozen(array, np.float64))
        if (self.q_d is None) != (self.dq_d is None):
            raise RecordingError(f"recording {name!r}: fields 'q_d' and 'dq_d' must be given together")
        self._check_labels(n_samples)
        self._check_truth(n_samples, n_joints)

    def _check_magnitude(self, signal: str, array: np.ndarray) -> None:
        """Refuse a joint signal beyond what the robot can do (`signal_bounds`; 1e308 is no torque)."""
        bounds = signal_bounds(self.meta.robot, signal) if not self.meta.urdf else None
        if bounds is not None and bounds[0].size == array.shape[1]:
            low, high = bounds
        else:
            low, high = np.full(array.shape[1], -SIGNAL_BOUND), np.full(array.shape[1], SIGNAL_BOUND)
        outside = (array < low) | (array > high)
        if np.any(outside):
            k, j = np.argwhere(outside)[0]
            raise RecordingError(
                f"recording {self.meta.name!r}: field {signal!r} is {array[k, j]:.6g} at sample {k}, joint {j + 1}, "
                f"beyond what robot {self.meta.robot!r} allows ({low[j]:.4g} to {high[j]:.4g})"
            )

    def _check_labels(self, n_samples: int) -> None:
        name = self.meta.name
        for label in ("contact", "gesture"):
            values = getattr(self, label)
            if values is None:
                continue
            array = np.asarray(values)
            if array.shape != (n_samples,):
                raise RecordingError(
                    f"recording {name!r}: field {label!r} must have shape ({n_samples},), got {array.shape}"
                )
            if not np.issubdtype(array.dtype, np.number) and array.dtype != bool:
                raise RecordingError(f"recording {name!r}: field {label!r} must be numeric, got {array.dtype}")
            if np.issubdtype(array.dtype, np.floating) and not np.all(np.isfinite(array)):
                raise RecordingError(f"recording {name!r}: field {label!r} holds non-finite values")
            if np.any(array != np.round(array)):
                raise RecordingError(f"recording {name!r}: field {label!r} must hold whole numbers")
            allowed = (0, 1) if label == "contact" else tuple(GESTURES)
            bad = ~np.isin(array, allowed)
            if np.any(bad):
                k = int(np.argmax(bad))
                raise RecordingError(
                    f"recording {name!r}: field {label!r} has value {array[k]!r} at sample {k} (allowed {allowed})"
                )
            object.__setattr__(self, label, _frozen(array, np.uint8 if label == "contact" else np.int8))
        if self.gesture is not None:
            if self.contact is None:
                raise RecordingError(f"recording {name!r}: field 'gesture' needs 'contact' labels too")
            mismatch = (self.gesture != 0) != (self.contact == 1)
            if np.any(mismatch):
                k = int(np.argmax(mismatch))
                raise RecordingError(
                    f"recording {name!r}: field 'gesture' is {int(self.gesture[k])} where 'contact' is "
                    f"{int(self.contact[k])} at sample {k} (gesture 0 NC exactly where contact is 0)"
                )

    def _check_truth(self, n_samples: int, n_joints: int | None) -> None:
        if self.truth is None:
            return
        name = self.meta.name
        shapes = {"tau_ext": (n_samples, n_joints), "link": (n_samples,), "force": (n_samples, 3)}
        values = {}
        for key, shape in shapes.items():
            array = np.asarray(getattr(self.truth, key))
            if array.shape != shape:
                raise RecordingError(
                    f"recording {name!r}: field 'truth.{key}' must have shape {shape}, got {array.shape}"
                )
            if not np.all(np.isfinite(array)):
                raise RecordingError(f"recording {name!r}: field 'truth.{key}' holds non-finite values")
            values[key] = _frozen(array, np.int16 if key == "link" else np.float64)
        object.__setattr__(self, "truth", Truth(**values))

    # ------------------------------------------------------------------ derived
    @property
    def name(self) -> str:
        """The recording's name (``meta.name``)."""
        return self.meta.name

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.size)

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    @property
    def fs(self) -> float:
        """Nominal sample rate in Hz (``meta.fs``, else the median of 1/dt)."""
        if self.meta.fs:
            return float(self.meta.fs)
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample."""
        return float(self.t[-1] - self.t[0])

    @property
    def e(self) -> np.ndarray | None:
        """Position error ``q_d - q`` (rad), or None without desired signals."""
        return None if self.q_d is None else self.q_d - self.q

    @property
    def de(self) -> np.ndarray | None:
        """Velocity error ``dq_d - dq`` (rad/s), or None without desired signals."""
        return None if self.dq_d is None else self.dq_d - self.dq

    @property
    def has_labels(self) -> bool:
        """Whether contact labels are present."""
        return self.contact is not None

    @property
    def has_gestures(self) -> bool:
        """Whether gesture labels other than NC are present."""
        return self.gesture is not None and bool(np.any(self.gesture != 0))

    def contact_events(self) -> list[tuple[int, int]]:
        """Ground-truth contact segments as half-open sample ranges ``[start, stop)``."""
        if self.contact is None:
            return []
        return label_runs(self.contact, value=1)

    def sample(self, k: int) -> Sample:
        """Sample ``k`` as a streaming detector receives it."""
        def row(values: np.ndarray | None) -> np.ndarray | None:
            return None if values is None else values[k]

        return Sample(
            t=float(self.t[k]), q=self.q[k], dq=self.dq[k], tau_J=self.tau_J[k],
            q_d=row(self.q_d), dq_d=row(self.dq_d), tau_J_d=row(self.tau_J_d), tau_ext=row(self.tau_ext),
        )

    def samples(self) -> Iterator[Sample]:
        """All samples in time order."""
        for k in range(self.n_samples):
            yield self.sample(k)

    def slice(self, start: int | None = None, stop: int | None = None) -> Recording:
        """Samples ``[start, stop)`` as a new recording (time kept as is, not re-zeroed)."""
        part = slice(start, stop)

        def cut(values: np.ndarray | None) -> np.ndarray | None:
            return None if values is None else values[part]

        truth = None
        if self.truth is not None:
            truth = Truth(tau_ext=self.truth.tau_ext[part], link=self.truth.link[part], force=self.truth.force[part])
        arrays: dict[str, Any] = {
            name: cut(getattr(self, name)) for name in (*JOINT_SIGNALS, "t", "contact", "gesture")
        }
        return Recording(**arrays, truth=truth, meta=self.meta)

    def to_pandas(self):
        """A pandas DataFrame, one row per sample: ``t`` (s), ``time_ns`` (absolute stamp), each signal per
        joint as ``<signal>_<k>`` (k = 1..n), ``contact`` and ``gesture`` where labelled, sim truth as
        ``truth_tau_ext_<k>``, ``truth_link``, ``truth_force_x/y/z``. `from_pandas` reads it back."""
        import pandas as pd

        return pd.DataFrame(self.table_columns())

    def table_columns(self) -> dict[str, np.ndarray]:
        """The columns of `to_pandas` (name -> 1-D array, views of the recording's arrays where they can be)."""
        columns: dict[str, np.ndarray] = {"t": self.t}
        start = int(self.meta.extra.get("start_time_ns", 0) or 0)
        columns["time_ns"] = np.round(self.t * 1e9).astype(np.int64) + start
        for name in JOINT_SIGNALS:
            values = getattr(self, name)
            if values is not None:
                columns.update({f"{name}_{j + 1}": values[:, j] for j in range(self.n_joints)})
        for name in ("contact", "gesture"):
            if getattr(self, name) is not None:
                columns[name] = getattr(self, name)
        if self.truth is not None:
            columns.update({f"truth_tau_ext_{j + 1}": self.truth.tau_ext[:, j] for j in range(self.n_joints)})
            columns["truth_link"] = self.truth.link
            columns.update({f"truth_force_{axis}": self.truth.force[:, i] for i, axis in enumerate("xyz")})
        return columns

    @classmethod
    def from_pandas(cls, frame, meta: RecordingMeta) -> Recording:
        """A recording from a DataFrame laid out as `to_pandas` writes it (validated as any recording)."""
        if "t" not in frame.columns:
            raise RecordingError(f"recording {meta.name!r}: the DataFrame has no 't' column")

        def block(prefix: str) -> np.ndarray | None:
            names = [c for c in frame.columns if str(c).startswith(prefix + "_") and str(c)[len(prefix) + 1:].isdigit()]
            if not names:
                return None
            names.sort(key=lambda c: int(str(c)[len(prefix) + 1:]))
            return frame[names].to_numpy(dtype=np.float64)

        signals: dict[str, Any] = {name: block(name) for name in JOINT_SIGNALS}
        labels = {name: frame[name].to_numpy() for name in ("contact", "gesture") if name in frame.columns}
        truth = None
        if "truth_link" in frame.columns:
            truth_tau_ext = block("truth_tau_ext")
            if truth_tau_ext is None:
                raise RecordingError(
                    f"recording {meta.name!r}: the DataFrame has truth_link but no truth_tau_ext_<k> columns"
                )
            truth = Truth(tau_ext=truth_tau_ext, link=frame["truth_link"].to_numpy(),
                          force=frame[[f"truth_force_{a}" for a in "xyz"]].to_numpy(dtype=np.float64))
        return cls(t=frame["t"].to_numpy(dtype=np.float64), meta=meta, truth=truth, **signals, **labels)

    def replace(self, **changes: Any) -> Recording:
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def label_summary(self) -> dict[str, Any]:
        """Counts of labelled samples and events, for indexes and ``compare inspect``."""
        if self.contact is None:
            return {"labelled": False}
        summary: dict[str, Any] = {
            "labelled": True,
            "contact_samples": int(self.contact.sum()),
            "contact_fraction": round(float(self.contact.mean()), 4),
            "contact_events": len(self.contact_events()),
        }
        if self.gesture is not None:
            events: dict[str, int] = {}
            for start, _ in self.contact_events():
                gname = GESTURES[int(self.gesture[start])]
                events[gname] = events.get(gname, 0) + 1
            summary["gesture_events"] = dict(sorted(events.items()))
        return summary

    def __repr__(self) -> str:
        return (
            f"Recording({self.name!r}, robot={self.meta.robot!r}, pose={self.meta.pose!r}, "
            f"N={self.n_samples}, joints={self.n_joints}, fs={self.fs:.0f} Hz)"
        )


def label_runs(labels: np.ndarray, value: int | None = None) -> list[tuple[int, int]]:
    """Runs of constant value as half-open ranges ``[start, stop)``.

    Parameters
    ----------
    labels : ndarray, shape (N,)
    value : int, optional
        Keep only runs of this value.
    """
    labels = np.asarray(labels)
    if labels.size == 0:
        return []
    edges = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate(([0], edges))
    stops = np.concatenate((edges, [labels.size]))
    return [(int(s), int(e)) for s, e in zip(starts, stops) if value is None or labels[s] == value]


def touched_bodies(recording: Recording) -> tuple[np.ndarray, int | None] | None:
    """(touched body per sample, the hand's id when the labels do not tell it from the last link), or None.

    Simulated recordings carry the body in their truth (0 free, 1..n links, n + 1 the
    hand); a real trial names its touched link in its metadata (``touched_link``, from
    the trial letter), which then holds for every touch of it, the hand included.
    """
    if recording.contact is None:
        return None
    if recording.truth is not None:
        return recording.truth.link, None
    link = recording.meta.extra.get("touched_link") if recording.meta.extra else None
    if isinstance(link, bool) or not isinstance(link, int) or not 1 <= link <= recording.n_joints:
        return None
    return (recording.contact == 1) * link, recording.n_joints + 1
