"""The lane type of the compiled kernels: one source for a scalar solve and its SIMD batch.

A kernel written with these operations runs on two kinds of number. Given plain floats and
arrays indexed by the state's rows, it is the scalar kernel; given arrays with one more,
trailing axis of `LANES` configurations, every quantity becomes a `LANES`-tuple, one entry
per configuration, and the same source integrates four configurations in lockstep, which
LLVM's SLP vectorizer turns into AVX instructions
([`continuumkit.native.slp_vectorizer`][continuumkit.native.slp_vectorizer]). numba compiles
one specialisation per kind from the one source, so a change to the physics is made once.

* ``add``, ``sub``, ``mul``, ``div``, ``neg``: arithmetic, lane by lane; a float meets a tuple
  as the same float in every lane. Each lane performs the scalar operation in the order
  written (no reassociation, no fused multiply-add), so a lane's answer is the scalar
  kernel's to the bit.
* ``splat(c, like)``: the float c as a value of like's kind (c, or c in every lane);
  ``where(m, a, b)``: a where the mask m holds, else b; ``pos(v)``: the mask v > 0;
  ``some(m)``: whether any lane's mask holds.
* ``ld(a, q)`` / ``st(a, q, v)``: row q of a 1-D array (a float) or of a 2-D array of lanes
  (a tuple); ``ld2`` / ``st2``: the same with two indices.
* ``set_lane(a, lane, v)`` / ``get_lane(a, lane, out)``: one configuration's array v into
  (out of) lane ``lane`` of a (a plain array: all of it);
* ``cos_sin(m, th)``: cos and sin from libm where m holds (1 and 0 elsewhere, unused);
  ``libm_where_far(m, d, th, c, s)``: libm's cos and sin of th where m holds and
  ``|d| >= NEAR``, else (c, s).

The functions below are the scalar forms, which the interpreted twin of a kernel module runs
(numba not imported; `PLAIN` holds faster equivalents of the simplest); `use_numba` registers
the compiled forms of both kinds with numba.
"""

from __future__ import annotations

import operator

import numpy as np

__all__ = [
    "LANES",
    "NEAR",
    "PLAIN",
    "add",
    "cos_sin",
    "div",
    "get_lane",
    "ld",
    "ld2",
    "libm_where_far",
    "mul",
    "neg",
    "pos",
    "set_lane",
    "some",
    "splat",
    "st",
    "st2",
    "sub",
    "use_numba",
    "where",
]

#: configurations integrated side by side in a batch (four doubles: one AVX2 register)
LANES = 4
#: below this angle difference the kernels' short Taylor series replaces libm's cos and sin
NEAR = 0.25


def add(a, b):
    return a + b


def sub(a, b):
    return a - b


def mul(a, b):
    return a * b


def div(a, b):
    return a / b


def neg(a):
    return -a


def where(m, a, b):
    return a if m else b


def splat(c, like):
    return c


def pos(v):
    return v > 0


def some(m):
    return bool(m)


def ld(a, q):
    return a[q]


def ld2(a, q, c):
    return a[q, c]


def st(a, q, v):
    a[q] = v


def st2(a, q, c, v):
    a[q, c] = v


def set_lane(a, lane, v):
    a[...] = v


def get_lane(a, lane, out):
    out[...] = a


def cos_sin(m, th):
    if m:
        return np.cos(th), np.sin(th)
    return 1.0, 0.0


def libm_where_far(m, d, th, c, s):
    if m and not abs(d) < NEAR:
        return np.cos(th), np.sin(th)
    return c, s


#: the interpreted twin's faster forms of the scalar operations (Python's operators, no call of
#: a Python function): ``globals().update(PLAIN)`` in a twin
PLAIN = {
    "add": operator.add,
    "sub": operator.sub,
    "mul": operator.mul,
    "div": operator.truediv,
    "neg": operator.neg,
    "ld": operator.getitem,
    "st": operator.setitem,
    "some": bool,
}

_registered = False


