"""Cable-driven robot: observer + controller step time vs the 150 Hz budget; simulation speed."""

from __future__ import annotations

import time

import jax
import numpy as np

from continuumkit.bench import BenchResult, median_time, register
from continuumkit.dynamics import (
    CableDrivenModel,
    HighGainObserver,
    ReferenceIntegralController,
)
from continuumkit.sim.cable_robot import CableRobotPlant, step_pulls

BUDGET_US = 1e6 / 150.0


@register("cable-dynamics")
def bench(quick: bool) -> list[BenchResult]:
    model = CableDrivenModel()
    obs = HighGainObserver(model)
    ctrl = ReferenceIntegralController(model)
    s = model.equilibrium([2.0, 0.5, 0.5])
    q, qd, pull, xt = s[4:7], np.zeros(3), np.array([2.0, 0.5, 0.5]), np.array([0.2, -0.1])
    obs.reset(q, pull)
    ctrl.reset()
    dt = 1 / 150

    def loop_step():
        x_hat = obs.update(q, qd, pull, dt)
        return ctrl.update(xt, q, qd, x_hat=x_hat)

    t0 = time.perf_counter()
    loop_step()
    compile_s = time.perf_counter() - t0
    repeats = 5 if quick else 9
    t_np = median_time(loop_step, repeats, 50)

    @jax.jit
    def core(z, c):
        z = obs.step_fn(z, q, qd, pull, dt)
        c, u = ctrl.step(c, xt, q, qd, obs.estimate(z)[0])
        return z, c, u

    z, c = obs.state_, ctrl.init()
    jax.block_until_ready(core(z, c))
    t_core = median_time(lambda: jax.block_until_ready(core(z, c)), repeats, 200)

    pulls = step_pulls(6.0, hold=1.0 if quick else 4.0, rest=0.5 if quick else 4.0)
    sim_s = pulls.shape[0] * dt
    t0 = time.perf_counter()
    model.simulate(pulls, dt)
    model_compile = time.perf_counter() - t0
    t_model = median_time(lambda: model.simulate(pulls, dt), 3 if quick else 5)
    plant = CableRobotPlant()
    t0 = time.perf_counter()
    plant.simulate(pulls)
    plant_compile = time.perf_counter() - t0
    t_plant = median_time(lambda: plant.simulate(pulls), 1 if quick else 3)
    return [
        BenchResult(
            "cable observer + controller step (NumPy update API)",
            1e6 * t_np,
            "us",
            target=BUDGET_US,
            higher_is_better=False,
            compile_s=compile_s,
            repeats=repeats,
            notes="target: the 150 Hz loop period",
        ),
        BenchResult(
            "cable observer + controller step (jitted core)",
            1e6 * t_core,
            "us",
            target=BUDGET_US,
            higher_is_better=False,
            repeats=repeats,
        ),
        BenchResult(
            "cable CC dynamic model simulation (ROS2, 8 x 150 Hz)",
            sim_s / t_model,
            "sim s / wall s",
            compile_s=model_compile,
            repeats=3 if quick else 5,
        ),
        BenchResult(
            "cable truth plant simulation (10-link PRB, ROS2-W, 4 x 150 Hz)",
            sim_s / t_plant,
            "sim s / wall s",
            compile_s=plant_compile,
            repeats=1 if quick else 3,
        ),
    ]
