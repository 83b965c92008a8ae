import numpy as np
import pytest

from continuumkit.localization import (
    MU0,
    MagnetLocalizer,
    MagnetPose,
    dipole_field,
    ring_magnet_moment,
    sensor_array,
    simulate_readings,
)

SENSORS = sensor_array()
MOMENT = ring_magnet_moment()


def _angle(u, v):
    return np.arctan2(np.linalg.norm(np.cross(u, v)), np.dot(u, v))


def _random_poses(n, seed):
    rng = np.random.default_rng(seed)
    P = rng.uniform([-0.08, -0.02, 0.05], [0.08, 0.08, 0.38], (n, 3))
    U = rng.normal(size=(n, 3))
    return P, U / np.linalg.norm(U, axis=1, keepdims=True)


def test_dipole_on_axis_and_equatorial_fields():
    m = np.array([0.0, 0.0, 2.0])
    r = 0.1
    B = dipole_field([0, 0, 0], m, [[0, 0, r], [r, 0, 0]])
    k = MU0 / (4 * np.pi)
    np.testing.assert_allclose(B[0], [0, 0, 2 * k * 2.0 / r**3], rtol=1e-14)
    np.testing.assert_allclose(B[1], [0, 0, -k * 2.0 / r**3], rtol=1e-14)


def test_dipole_field_is_the_gradient_of_the_scalar_potential():
    # B = -mu0 grad(phi), phi = m . r / (4 pi |r|^3)
    p, m = np.array([0.01, -0.02, 0.1]), np.array([0.3, -0.7, 0.5])
    s = np.array([0.05, -0.08, 0.2])

    def phi(x):
        r = x - p
        return m @ r / (4 * np.pi * np.linalg.norm(r) ** 3)

    h = 1e-6
    grad = np.array([(phi(s + d) - phi(s - d)) / (2 * h) for d in h * np.eye(3)])
    np.testing.assert_allclose(dipole_field(p, m, s[None])[0], -MU0 * grad, rtol=1e-7)


def test_field_is_linear_in_the_moment_and_batched():
    P, U = _random_poses(4, 0)
    B = dipole_field(P, U * MOMENT, SENSORS)
    assert B.shape == (4, 8, 3)
    np.testing.assert_allclose(dipole_field(P[1], -2 * U[1], SENSORS), -2 * B[1] / MOMENT)


def test_published_ring_magnet_moment():
    assert ring_magnet_moment() == pytest.approx(1.04, abs=0.01)


def test_noise_free_readings_give_the_pose_exactly():
    loc = MagnetLocalizer(SENSORS, MOMENT)
    P, U = _random_poses(10, 1)
    U[0] = [0.0, 0.0, 1.0]  # along the growth axis (a pole of spherical angles)
    for p, u in zip(P, U, strict=True):
        pose = loc.solve(simulate_readings(p, u, MOMENT, SENSORS, noise=0.0))
        assert pose.converged
        assert np.linalg.norm(pose.position - p) < 1e-6
        assert _angle(pose.direction, u) < 1e-6
        assert pose.residual < 1e-12


def test_30_nT_noise_gives_sub_millimetre_errors_over_the_workspace():
    loc = MagnetLocalizer(SENSORS, MOMENT)
    P, U = _random_poses(25, 2)
    rng = np.random.default_rng(3)
    pos_err, ang_err = [], []
    for p, u in zip(P, U, strict=True):
        pose = loc.solve(simulate_readings(p, u, MOMENT, SENSORS, noise=30e-9, rng=rng))
        pos_err.append(np.linalg.norm(pose.position - p))
        ang_err.append(np.degrees(_angle(pose.direction, u)))
        # the residual is at the noise level and the covariance is positive definite
        assert 10e-9 < pose.residual < 60e-9
        assert np.all(np.linalg.eigvalsh(pose.covariance) > 0)
    assert max(pos_err) < 1e-3 and max(ang_err) < 2.0


def test_warm_start_and_background_field():
    loc = MagnetLocalizer(SENSORS, MOMENT, estimate_background=True)
    earth = np.array([20e-6, -35e-6, 10e-6])
    p, u = np.array([0.02, 0.03, 0.2]), np.array([0.0, 0.6, 0.8])
    first = loc.solve(simulate_readings(p, u, MOMENT, SENSORS, noise=0.0, background=earth))
    assert np.linalg.norm(first.position - p) < 1e-6
    np.testing.assert_allclose(first.background, earth, atol=1e-12)
    p2 = p + np.array([0.002, -0.001, 0.003])
    B2 = simulate_readings(p2, u, MOMENT, SENSORS, noise=0.0, background=earth)
    second = loc.solve(B2, initial_guess=first)
    assert np.linalg.norm(second.position - p2) < 1e-6
    assert second.n_evaluations < 30
    # ignoring a background that is there biases the pose
    plain = MagnetLocalizer(SENSORS, MOMENT, estimate_background=False).solve(B2)
    assert np.linalg.norm(plain.position - p2) > 1e-4


