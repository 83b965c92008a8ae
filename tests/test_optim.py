"""The box-constrained optimisers: analytic fixtures, SciPy as the reference, edge cases."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import continuumkit.runtime  # noqa: F401  (float64)
from continuumkit.optim import (
    FTOL_REACHED,
    GTOL_REACHED,
    LINE_SEARCH_FAILED,
    MAX_ITER,
    NONFINITE_START,
    lbfgs_box,
    minimize_lbfgsb,
)


def _run(f, x0, lower, upper, max_iter=500, **kw):
    vg = jax.value_and_grad(f)
    return jax.jit(lambda x, lo, hi, k: lbfgs_box(vg, x, lo, hi, k, **kw))(
        jnp.asarray(x0, float), jnp.asarray(lower, float), jnp.asarray(upper, float), max_iter
    )


def test_separable_quadratic_hits_the_clipped_minimiser():
    # f = sum a_i (x_i - c_i)^2: the box minimiser is clip(c, lower, upper), exactly
    a = jnp.array([1.0, 10.0, 0.1, 3.0, 7.0])
    c = jnp.array([2.0, -3.0, 0.5, 0.0, 9.0])
    lower = np.array([-1.0, -1.0, -np.inf, -5.0, 0.0])
    upper = np.array([1.0, 1.0, np.inf, 5.0, np.inf])
    r = _run(lambda x: jnp.sum(a * (x - c) ** 2), np.zeros(5), lower, upper, ftol=0.0, gtol=1e-10)
    assert int(r.status) == GTOL_REACHED
    np.testing.assert_allclose(r.x, np.clip(c, lower, upper), atol=1e-8)


def test_rosenbrock_with_an_active_bound_matches_scipy():
    def rosen(x):
        return jnp.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)

    lower = np.full(8, -2.0)
    upper = np.full(8, 2.0)
    upper[3] = 0.5  # cuts the unconstrained minimiser (all ones) off
    x0 = np.full(8, -1.2)
    r = _run(rosen, x0, lower, upper, max_iter=1000)
    vg = jax.jit(jax.value_and_grad(rosen))
    ref = minimize_lbfgsb(
        lambda x: tuple(np.asarray(v) for v in vg(x)),
        x0,
        bounds=list(zip(lower, upper, strict=True)),
        max_iter=1000,
    )
    assert ref.converged
    assert np.all(np.asarray(r.x) >= lower) and np.all(np.asarray(r.x) <= upper)
    assert float(r.x[3]) == 0.5
    np.testing.assert_allclose(r.x, ref.x, atol=1e-4)
    assert abs(float(r.fun) - ref.fun) < 1e-8 * max(1.0, abs(ref.fun))


def test_zero_iterations_only_evaluate_the_projected_start():
    r = _run(lambda x: jnp.sum(x**2), [3.0, -3.0], [-1.0, -1.0], [1.0, 1.0], max_iter=0)
    assert int(r.status) == MAX_ITER
    assert int(r.iterations) == 0 and int(r.evaluations) == 1
    np.testing.assert_array_equal(r.x, [1.0, -1.0])
    assert float(r.fun) == 2.0


def test_iteration_limit_is_traced_one_program_for_every_limit():
    vg = jax.value_and_grad(lambda x: jnp.sum((x - 1.0) ** 4))
    fit = jax.jit(lambda x, k: lbfgs_box(vg, x, jnp.full(3, -jnp.inf), jnp.full(3, jnp.inf), k))
    x0 = jnp.zeros(3)
    counts = [int(fit(x0, k).iterations) for k in (1, 3, 7)]
    assert counts == [1, 3, 7]
    assert fit._cache_size() == 1


def test_non_finite_start_is_reported_and_nothing_done():
    r = _run(lambda x: jnp.sum(jnp.log(x)), [-1.0, 1.0], [-5.0, -5.0], [5.0, 5.0])
    assert int(r.status) == NONFINITE_START
    assert int(r.iterations) == 0


def test_non_finite_trial_points_are_backtracked_never_returned():
    # the objective is NaN beyond x = 1 and its unconstrained minimum (x = 3) lies there: the
    # search must stay on the finite side and approach the edge
    def f(x):
        return jnp.where(x[0] < 1.0, (x[0] - 3.0) ** 2, jnp.nan)

    r = _run(f, [0.0], [-10.0], [10.0], max_iter=200)
    assert np.isfinite(float(r.fun))
    assert 0.9 < float(r.x[0]) < 1.0
    assert int(r.status) in (LINE_SEARCH_FAILED, FTOL_REACHED, MAX_ITER)


def test_minimize_lbfgsb_reports_scipy_fields():
    res = minimize_lbfgsb(lambda x: (float(x @ x), 2 * x), np.array([1.0, 2.0]), max_iter=50)
    assert res.converged
    assert res.iterations >= 1 and res.evaluations >= res.iterations
    np.testing.assert_allclose(res.x, 0.0, atol=1e-6)


@pytest.mark.parametrize("bound", ["sgpr", "osgpr"])
def test_sparse_gp_jax_optimiser_matches_scipy_at_convergence(bound):
    from continuumkit.learning import SquaredExponential, fit_sgpr, osgpr_update

    rng = np.random.default_rng(3)
    x = np.sort(rng.uniform(-3, 3, 80))[:, None]
    y = np.sin(2 * x[:, 0]) + 0.1 * rng.standard_normal(80)
    Z = x[rng.choice(40, 6, replace=False)]
    kernel = SquaredExponential([1.0], 1.0)
    states = {}
    for opt in ("jax", "scipy"):
        s = fit_sgpr(x[:40], y[:40], Z, kernel, 0.1, max_iter=2000, optimizer=opt)
        if bound == "osgpr":
            s = osgpr_update(s, x[40:], y[40:], s.inducing_inputs, max_iter=2000, optimizer=opt)
        states[opt] = s
    a, b = states["jax"].lower_bound, states["scipy"].lower_bound
    assert abs(a - b) < 1e-4 * abs(b)


def test_unknown_optimizer_is_rejected():
    from continuumkit.learning import SquaredExponential, fit_sgpr

    with pytest.raises(ValueError, match="optimizer"):
        fit_sgpr(
            np.zeros((3, 1)),
            np.zeros(3),
            np.zeros((2, 1)),
            SquaredExponential([1.0], 1.0),
            0.1,
            optimizer="adam",
        )
