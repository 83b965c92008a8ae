import itertools
import json
import subprocess
import sys
from dataclasses import replace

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

# the localizer's seeded cold solves: CI runs them again with the CPU features limited to AVX2
pytestmark = pytest.mark.statistical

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


def _cold_cases(n, seed=11):
    """n seeded cold-solve cases over the whole default workspace: any axis, 30 nT noise and
    an unknown uniform field of ~50 uT."""
    lo, hi = np.array(MagnetLocalizer(SENSORS, MOMENT).workspace)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        p = lo + rng.uniform(size=3) * (hi - lo)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        earth = rng.normal(scale=30e-6, size=3)
        yield p, simulate_readings(p, u, MOMENT, SENSORS, noise=30e-9, background=earth, rng=rng)


def _cold_solves(n, perturb=0.0, part=slice(None)):
    """Cold solves of the cases ``part`` of n: their errors [m] and verdicts. ``perturb``
    multiplies each reading by (1 + perturb N(0, 1)), drawn for all n cases in order."""
    loc = MagnetLocalizer(SENSORS, MOMENT)
    rng = np.random.default_rng(12)
    cases = [(p, B * (1 + perturb * rng.normal(size=B.shape))) for p, B in _cold_cases(n)]
    errors, verdicts = [], []
    for p, B in cases[part]:
        pose = loc.solve(B)
        errors.append(float(np.linalg.norm(pose.position - p)))
        verdicts.append(bool(pose.converged))
    return errors, verdicts


def _wrong_but_converged(n, perturb=0.0, processes=1):
    """Cold solves of n cases: the errors, how many are > 2 mm off with converged=True, and
    the fraction converged; in ``processes`` fresh interpreters running this module's
    ``_cold_solves`` on equal parts of the cases (the same cases and answers as one)."""
    if processes == 1:
        errors, verdicts = _cold_solves(n, perturb)
    else:
        edges = np.linspace(0, n, processes + 1).astype(int)
        code = (
            "import importlib.util, json, sys\n"
            "spec = importlib.util.spec_from_file_location('magnet_tests', sys.argv[1])\n"
            "m = importlib.util.module_from_spec(spec)\n"
            "spec.loader.exec_module(m)\n"
            "part = slice(int(sys.argv[4]), int(sys.argv[5]))\n"
            "print(json.dumps(m._cold_solves(int(sys.argv[2]), float(sys.argv[3]), part)))\n"
        )
        args = [__file__, str(n), repr(perturb)]
        workers = [
            subprocess.Popen(
                [sys.executable, "-c", code, *args, str(a), str(b)],
                stdout=subprocess.PIPE,
                text=True,
            )
            for a, b in itertools.pairwise(edges)
        ]
        errors, verdicts = [], []
        for w in workers:
            out, _ = w.communicate()
            assert w.returncode == 0, f"a worker failed ({w.returncode})"
            e, v = json.loads(out.strip().splitlines()[-1])
            errors += e
            verdicts += v
        assert len(errors) == n
    errors, verdicts = np.array(errors), np.array(verdicts)
    return errors, int(np.sum(verdicts & (errors > 2e-3))), float(np.mean(verdicts))


def test_1000_cold_solves_find_the_right_minimum():
    """Cold solves (no initial guess): never a wrong local minimum, never one vouched for."""
    errors, wrong, converged = _wrong_but_converged(1000)
    assert wrong == 0
    assert np.sum(errors > 5e-3) == 0  # before multi-start: 3-5 per 200
    assert errors.max() < 2e-3
    assert converged > 0.99  # false rejections at about the significance level