def test_bad_input():
    loc = MagnetLocalizer(SENSORS, MOMENT)
    with pytest.raises(ValueError, match="readings"):
        loc.solve(np.zeros((7, 3)))
    with pytest.raises(ValueError, match="readings"):
        loc.solve(np.full((8, 3), np.nan))
    with pytest.raises(TypeError, match="initial_guess"):
        loc.solve(np.zeros((8, 3)), initial_guess=np.zeros(3))
    with pytest.raises(ValueError, match="moment_magnitude"):
        MagnetLocalizer(SENSORS, -1.0)
    with pytest.raises(ValueError, match="sensor_positions"):
        MagnetLocalizer(SENSORS[:1], MOMENT)
    with pytest.raises(ValueError, match="sensor_positions"):
        dipole_field([0, 0, 0], [0, 0, 1], [[0, 0, 0]])
    with pytest.raises(ValueError, match="direction"):
        simulate_readings([0, 0, 0.1], [0, 0, 0], MOMENT, SENSORS)
    assert isinstance(
        loc.solve(simulate_readings([0, 0, 0.2], [1, 0, 0], MOMENT, SENSORS)), MagnetPose
    )


def test_1000_cold_solves_find_the_right_minimum():
    """Cold solves (no initial guess) over the whole default workspace, any axis, 30 nT noise,
    an unknown uniform field of ~50 uT: never a wrong local minimum."""
    loc = MagnetLocalizer(SENSORS, MOMENT)
    lo, hi = loc.workspace
    rng = np.random.default_rng(11)
    errors, verdicts = [], []
    for _ in range(1000):
        p = lo + rng.uniform(size=3) * (hi - lo)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        earth = rng.normal(scale=30e-6, size=3)
        B = simulate_readings(p, u, MOMENT, SENSORS, noise=30e-9, background=earth, rng=rng)
        pose = loc.solve(B)
        errors.append(np.linalg.norm(pose.position - p))
        verdicts.append(pose.converged)
    errors = np.array(errors)
    assert np.sum(errors > 5e-3) == 0  # before multi-start: 3-5 per 200
    assert errors.max() < 2e-3
    assert np.mean(verdicts) > 0.99  # false rejections at about the significance level


def test_readings_of_noise_alone_fail_the_verdict():
    loc = MagnetLocalizer(SENSORS, MOMENT)
    rng = np.random.default_rng(4)
    for _ in range(20):
        B = rng.normal(scale=30e-9, size=SENSORS.shape) + np.array([20e-6, -40e-6, 15e-6])
        pose = loc.solve(B)
        assert not pose.converged and pose.verdict != "ok"


def test_a_wrong_magnet_model_fails_the_chi_square_test():
    p, u = np.array([0.01, 0.02, 0.2]), np.array([0.0, 0.6, 0.8])
    B = simulate_readings(p, u, MOMENT, SENSORS, noise=30e-9, rng=0)
    right = MagnetLocalizer(SENSORS, MOMENT).solve(B)
    assert right.converged and right.verdict == "ok" and right.p_value > 1e-3
    wrong = MagnetLocalizer(SENSORS, 1.5 * MOMENT, model_error=0.0).solve(B)
    assert not wrong.converged and wrong.verdict == "residual too large for the noise"


def _ring_field(p, u):
    magpy = pytest.importorskip("magpylib")
    from scipy.spatial.transform import Rotation

    rot = Rotation.align_vectors([u], [[0.0, 0.0, 1.0]])[0]
    ring = magpy.magnet.CylinderSegment(
        polarization=(0.0, 0.0, 1.45),  # N52, the ring_magnet_moment defaults
        dimension=(3.2e-3, 6.35e-3, 9.5e-3, 0.0, 360.0),
        position=p,
        orientation=rot,
    )
    return ring.getB(SENSORS)


def test_the_dipole_assumption_against_a_finite_ring_magnet():
    """At the workspace's nearest distance (4 cm from a sensor) the dipole field of the ring
    differs from its finite-size field by at most the localizer's default model error; over the
    workspace the dipole localizer finds the ring to under a millimetre."""
    rng = np.random.default_rng(5)
    rel = []
    for _ in range(100):
        i = rng.integers(len(SENSORS))
        u, d = rng.normal(size=3), rng.normal(size=3)
        u, d = u / np.linalg.norm(u), d / np.linalg.norm(d)
        p = SENSORS[i] + 0.04 * d
        Bd = dipole_field(p, MOMENT * u, SENSORS[i : i + 1])[0]
        rel.append(np.linalg.norm(_ring_field(p, u)[i] - Bd) / np.linalg.norm(Bd))
    loc = MagnetLocalizer(SENSORS, MOMENT)
    assert max(rel) < loc.model_error
    lo, hi = loc.workspace
    errors = []
    for _ in range(50):
        p = lo + rng.uniform(size=3) * (hi - lo)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        B = _ring_field(p, u) + rng.normal(scale=30e-9, size=SENSORS.shape)
        pose = loc.solve(B + np.array([20e-6, -40e-6, 15e-6]))
        errors.append(np.linalg.norm(pose.position - p))
        assert pose.converged
    assert max(errors) < 1e-3
