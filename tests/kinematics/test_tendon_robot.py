"""The tendon-driven robot: closed forms (one tendon: an arc; a small tip force: a cantilever),
the benchmark's robot, the constant-curvature model, warm starts and bad input."""

import csv
from pathlib import Path

import numpy as np
import pytest

from continuumkit.errors import ConvergenceError
from continuumkit.kinematics import TDCRShape, TendonDrivenRobot
from continuumkit.kinematics.tendon_robot import KERNELS


@pytest.fixture(scope="module")
def robot():
    KERNELS.wait()  # the compiled kernels (the twin would take seconds a solve)
    return TendonDrivenRobot.reference()


def _arc(ux, v3, s):
    """The end of an arc of body curvature (ux, 0, 0) and stretch v3 over reference length s,
    from the origin along e3, and its rotation."""
    c, sn = np.cos(ux * s), np.sin(ux * s)
    p = v3 * np.array([0.0, (c - 1.0) / ux, sn / ux])
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -sn], [0.0, sn, c]])
    return p, R


@pytest.mark.parametrize("tendon", [0, 3])
def test_one_tendon_bends_its_segments_into_the_closed_form_arc(robot, tendon):
    tau = np.zeros(6)
    tau[tendon] = 2.0
    shape = robot.solve(tau)
    assert shape.converged and shape.iterations == 0  # the global balance gives the base loads
    r_y = robot.routing[tendon, 1]
    ux = -tau[tendon] * r_y / robot.bending_stiffness  # m = r x (-tau e3), u = m / EI
    v3 = 1.0 - tau[tendon] / robot._kse[2]
    bent = 0.2 * (robot.tendon_segment[tendon] + 1)
    p, R = _arc(ux, v3, bent)
    tip = p + (0.4 - bent) * R[:, 2]  # the rest of the robot straight, unloaded
    np.testing.assert_allclose(shape.tip_position, tip, atol=1e-9)
    inside = shape.arclength < bent - 1e-9
    np.testing.assert_allclose(shape.curvature[inside], [[ux, 0.0, 0.0]] * inside.sum(), atol=1e-9)
    # the tendon is shorter by its offset times the bend angle, plus the compression
    expected = bent - (bent * v3 + bent * ux * r_y)
    np.testing.assert_allclose(shape.tendon_displacements[tendon], expected, rtol=1e-9)


def test_a_small_tip_force_deflects_the_rod_as_a_timoshenko_cantilever(robot):
    F = 1e-4
    shape = robot.solve(np.zeros(6), tip_force=[F, 0.0, 0.0])
    assert shape.converged
    L, EI, GA = 0.4, robot.bending_stiffness, robot._kse[0]
    deflection = F * L**3 / (3 * EI) + F * L / GA
    np.testing.assert_allclose(shape.tip_position[0], deflection, rtol=2e-3)
    assert abs(shape.tip_position[1]) < 1e-12


def test_the_benchmark_example_converges_and_refining_the_grid_changes_nothing(robot):
    tau = [4.0, 0.0, 0.0, 0.0, 2.0, 0.0]  # the reference code's example, which it fails
    shape = robot.solve(tau)
    assert shape.converged and shape.residual <= robot.tol
    assert shape.integration_error <= robot.tip_tolerance
    fine = TendonDrivenRobot.reference(steps_per_disk=16).solve(tau)
    np.testing.assert_allclose(shape.tip_position, fine.tip_position, atol=1e-8)
    assert shape.disk_frames.shape == (21, 4, 4)
    np.testing.assert_allclose(shape.disk_frames[-1], shape.tip_pose)
    np.testing.assert_allclose(shape.disk_frames[0], np.eye(4))
    R = shape.tip_pose[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)