def test_case_435_whose_first_start_stopped_at_the_rim_of_the_axis_chart():
    """Case 435 of the seeded cold solves: its best grid start used to stop 5.9 mm off with a
    passing verdict (chi-square 20 against 0.02 at the true pose), the axis chart run off to
    its rim; on some CPUs the last bits decided it. Now neither the first start nor readings
    perturbed at 1e-13 relative (no sensor tells them apart) give anything but the pose."""
    p, B = list(_cold_cases(436))[435]
    loc = MagnetLocalizer(SENSORS, MOMENT)
    first = loc._fit(B, *loc._grid_starts(B, 1)[0])
    assert first.converged and np.linalg.norm(first.position - p) < 1e-3
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = loc.solve(B * (1 + 1e-13 * rng.normal(size=B.shape)))
        assert q.converged and np.linalg.norm(q.position - p) < 1e-3
        assert q.n_agree == 2


@pytest.mark.parametrize("degrees", [100.0, 150.0, 179.0])
def test_an_axis_beyond_the_start_hemisphere_is_reached(degrees, monkeypatch):
    """From the true position with a start axis more than 90 degrees off, the chart centred
    on the start cannot hold the answer; re-centring reaches it. Without re-centring the fit
    stops on its tolerance at the chart's rim, short of the minimum."""
    p, u = np.array([0.01, 0.03, 0.2]), np.array([0.0, 0.6, 0.8])
    B = simulate_readings(p, u, MOMENT, SENSORS, noise=0.0)
    w = np.cross(u, [1.0, 0.0, 0.0])
    w /= np.linalg.norm(w)
    t = np.radians(degrees)
    u0 = np.cos(t) * u + np.sin(t) * w
    loc = MagnetLocalizer(SENSORS, MOMENT, estimate_background=False)
    pose = loc._fit(B, p, u0, np.zeros(3))
    assert pose.converged and _angle(pose.direction, u) < 1e-6
    assert np.linalg.norm(pose.position - p) < 1e-6
    monkeypatch.setattr("continuumkit.localization.magnet.MAX_RECENTRES", 0)
    stuck = loc._fit(B, p, u0, np.zeros(3))
    assert not stuck.converged and _angle(stuck.direction, u) > 1e-3


def test_the_lowest_passing_minimum_confirmed_by_a_second_start_is_returned(monkeypatch):
    """A wrong minimum can pass the verdict (the model error is generous): a cold solve
    keeps starting until two starts agree on the passing minimum of lowest chi-square."""
    loc = MagnetLocalizer(SENSORS, MOMENT)
    _, B = next(_cold_cases(1))
    right = loc.solve(B)
    wrong = replace(right, position=right.position + np.array([0.006, 0.0, 0.0]), chi2=20.0)
    failed = replace(right, position=np.zeros(3), converged=False, verdict="x", chi2=1e9)
    poses = iter([wrong, failed, right, wrong, replace(right, position=right.position + 1e-7)])
    monkeypatch.setattr(loc, "_fit", lambda *a: next(poses))
    pose = loc.solve(B)
    assert pose.position is right.position and pose.n_agree == 2 and pose.n_starts == 5
    # the starts run out: the lowest passing minimum, unconfirmed
    poses = iter([wrong, right] + [failed] * (loc.n_starts - 2))
    pose = loc.solve(B)
    assert pose.position is right.position and pose.n_agree == 1
    assert pose.n_starts == loc.n_starts
    # none passes: the lowest residual, not converged
    poses = iter([failed] * loc.n_starts)
    pose = loc.solve(B)
    assert not pose.converged and pose.n_agree == 0


def test_one_start_has_nothing_to_confirm_it():
    _, B = next(_cold_cases(1))
    pose = MagnetLocalizer(SENSORS, MOMENT, n_starts=1).solve(B)
    assert pose.n_starts == 1 and pose.n_agree == (1 if pose.converged else 0)


@pytest.mark.slow
@pytest.mark.parametrize("perturb", [0.0, 1e-13])
def test_10000_cold_solves_never_vouch_for_a_wrong_minimum(perturb):
    _, wrong, converged = _wrong_but_converged(10_000, perturb, processes=2)
    assert wrong == 0
    assert converged > 0.99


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
