"""Recordings as CSV: one header row, a ``t`` column [s], named columns.

A topic of a CSV recording is a group of columns: ``"tip"`` selects the column ``tip`` or the
columns ``tip.<anything>`` in file order (``tip.x, tip.y, tip.z``), a list selects those columns.
Rows where a selected cell is empty are skipped, so topics at different rates can share one file
(each row holds the topics sampled at its time). Every topic becomes a ``vector`` series (N, k).

Writing flattens each sample into columns ``topic.0 ... topic.k-1`` (a pose's 16 entries, row
major), one row per distinct time, empty where a topic has no sample; only numeric kinds are
written (not images or camera info).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from continuumkit.io.series import Series

__all__ = ["read_csv", "write_csv"]


def _error(msg):
    from continuumkit.io.bags import RecordingError

    return RecordingError(msg)


def read_csv(path, topics: Mapping[str, object]) -> dict:
    """Read column groups of a CSV recording (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recording")
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _error(f"{path}: cannot be read as CSV ({exc})") from None
    if not rows:
        raise _error(f"{path}: empty file (a header row with a 't' column is needed)")
    head = [h.strip() for h in rows[0]]
    if "t" not in head:
        raise _error(f"{path}: no 't' column in the header {head}")
    body = rows[1:]
    width = len(head)
    for k, r in enumerate(body):
        if len(r) != width:
            raise _error(f"{path}: row {k + 2} has {len(r)} cells, the header {width}")
    t_col = head.index("t")
    out = {}
    for name, topic in topics.items():
        if isinstance(topic, str):
            cols = [i for i, h in enumerate(head) if h == topic or h.startswith(topic + ".")]
        else:
            missing = [c for c in topic if c not in head]
            if missing:
                raise _error(f"{path}: no column(s) {missing} ({name})")
            cols = [head.index(c) for c in topic]
        if not cols:
            raise _error(
                f"{path}: no column {topic!r} or {topic}.* ({name}); the columns are {head}"
            )
        t, values = [], []
        for k, r in enumerate(body):
            cells = [r[i].strip() for i in cols]
            if any(c == "" for c in cells):
                continue
            try:
                t.append(float(r[t_col]))
                values.append([float(c) for c in cells])
            except ValueError:
                raise _error(
                    f"{path}: row {k + 2} of {name!r} is not numeric: {[r[t_col], *cells]}"
                ) from None
        if not t:
            raise _error(f"{path}: topic {topic!r} ({name}) has no samples")
        s = Series(
            t=np.array(t),
            values=np.array(values),
            kind="vector",
            names=tuple(head[i] for i in cols),
            topic=topic if isinstance(topic, str) else ",".join(topic),
        )
        out[name] = s.sorted()
    return out


def write_csv(path, series: Mapping[str, Series]) -> Path:
    """Write numeric series to one CSV (see the module docstring); returns the path."""
    path = Path(path)
    for topic, s in series.items():
        if s.kind in ("image", "camera_info"):
            raise ValueError(f"series[{topic!r}]: a {s.kind} series cannot be written as CSV")
    flat = {
        topic: np.asarray(s.values, dtype=float).reshape(len(s), -1) for topic, s in series.items()
    }
    times = np.unique(np.concatenate([s.t for s in series.values()]))
    header = ["t"]
    for topic, v in flat.items():
        header += [f"{topic}.{j}" for j in range(v.shape[1])]
    index = {topic: {float(x): i for i, x in enumerate(s.t)} for topic, s in series.items()}
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for t in times:
            row = [repr(float(t))]
            for topic, v in flat.items():
                i = index[topic].get(float(t))
                row += [""] * v.shape[1] if i is None else [repr(float(x)) for x in v[i]]
            w.writerow(row)
    tmp.replace(path)
    return path
