"""Timestamped series from a recording, and their alignment to common times.

A `Series` is what one topic of a recording becomes: header stamps ``t`` (N,) in seconds
(``stamp_ns``, the exact integer nanoseconds, beside it) and ``values`` whose first axis is time.
Its ``kind`` says what the values are, and so how they are interpolated by `align`:

=================  =========================  ===========================================
kind               values                     interpolation
=================  =========================  ===========================================
``vector``         (N, k) float64             linear per component
``magnetic_field`` (N, 3) float64 [T]         linear per component
``pose``           (N, 4, 4) float64          linear translation, SLERP rotation
``joint_state``    (N, n) positions           linear (``velocity``, ``effort`` too)
``image``          `ImageFrames`       not interpolated: `nearest_indices`
``camera_info``    list of PinholeCamera      not interpolated
=================  =========================  ===========================================

Alignment never extrapolates: the common times lie inside every series' time span.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from continuumkit._validation import as_float_array, as_scalar

__all__ = [
    "INTERPOLATED_KINDS",
    "KINDS",
    "Series",
    "align",
    "matrix_to_quaternion",
    "nearest_indices",
    "quaternion_to_matrix",
]

KINDS = ("vector", "magnetic_field", "pose", "joint_state", "image", "camera_info")
INTERPOLATED_KINDS = ("vector", "magnetic_field", "pose", "joint_state")


@dataclass(frozen=True, eq=False)
class Series:
    """One topic of a recording.

    Attributes:
        t: (N,) float64 stamps [s] (header stamps where the message has a header, the
            recording's receive time otherwise), strictly increasing after `sorted`.
        values: (N, ...) samples, see the module table; for images a lazy
            `ImageFrames`; for camera info a list of cameras.
        kind: one of `KINDS`.
        stamp_ns: (N,) int64 exact stamps [ns] (``t`` is ``stamp_ns / 1e9`` rounded).
        names: joint names (``joint_state``), or column names (``vector`` from CSV).
        velocity, effort: (N, n) of a ``joint_state`` (None when the messages carry none).
        frame_id: the header's frame (the first message's), "" when none.
        topic: the topic it was read from.
        msgtype: the ROS message type it was read from (or is written as).
    """

    t: np.ndarray
    values: object
    kind: str
    stamp_ns: np.ndarray | None = None
    names: tuple[str, ...] = ()
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    frame_id: str = ""
    topic: str = ""
    msgtype: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        t = as_float_array(self.t, "t", ndim=1)
        object.__setattr__(self, "t", t)
        if self.stamp_ns is None:
            object.__setattr__(self, "stamp_ns", np.round(t * 1e9).astype(np.int64))
        else:
            ns = np.asarray(self.stamp_ns)
            if ns.shape != t.shape or not np.issubdtype(ns.dtype, np.integer):
                raise ValueError("stamp_ns must be integers of the same shape as t")
            object.__setattr__(self, "stamp_ns", ns.astype(np.int64))
        n = len(self)
        if self.kind in INTERPOLATED_KINDS:
            v = as_float_array(self.values, "values")
            want = {"vector": 2, "magnetic_field": 2, "pose": 3, "joint_state": 2}[self.kind]
            if v.ndim != want or v.shape[0] != n:
                raise ValueError(
                    f"values of a {self.kind!r} series must have {want} dimensions with "
                    f"{n} samples first, got shape {v.shape}"
                )
            if self.kind == "magnetic_field" and v.shape[1] != 3:
                raise ValueError(f"magnetic_field values must be (N, 3), got {v.shape}")
            if self.kind == "pose" and v.shape[1:] != (4, 4):
                raise ValueError(f"pose values must be (N, 4, 4), got {v.shape}")
            object.__setattr__(self, "values", v)
        elif len(self.values) != n:
            raise ValueError(f"values must hold {n} samples, got {len(self.values)}")
        for name in ("velocity", "effort"):
            a = getattr(self, name)
            if a is not None:
                a = as_float_array(a, name, ndim=2)
                if a.shape[0] != n:
                    raise ValueError(f"{name} must have {n} rows, got {a.shape}")
                object.__setattr__(self, name, a)
        object.__setattr__(self, "names", tuple(str(s) for s in self.names))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        span = f"{self.t[0]:.3f}..{self.t[-1]:.3f} s" if len(self) else "empty"
        return f"Series({self.kind}, {len(self)} samples, {span}, topic={self.topic!r})"

    @property
    def camera(self):
        """The camera of a ``camera_info`` series (they must all agree)."""
        if self.kind != "camera_info":
            raise TypeError(f"camera is defined for camera_info series, not {self.kind!r}")
        if not self.values:
            raise ValueError(f"{self.topic or 'series'}: no camera_info messages")
        first = self.values[0]
        for cam in self.values[1:]:
            if not (np.array_equal(cam.K, first.K) and np.array_equal(cam.dist, first.dist)):
                raise ValueError(f"{self.topic}: the camera_info messages disagree")
        return first

    @property
    def rate(self) -> float:
        """Median sample rate [Hz]."""
        if len(self) < 2:
            raise ValueError("a rate needs at least two samples")
        return float(1.0 / np.median(np.diff(self.t)))

    def select(self, index) -> Series:
        """The samples at ``index`` (a slice, boolean mask or integer indices)."""
        idx = np.arange(len(self))[index]
        take = lambda a: None if a is None else a[idx]  # noqa: E731
        if self.kind in INTERPOLATED_KINDS:
            values = self.values[idx]
        elif self.kind == "image":
            values = self.values.subset(idx)
        else:
            values = [self.values[i] for i in idx]
        return replace(
            self,
            t=self.t[idx],
            stamp_ns=self.stamp_ns[idx],
            values=values,
            velocity=take(self.velocity),
            effort=take(self.effort),
        )

    def sorted(self) -> Series:
        """Samples in time order, duplicate stamps dropped (the first kept)."""
        order = np.argsort(self.stamp_ns, kind="stable")
        keep = np.ones(order.size, bool)
        keep[1:] = np.diff(self.stamp_ns[order]) > 0
        if keep.all() and np.all(order == np.arange(order.size)):
            return self
        return self.select(order[keep])

    def at(self, t) -> Series:
        """This series interpolated at the times ``t`` (each inside its time span)."""
        t = as_float_array(t, "t", ndim=1)
        s = self.sorted()
        if s.kind not in INTERPOLATED_KINDS:
            raise TypeError(
                f"a {s.kind!r} series is not interpolated: use nearest_indices(series, t)"
            )
        if len(s) == 0:
            raise ValueError(f"{s.topic or 'series'}: no samples to interpolate")
        if t.size and (t.min() < s.t[0] or t.max() > s.t[-1]):
            raise ValueError(
                f"{s.topic or 'series'}: times {t.min():.6f}..{t.max():.6f} s reach outside its "
                f"samples {s.t[0]:.6f}..{s.t[-1]:.6f} s (no extrapolation)"
            )
        if s.kind == "pose":
            values = _interp_poses(s.t, s.values, t)
        else:
            values = _interp_linear(s.t, s.values, t)
        return replace(
            s,
            t=t,
            stamp_ns=np.round(t * 1e9).astype(np.int64),
            values=values,
            velocity=None if s.velocity is None else _interp_linear(s.t, s.velocity, t),
            effort=None if s.effort is None else _interp_linear(s.t, s.effort, t),
        )


def _interp_linear(tk, values, t):
    flat = values.reshape(values.shape[0], -1)
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, max(len(tk) - 2, 0))
    if len(tk) == 1:
        return np.repeat(values, t.size, axis=0)
    w = ((t - tk[i]) / (tk[i + 1] - tk[i]))[:, None]
    out = (1.0 - w) * flat[i] + w * flat[i + 1]
    return out.reshape((t.size, *values.shape[1:]))


def quaternion_to_matrix(q) -> np.ndarray:
    """Unit quaternions (..., 4) in ROS order (x, y, z, w) -> rotations (..., 3, 3)."""
    q = as_float_array(q, "q", trailing=(4,))
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError("q must be non-zero quaternions")
    x, y, z, w = np.moveaxis(q / norm, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quaternion(R) -> np.ndarray:
    """Rotations (..., 3, 3) -> unit quaternions (..., 4) (x, y, z, w) with w >= 0.

    Built from the largest of the four squared components (Shepperd's method), so it is exact
    near half turns too.
    """
    R = as_float_array(R, "R", trailing=(3, 3))
    flat = R.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for k, M in enumerate(flat):
        tr = np.trace(M)
        cands = np.array([1 + 2 * M[0, 0] - tr, 1 + 2 * M[1, 1] - tr, 1 + 2 * M[2, 2] - tr, 1 + tr])
        j = int(np.argmax(cands))
        s = 2.0 * np.sqrt(max(cands[j], 0.0))
        if j == 3:
            q = [(M[2, 1] - M[1, 2]) / s, (M[0, 2] - M[2, 0]) / s, (M[1, 0] - M[0, 1]) / s, s / 4]
        elif j == 0:
            q = [s / 4, (M[0, 1] + M[1, 0]) / s, (M[0, 2] + M[2, 0]) / s, (M[2, 1] - M[1, 2]) / s]
        elif j == 1:
            q = [(M[0, 1] + M[1, 0]) / s, s / 4, (M[1, 2] + M[2, 1]) / s, (M[0, 2] - M[2, 0]) / s]
        else:
            q = [(M[0, 2] + M[2, 0]) / s, (M[1, 2] + M[2, 1]) / s, s / 4, (M[1, 0] - M[0, 1]) / s]
        q = np.asarray(q)
        out[k] = -q if q[3] < 0 else q
    return out.reshape((*R.shape[:-2], 4))


def _interp_poses(tk, poses, t):
    """Linear translation and SLERP rotation between the bracketing samples."""
    if len(tk) == 1:
        return np.repeat(poses, t.size, axis=0)
    i = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
    w = (t - tk[i]) / (tk[i + 1] - tk[i])
    q0 = matrix_to_quaternion(poses[i, :3, :3])
    q1 = matrix_to_quaternion(poses[i + 1, :3, :3])
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)  # the shorter way round
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-8
    sin = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / sin)
    b = np.where(small, w, np.sin(w * theta) / sin)
    q = a[:, None] * q0 + b[:, None] * q1
    out = np.zeros((t.size, 4, 4))
    out[:, :3, :3] = quaternion_to_matrix(q)
    out[:, :3, 3] = (1.0 - w)[:, None] * poses[i, :3, 3] + w[:, None] * poses[i + 1, :3, 3]
    out[:, 3, 3] = 1.0
    return out


def nearest_indices(series: Series, t) -> np.ndarray:
    """Index of the sample of ``series`` nearest to each time in ``t`` (for images)."""
    t = as_float_array(t, "t", ndim=1)
    tk = series.t
    if len(tk) == 0:
        raise ValueError(f"{series.topic or 'series'}: no samples")
    j = np.clip(np.searchsorted(tk, t), 1, max(len(tk) - 1, 1))
    if len(tk) == 1:
        return np.zeros(t.size, dtype=int)
    left = np.abs(t - tk[j - 1]) <= np.abs(tk[j] - t)
    return np.where(left, j - 1, j)


def align(*series: Series, rate: float | None = None, reference=None) -> tuple[np.ndarray, list]:
    """Resample series recorded at different rates onto common times.

    Args:
        series: the series to align (interpolated kinds only, see the module table).
        rate: a uniform grid at this rate [Hz] over the span every series covers; or
        reference: a `Series` (or an array of times [s]) whose times are used, those
            outside the common span dropped.

    Returns:
        (t, aligned): the common times (M,) and each series interpolated there (linear for
        vectors, joint states and translations, SLERP for rotations); no extrapolation.

    Raises:
        ValueError: no common span, or neither or both of ``rate`` and ``reference``.
    """
    if not series:
        raise ValueError("align needs at least one series")
    if (rate is None) == (reference is None):
        raise ValueError("give exactly one of rate or reference")
    for s in series:
        if not isinstance(s, Series):
            raise TypeError(f"align takes Series, got {type(s).__name__}")
        if len(s) == 0:
            raise ValueError(f"{s.topic or 'series'}: no samples to align")
    ordered = [s.sorted() for s in series]
    lo = max(s.t[0] for s in ordered)
    hi = min(s.t[-1] for s in ordered)
    if hi < lo:
        raise ValueError(
            f"the series share no time span (latest start {lo:.6f} s > earliest end {hi:.6f} s)"
        )
    if rate is not None:
        rate = as_scalar(rate, "rate", positive=True)
        n = int(np.floor((hi - lo) * rate + 1e-9)) + 1
        t = lo + np.arange(n) / rate
    else:
        ref = (
            reference.t
            if isinstance(reference, Series)
            else as_float_array(reference, "reference", ndim=1)
        )
        t = ref[(ref >= lo) & (ref <= hi)]
    return t, [s.at(t) for s in ordered]
