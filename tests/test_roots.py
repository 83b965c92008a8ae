"""The root finders on toy systems with known roots."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import continuumkit.runtime  # noqa: F401  (float64)
from continuumkit.roots import RootResult, broyden, newton


def circle_and_line(x):
    # x^2 + y^2 = 4 and y = x: roots (sqrt 2, sqrt 2) and (-sqrt 2, -sqrt 2)
    return jnp.array([x[0] ** 2 + x[1] ** 2 - 4.0, x[1] - x[0]])


def test_newton_finds_the_root_near_its_start():
    out = newton(circle_and_line, jnp.array([1.0, 0.5]), 1e-12, 30)
    assert isinstance(out, RootResult)
    assert bool(out.converged) and float(out.residual) <= 1e-12
    np.testing.assert_allclose(out.x, [np.sqrt(2), np.sqrt(2)], atol=1e-12)
    # quadratic convergence: a handful of iterations
    assert 3 <= int(out.iterations) <= 8
    np.testing.assert_allclose(out.jacobian, jax.jacfwd(circle_and_line)(out.x), atol=1e-5)


def test_newton_with_an_approximate_jacobian_is_slower_but_reaches_the_same_root():
    exact = newton(circle_and_line, jnp.array([1.0, 0.5]), 1e-12, 30)
    same = newton(circle_and_line, jnp.array([1.0, 0.5]), 1e-12, 30, 8, jax.jacfwd(circle_and_line))
    np.testing.assert_array_equal(same.x, exact.x)
    assert int(same.iterations) == int(exact.iterations)
    # the Jacobian at a start near the root, held: a chord method, linear convergence
    start = jnp.array([1.5, 1.2])
    J0 = jax.jacfwd(circle_and_line)(start)
    chord = newton(circle_and_line, start, 1e-12, 60, 8, lambda x: J0)
    assert bool(chord.converged)
    np.testing.assert_allclose(chord.x, exact.x, atol=1e-12)
    assert int(chord.iterations) > int(newton(circle_and_line, start, 1e-12, 60).iterations)
    np.testing.assert_array_equal(chord.jacobian, J0)


def test_newton_reports_failure_without_a_root():
    # x^2 + 1 = 0 has no real root: the line search stalls and converged is False
    out = newton(lambda x: x**2 + 1.0, jnp.array([0.3]), 1e-10, 50)
    assert not bool(out.converged)
    assert float(out.residual) >= 1.0
    assert np.all(np.isfinite(out.x))


def test_newton_falls_back_to_zero_from_a_non_finite_start():
    f = lambda x: jnp.array([jnp.sqrt(1.0 - x[0]) - 0.5])  # noqa: E731  NaN for x > 1
    out = newton(f, jnp.array([5.0]), 1e-12, 30)
    assert bool(out.converged)
    np.testing.assert_allclose(out.x, [0.75], atol=1e-12)


def test_broyden_from_the_exact_jacobian_and_its_aux():
    x0 = jnp.array([1.3, 1.5])
    J0 = jax.jacfwd(circle_and_line)(x0)
    out = broyden(circle_and_line, x0, J0, 1e-12, 30)
    assert bool(out.converged)
    np.testing.assert_allclose(out.x, [np.sqrt(2), np.sqrt(2)], atol=1e-12)
    out2, aux = broyden(lambda x: (circle_and_line(x), 2 * x), x0, J0, 1e-12, 30, has_aux=True)
    np.testing.assert_array_equal(out2.x, out.x)
    np.testing.assert_allclose(aux, 2 * out.x, atol=0)  # the accepted iterate's aux


def test_broyden_refuses_a_step_that_does_not_decrease_the_residual():
    # a wrong-signed Jacobian sends the first step uphill: refused, not converged
    out = broyden(circle_and_line, jnp.array([1.3, 1.5]), -jnp.eye(2), 1e-12, 30)
    assert not bool(out.converged)
    assert int(out.iterations) == 1
    np.testing.assert_array_equal(out.x, [1.3, 1.5])


@pytest.mark.parametrize("finder", ["newton", "broyden"])
def test_the_root_finders_vmap(finder):
    starts = jnp.array([[1.0, 0.5], [-1.0, -0.5], [2.0, 1.0]])
    if finder == "newton":
        run = jax.vmap(lambda x: newton(circle_and_line, x, 1e-12, 30))
    else:
        run = jax.vmap(
            lambda x: broyden(circle_and_line, x, jax.jacfwd(circle_and_line)(x), 1e-12, 40)
        )
    out = jax.jit(run)(starts)
    assert np.all(out.converged)
    np.testing.assert_allclose(np.abs(out.x), np.sqrt(2), atol=1e-12)
    np.testing.assert_array_equal(np.sign(out.x[:, 0]), [1, -1, 1])