def use_numba() -> None:
    """Register the compiled forms of these operations with numba (once; a kernel module calls
    this before its kernels compile)."""
    global _registered
    if _registered:
        return
    from numba import njit, types
    from numba.extending import overload

    def lanes(t) -> bool:
        return isinstance(t, types.UniTuple) and t.count == LANES

    def binary(py, tt, tf, ft, ff):
        """py's compiled forms: tuple-tuple, tuple-float, float-tuple, float-float (each
        written out, so LLVM sees the arithmetic itself)."""

        @overload(py)
        def _(a, b):
            ta, tb = lanes(a), lanes(b)
            fa, fb = isinstance(a, types.Number), isinstance(b, types.Number)
            if ta and tb:
                return tt
            if ta and fb:
                return tf
            if fa and tb:
                return ft
            if fa and fb:
                return ff
            return None

    binary(
        add,
        lambda a, b: (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]),
        lambda a, b: (a[0] + b, a[1] + b, a[2] + b, a[3] + b),
        lambda a, b: (a + b[0], a + b[1], a + b[2], a + b[3]),
        lambda a, b: a + b,
    )
    binary(
        sub,
        lambda a, b: (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]),
        lambda a, b: (a[0] - b, a[1] - b, a[2] - b, a[3] - b),
        lambda a, b: (a - b[0], a - b[1], a - b[2], a - b[3]),
        lambda a, b: a - b,
    )
    binary(
        mul,
        lambda a, b: (a[0] * b[0], a[1] * b[1], a[2] * b[2], a[3] * b[3]),
        lambda a, b: (a[0] * b, a[1] * b, a[2] * b, a[3] * b),
        lambda a, b: (a * b[0], a * b[1], a * b[2], a * b[3]),
        lambda a, b: a * b,
    )
    binary(
        div,
        lambda a, b: (a[0] / b[0], a[1] / b[1], a[2] / b[2], a[3] / b[3]),
        lambda a, b: (a[0] / b, a[1] / b, a[2] / b, a[3] / b),
        lambda a, b: (a / b[0], a / b[1], a / b[2], a / b[3]),
        lambda a, b: a / b,
    )

    @overload(neg)
    def _neg(a):
        if lanes(a):
            return lambda a: (-a[0], -a[1], -a[2], -a[3])
        if isinstance(a, types.Number):
            return lambda a: -a
        return None

    @overload(pos)
    def _pos(v):
        if lanes(v):
            return lambda v: (v[0] > 0, v[1] > 0, v[2] > 0, v[3] > 0)
        if isinstance(v, types.Number):
            return lambda v: v > 0
        return None

    @overload(some)
    def _some(m):
        if lanes(m):
            return lambda m: m[0] or m[1] or m[2] or m[3]
        if isinstance(m, types.Boolean):
            return lambda m: m
        return None

    @overload(where)
    def _where(m, a, b):
        if lanes(m):
            if lanes(a) and lanes(b):
                return lambda m, a, b: (
                    a[0] if m[0] else b[0],
                    a[1] if m[1] else b[1],
                    a[2] if m[2] else b[2],
                    a[3] if m[3] else b[3],
                )
            if lanes(a):  # b a float: the same in every lane
                return lambda m, a, b: (
                    a[0] if m[0] else b,
                    a[1] if m[1] else b,
                    a[2] if m[2] else b,
                    a[3] if m[3] else b,
                )
            return None
        if isinstance(m, types.Boolean):
            return lambda m, a, b: a if m else b
        return None

    @overload(splat, inline="always")
    def _splat(c, like):
        if lanes(like):
            return lambda c, like: (c, c, c, c)
        if isinstance(like, types.Number):
            return lambda c, like: c
        return None

    @overload(ld, inline="always")
    def _ld(a, q):
        if isinstance(a, types.Array) and a.ndim == 1:
            return lambda a, q: a[q]
        if isinstance(a, types.Array) and a.ndim == 2:
            return lambda a, q: (a[q, 0], a[q, 1], a[q, 2], a[q, 3])
        return None

    @overload(ld2, inline="always")
    def _ld2(a, q, c):
        if isinstance(a, types.Array) and a.ndim == 2:
            return lambda a, q, c: a[q, c]
        if isinstance(a, types.Array) and a.ndim == 3:
            return lambda a, q, c: (a[q, c, 0], a[q, c, 1], a[q, c, 2], a[q, c, 3])
        return None

    def _store1(a, q, v):
        a[q] = v

    def _store4(a, q, v):
        a[q, 0] = v[0]
        a[q, 1] = v[1]
        a[q, 2] = v[2]
        a[q, 3] = v[3]

    @overload(st, inline="always")
    def _st(a, q, v):
        if isinstance(a, types.Array) and a.ndim == 1:
            return _store1
        if isinstance(a, types.Array) and a.ndim == 2:
            return _store4
        return None

    def _store21(a, q, c, v):
        a[q, c] = v

    def _store24(a, q, c, v):
        a[q, c, 0] = v[0]
        a[q, c, 1] = v[1]
        a[q, c, 2] = v[2]
        a[q, c, 3] = v[3]

    @overload(st2, inline="always")
    def _st2(a, q, c, v):
        if isinstance(a, types.Array) and a.ndim == 2:
            return _store21
        if isinstance(a, types.Array) and a.ndim == 3:
            return _store24
        return None

    @overload(set_lane)
    def _set_lane(a, lane, v):
        if not (isinstance(a, types.Array) and isinstance(v, types.Array)):
            return None
        if a.ndim == v.ndim == 1:

            def same1(a, lane, v):
                for q in range(a.shape[0]):
                    a[q] = v[q]

            return same1
        if a.ndim == v.ndim == 2:

            def same2(a, lane, v):
                for q in range(a.shape[0]):
                    for c in range(a.shape[1]):
                        a[q, c] = v[q, c]

            return same2
        if a.ndim == 2 and v.ndim == 1:

            def lane1(a, lane, v):
                for q in range(a.shape[0]):
                    a[q, lane] = v[q]

            return lane1
        if a.ndim == 3 and v.ndim == 2:

            def lane2(a, lane, v):
                for q in range(a.shape[0]):
                    for c in range(a.shape[1]):
                        a[q, c, lane] = v[q, c]

            return lane2
        return None

    @overload(get_lane)
    def _get_lane(a, lane, out):
        if not (isinstance(a, types.Array) and isinstance(out, types.Array)):
            return None
        if a.ndim == out.ndim == 1:

            def same1(a, lane, out):
                for q in range(a.shape[0]):
                    out[q] = a[q]

            return same1
        if a.ndim == 2 and out.ndim == 1:

            def lane1(a, lane, out):
                for q in range(a.shape[0]):
                    out[q] = a[q, lane]

            return lane1
        return None

    def trig(m, th):
        if m:
            return np.cos(th), np.sin(th)
        return 1.0, 0.0

    trig = njit(trig)

    @overload(cos_sin)
    def _cos_sin(m, th):
        if lanes(m):

            def impl(m, th):
                c0, s0 = trig(m[0], th[0])
                c1, s1 = trig(m[1], th[1])
                c2, s2 = trig(m[2], th[2])
                c3, s3 = trig(m[3], th[3])
                return (c0, c1, c2, c3), (s0, s1, s2, s3)

            return impl
        if isinstance(m, types.Boolean):
            return lambda m, th: trig(m, th)
        return None

    def far(m, d, th, c, s):
        if m and not abs(d) < NEAR:
            return np.cos(th), np.sin(th)
        return c, s

    far = njit(far)

    @overload(libm_where_far)
    def _far(m, d, th, c, s):
        if lanes(m):

            def impl(m, d, th, c, s):
                c0, s0 = far(m[0], d[0], th[0], c[0], s[0])
                c1, s1 = far(m[1], d[1], th[1], c[1], s[1])
                c2, s2 = far(m[2], d[2], th[2], c[2], s[2])
                c3, s3 = far(m[3], d[3], th[3], c[3], s[3])
                return (c0, c1, c2, c3), (s0, s1, s2, s3)

            return impl
        if isinstance(m, types.Boolean):
            return lambda m, d, th, c, s: far(m, d, th, c, s)
        return None

    _registered = True
