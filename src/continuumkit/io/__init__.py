"""Recorded runs: ROS bags and CSV in and out, time alignment.

>>> import numpy as np, continuumkit as ck
>>> s = ck.io.Series(t=[0.0, 0.1, 0.2], values=[[0.0], [1.0], [2.0]], kind="vector")
>>> t, (a,) = ck.io.align(s, rate=20.0)  # resampled at 20 Hz: linear between the samples
>>> t.round(6)
array([0.  , 0.05, 0.1 , 0.15, 0.2 ])
>>> a.values[:, 0].round(6)
array([0. , 0.5, 1. , 1.5, 2. ])

Layer: the real robots. Imports the shared machinery and `vision` (images); never
`experiments`.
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