@pytest.mark.parametrize(
    "force, moment",
    [([0.0, 0.5, 0.0], None), ([0.3, 0.3, 0.3], None), ([0.1, 0.0, 0.0], [0.0, 0.0, 0.01])],
)
def test_tip_loads_converge_and_their_answer_holds_on_a_finer_grid(robot, force, moment):
    tau = [4.0, 0.0, 0.0, 0.0, 2.0, 0.0]
    shape = robot.solve(tau, tip_force=force, tip_moment=moment)
    assert shape.converged
    fine = TendonDrivenRobot.reference(steps_per_disk=12).solve(
        tau, tip_force=force, tip_moment=moment, initial_guess=shape
    )
    np.testing.assert_allclose(shape.tip_position, fine.tip_position, atol=1e-7)


def test_a_warm_start_along_a_trajectory_gives_the_cold_answer(robot):
    F = np.array([0.05, 0.0, 0.0])
    previous = robot.solve([1.0, 0, 0, 0, 0.5, 0], tip_force=F)
    for k in range(1, 4):
        tau = [1.0 + 0.002 * k, 0, 0, 0, 0.5, 0]  # a trajectory's step
        warm = robot.solve(tau, tip_force=F, initial_guess=previous)
        cold = robot.solve(tau, tip_force=F)
        assert warm.converged and warm.iterations <= cold.iterations
        np.testing.assert_allclose(warm.tip_position, cold.tip_position, atol=1e-9)
        previous = warm


def test_constant_curvature_recovers_the_arcs_that_made_the_displacements(robot):
    rng = np.random.default_rng(4)
    u = rng.uniform(-3, 3, (2, 2))  # (u_x, u_y) per segment
    rx, ry = robot.routing.T
    seg = robot.tendon_segment
    q = np.zeros(6)
    for j in range(2):
        passing = seg >= j
        q[passing] += 0.2 * (u[j, 1] * rx[passing] - u[j, 0] * ry[passing])
    shape = robot.constant_curvature(q)
    assert isinstance(shape, TDCRShape) and shape.model == "cc" and shape.converged
    np.testing.assert_allclose(shape.curvature[1], [*u[0], 0.0], atol=1e-12)
    np.testing.assert_allclose(shape.curvature[-1], [*u[1], 0.0], atol=1e-12)
    np.testing.assert_allclose(shape.tendon_displacements, q, atol=1e-15)


