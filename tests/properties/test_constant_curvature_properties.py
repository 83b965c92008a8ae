"""Properties of the constant-curvature and cable maps (hypothesis)."""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from continuumkit.dynamics import CableDrivenModel
from continuumkit.kinematics import ConstantCurvatureSegment

length = st.floats(0.01, 1.0)
radius = st.floats(1e-3, 0.05)
n_cables = st.integers(3, 8)
unit = st.floats(-1.0, 1.0)


@given(length, radius, n_cables, unit, unit, st.floats(0.0, 0.999))
def test_cable_map_round_trips_inside_the_physical_range(h, rho, n, ux, uy, reach):
    """Every curvature with |kappa| rho < 1 has positive cable lengths, and the inverse map
    recovers it; the lengths of equally spaced cables sum to n h."""
    assume(ux * ux + uy * uy > 1e-6)
    seg = ConstantCurvatureSegment(length=h, cable_radius=rho, n_cables=n)
    direction = np.array([ux, uy]) / np.hypot(ux, uy)
    kappa = direction * reach / rho
    lengths = seg.cable_lengths(kappa)
    assert np.all(lengths > 0)
    np.testing.assert_allclose(lengths.sum(), n * h, rtol=1e-12)
    np.testing.assert_allclose(
        seg.curvature_from_cable_lengths(lengths), kappa, rtol=1e-9, atol=1e-9 / rho
    )


@given(length, radius, n_cables, st.floats(1.0 + 1e-9, 100.0))
def test_beyond_the_physical_range_is_refused(h, rho, n, factor):
    """|kappa| rho >= 1 pointed at a cable makes that cable's length zero or negative."""
    seg = ConstantCurvatureSegment(length=h, cable_radius=rho, n_cables=n)
    theta = seg.cable_angles[0]
    # the curvature direction that shortens cable 0 most: (sin theta, -cos theta) reversed
    kappa = -factor / rho * np.array([np.sin(theta), -np.cos(theta)])
    with pytest.raises(ValueError, match="non-positive cable length"):
        seg.cable_lengths(kappa)


@given(length, st.floats(0.0, 30.0), st.floats(-np.pi, np.pi))
def test_tip_lies_on_the_arc(h, k, phi):
    """The tip of an arc of curvature k and length h is at chord 2 sin(k h / 2) / k from the
    base, and its tangent is turned by k h from the base's z axis."""
    seg = ConstantCurvatureSegment(length=h, cable_radius=0.005)
    T = seg.tip_pose([k * np.cos(phi), k * np.sin(phi)])
    chord = h if k * h < 1e-8 else abs(2.0 * np.sin(k * h / 2.0) / k)
    np.testing.assert_allclose(np.linalg.norm(T[:3, 3]), chord, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(T[2, 2], np.cos(k * h), atol=1e-12)


@given(st.lists(st.floats(0.0, 20.0), min_size=3, max_size=3), st.floats(0.0, 5.0))
def test_kineto_static_is_linear_in_the_pull_and_blind_to_a_common_pull(pull, common):
    """Kb (x - x_eq) = -J^T pull: linear, and the same pull on every cable bends nothing
    (the cable Jacobian's columns sum to zero over equally spaced cables)."""
    model = CableDrivenModel()
    pull = np.asarray(pull)
    x = model.kineto_static(pull)
    np.testing.assert_allclose(model.kineto_static(2.0 * pull), 2.0 * x, atol=1e-12)
    np.testing.assert_allclose(model.kineto_static(pull + common), x, atol=1e-12)


@given(st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3))
def test_pulls_below_zero_are_refused(pull):
    model = CableDrivenModel()
    if min(pull) < 0:
        with pytest.raises(ValueError, match="pull must be >= 0"):
            model.kineto_static(pull)
    else:
        assert np.all(np.isfinite(model.kineto_static(pull)))
