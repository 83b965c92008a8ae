"""Recorded runs: ROS bags and CSV in and out, time alignment.

>>> import numpy as np, continuumkit as ck
>>> s = ck.io.Series(t=[0.0, 0.1, 0.2], values=[[0.0], [1.0], [2.0]], kind="vector")
>>> t, (a,) = ck.io.align(s, rate=20.0)
>>> a.values[:, 0].round(6)
array([0., 1., 2.])
"""

from continuumkit.io.bags import FORMATS, ImageFrames, RecordingError, read_topics, write_topics
from continuumkit.io.series import (
    INTERPOLATED_KINDS,
    KINDS,
    Series,
    align,
    matrix_to_quaternion,
    nearest_indices,
    quaternion_to_matrix,
)

__all__ = [
    "FORMATS",
    "INTERPOLATED_KINDS",
    "KINDS",
    "ImageFrames",
    "RecordingError",
    "Series",
    "align",
    "matrix_to_quaternion",
    "nearest_indices",
    "quaternion_to_matrix",
    "read_topics",
    "write_topics",
]
