"""The plant interface and the fixed-rate loop runner."""

import time

import numpy as np
import pytest

from continuumkit.dynamics import CableRobotParameters
from continuumkit.loop import (
    LoopStats,
    Measurement,
    Plant,
    Recorder,
    SimulatedClock,
    WallClock,
    run_loop,
)
from continuumkit.sim.cable_robot import CableRobotPlant, CableRobotRig


class Integrator:
    """x' = u, measured exactly: the simplest plant."""

    rate = 100.0

    def __init__(self):
        self.x, self.k = 0.0, 0

    def step(self, u):
        self.x += float(u) / self.rate
        self.k += 1
        return Measurement(self.k / self.rate, {"x": self.x})


def test_a_generator_policy_closes_the_loop_and_ends_when_it_returns():
    seen = []

    def policy(target=1.0, gain=20.0, n=300):
        m = yield 0.0
        for _ in range(n - 1):
            seen.append(m.t)
            m = yield gain * (target - m["x"])

    plant = Integrator()
    stats = run_loop(plant, policy())
    assert stats.n_steps == 300 and plant.k == 300
    assert abs(plant.x - 1.0) < 1e-6  # first-order convergence at gain 20 over 3 s
    np.testing.assert_allclose(np.diff(seen), 0.01)


def test_an_object_policy_and_max_steps():
    class Hold:
        def __init__(self):
            self.observed = 0

        def command(self):
            return 1.0

        def observe(self, m):
            self.observed += 1

    pol = Hold()
    stats = run_loop(Integrator(), pol, max_steps=25)
    assert stats.n_steps == pol.observed == 25
    assert stats.overruns == 0


def test_the_wall_clock_paces_and_reports_overruns():
    class Slow(Integrator):
        rate = 200.0  # 5 ms period

        def step(self, u):
            time.sleep(0.015)  # always longer than the period
            return super().step(u)

    def hold():
        while True:
            yield 0.0

    stats = run_loop(Slow(), hold(), clock=WallClock(), max_steps=6)
    assert stats.n_steps == 6 and stats.overruns == 6
    assert stats.summary()["overruns"] == 6.0
    assert max(stats.late_s) > 0  # the ticks started late


def test_bad_plants_and_policies_are_refused():
    with pytest.raises(TypeError, match="step"):
        run_loop(object(), iter([]))
    with pytest.raises(TypeError, match="policy must"):
        run_loop(Integrator(), [1.0, 2.0])
    with pytest.raises(ValueError, match="rate must be > 0"):
        run_loop(Integrator(), iter(()), rate=0.0)


def test_the_simulators_are_plants():
    rig = CableRobotRig(CableRobotPlant(CableRobotParameters()), pretension=1.0)
    assert isinstance(rig, Plant) and isinstance(Integrator(), Plant)
    # open loop through the runner = the plant's own open-loop simulation
    pulls = np.tile([3.0, 1.0, 1.0], (40, 1))

    def open_loop():  # the measurements are not used: open loop
        for u in pulls:
            _ = yield u

    plant = rig.plant
    recorder = Recorder(rig)
    run_loop(recorder, open_loop())
    tips = [np.asarray(m.truth["tip"]) for m in recorder.measurements]
    ref = plant.simulate(pulls, initial_state=plant.rest_state(1.0))
    np.testing.assert_allclose(np.array(tips), ref.tip_position[1:], atol=1e-12)
    assert isinstance(SimulatedClock().wait_until(3.0), float)
    assert LoopStats(rate=10.0).summary()["steps"] == 0.0


def test_the_ros2_node_example_loads_without_ros():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "examples" / "ros2_node.py"
    spec = importlib.util.spec_from_file_location("ros2_node", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # rclpy is imported only inside main()
    assert callable(mod.main) and hasattr(mod.RosRobot, "step")
    # its policy runs against any plant that reports the array's fields
    from continuumkit.localization import (
        MagnetLocalizer,
        ring_magnet_moment,
        sensor_array,
        simulate_readings,
    )

    S, mag = sensor_array(), ring_magnet_moment()

    class Tip:  # the tip moves as the first three commands (a stand-in robot), magnet along z
        rate = 20.0

        def step(self, q):
            p = np.array([0.0, 0.02, 0.2]) + np.asarray(q)[:3]
            return Measurement(0.0, {"fields": simulate_readings(p, [0, 0, 1], mag, S, noise=0)})

    loc = MagnetLocalizer(S, mag)
    pol = mod.reaching_policy(loc, np.zeros(4), np.eye(3, 4), target=np.array([0.01, 0.02, 0.21]))
    stats = run_loop(Tip(), pol, max_steps=40)
    assert stats.n_steps == 40