def test_constant_curvature_from_a_cosserat_shape_lands_near_its_tip(robot):
    tau = [2.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    cosserat = robot.solve(tau)
    cc = robot.constant_curvature(cosserat.tendon_displacements)
    # the two models differ by the rod's compression and the tendons' coupling only
    assert np.linalg.norm(cc.tip_position - cosserat.tip_position) < 2e-3


def test_bad_input_is_refused_by_name(robot):
    with pytest.raises(ValueError, match="tensions"):
        robot.solve([1.0, 2.0])
    with pytest.raises(ValueError, match="only pull"):
        robot.solve([-1.0, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="tensions"):
        robot.solve([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="constant_curvature"):
        robot.solve(np.zeros(6), model="cc")
    with pytest.raises(ValueError, match="model"):
        robot.solve(np.zeros(6), model="prbm")
    with pytest.raises(ValueError, match="tip_force"):
        robot.solve(np.zeros(6), tip_force=[1.0, 2.0])
    with pytest.raises(ValueError, match="tendon_segment"):
        TendonDrivenRobot([0.2], 54e9, 7e-4, 10, [[0.01, 0.0]], [1])
    with pytest.raises(ValueError, match="segment_lengths"):
        TendonDrivenRobot([0.2, -0.1], 54e9, 7e-4, 10, [[0.01, 0.0]], [0])
    with pytest.raises(ValueError, match="segment 0"):
        TendonDrivenRobot([0.2], 54e9, 7e-4, 10, [[0.01, 0.0]], [0]).constant_curvature([0.0])


def test_an_unreachable_tolerance_is_reported_not_hidden(robot):
    strict = TendonDrivenRobot.reference(tip_tolerance=1e-15, max_iterations=2)
    shape = strict.solve([4.0, 0, 0, 0, 2.0, 0], tip_force=[0.3, 0.3, 0.3])
    assert not shape.converged
    with pytest.raises(ConvergenceError, match="TDCR solve did not converge"):
        strict.solve([4.0, 0, 0, 0, 2.0, 0], tip_force=[0.3, 0.3, 0.3], raise_on_failure=True)


def test_the_interpreted_twin_integrates_as_the_compiled_kernels(robot):
    compiled, twin = KERNELS.wait(), KERNELS.interpreted()
    tau = np.array([1.5, 0.0, 0.7, 0.0, 0.9, 0.0])
    x = np.array([0.1, -0.2, -20.0, -0.3, 0.2, 0.01])
    n = 8
    out = [np.empty((2 * n + 1, 24)) for _ in range(2)]
    for kernels, states in zip((compiled, twin), out, strict=True):
        kernels.integrate(
            x, robot._kse, robot._kbt, robot._routing3, tau, robot.tendon_segment,
            robot.segment_lengths, n, states,
        )  # fmt: skip
    np.testing.assert_allclose(out[1], out[0], rtol=1e-12, atol=1e-15)


def _reference_rows(model):
    path = Path(__file__).parents[1] / "_references" / "tdcr_reference.csv"
    with path.open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return [r for r in rows if r["model"] == model]


def test_the_cosserat_model_agrees_with_the_reference_implementation(robot):
    """The benchmark's C++ code (its figures kept as test data): within 0.1 mm wherever it
    converged, except tendon-only cases of large bends, where its integrator's relative tolerance
    of 1e-3 leaves it up to millimetres off; there this solve needs no iteration (the base loads
    are exact), its grid is certified, and a 16 times finer grid gives the same tip."""
    rows = _reference_rows("cosserat")
    assert len(rows) == 51
    fine = TendonDrivenRobot.reference(steps_per_disk=64)
    far = 0
    for row in rows:
        case = np.array([float(row[k]) for k in "t1 t2 t3 t4 t5 t6 fx fy fz lx ly lz".split()])
        shape = robot.solve(case[:6], tip_force=case[6:9], tip_moment=case[9:12])
        assert shape.converged  # also where the reference failed (4 of the 51)
        if row["success"] != "1":
            continue
        gap = np.linalg.norm(shape.tip_position - [float(row[k]) for k in "xyz"])
        if gap > 1e-4:
            far += 1
            assert not case[6:].any() and shape.iterations == 0
            exact = fine.solve(case[:6])
            np.testing.assert_allclose(shape.tip_position, exact.tip_position, atol=1e-8)
    assert far <= 6


@pytest.mark.parametrize("seed", range(4))
def test_the_solution_balances_the_whole_robot(robot, seed):
    """Backbone and tendons together: the base's internal force and moment equal the tip wrench
    and the tendons' pull where they are cut at the base (independent of how the solver got
    there)."""
    rng = np.random.default_rng(seed)
    tau = rng.uniform(0, 3, 6) * (rng.random(6) < 0.5)
    F, M = rng.normal(0, 0.05, 3), rng.normal(0, 0.003, 3)
    shape = robot.solve(tau, tip_force=F, tip_moment=M)
    assert shape.converged
    v, u = shape.strain[0], shape.curvature[0]
    r = np.column_stack([robot.routing, np.zeros(6)])
    t = v + np.cross(u, r)
    pull = -(tau / np.linalg.norm(t, axis=1))[:, None] * t  # the tendons' forces at the base
    n0, m0 = robot._kse * (v - [0, 0, 1]), robot._kbt * u
    np.testing.assert_allclose(n0, F + pull.sum(0), atol=1e-8)
    expected = M + np.cross(shape.tip_position, F) + np.cross(r, pull).sum(0)
    np.testing.assert_allclose(m0, expected, atol=1e-9)
