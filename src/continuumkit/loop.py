"""One plant interface and one fixed-rate loop runner for every closed loop.

A **plant** is anything that takes a command and answers with a timestamped measurement: each
simulator in [`continuumkit.sim`][continuumkit.sim] and, in a page of code, a real robot (see
``examples/ros2_node.py``)::

    class MyRobot:                       # the whole protocol
        rate = 20.0                      # Hz: the loop's period is 1 / rate
        def step(self, command):         # apply the command, return what the sensors say
            self.driver.send(command)
            return Measurement(t=self.driver.stamp(), values={"tip": self.tracker.read()})

A **policy** is the control law. Either an object with ``command()`` (the next command, or
None to stop) and ``observe(measurement)``, or, often simpler, a generator that yields a command
and receives the measurement that followed it (``return`` ends the loop)::

    def policy():
        m = yield q0                    # first command, first measurement
        while True:
            m = yield q + J_pinv @ (target - m.values["tip"])

Each tick of the loop: wait for the tick's time, ask the policy for a command, step the plant,
hand the measurement to the policy. Whatever the policy does in ``observe`` (e.g. queue a sample
for a background learner) happens before the wait, so background work gets the rest of the
period.

`run_loop` runs a policy against a plant at the plant's rate on a clock: a
`SimulatedClock` (a simulator: no waiting, time advances one period per step) or a
`WallClock` (a real robot, or a simulator with background work that must keep pace), and
reports overruns (a step whose policy and plant took longer than the period).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "LoopStats",
    "Measurement",
    "Plant",
    "Recorder",
    "SimulatedClock",
    "WallClock",
    "as_policy",
    "run_loop",
]


@dataclass(frozen=True)
class Measurement:
    """What a plant reports after a step.

    Attributes:
        t: time of the measurement [s] (the plant's clock).
        values: named measurements, e.g. ``{"tip": (3,), "tangent": (3,)}``.
        truth: a simulator's ground truth (empty for a real robot); never for the policy to use.
    """

    t: float
    values: Mapping[str, Any]
    truth: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, key):
        return self.values[key]


@runtime_checkable
class Plant(Protocol):
    """A commandable system: ``rate`` [Hz] and ``step(command) -> Measurement``."""

    rate: float

    def step(self, command) -> Measurement: ...


class SimulatedClock:
    """Simulation time: every tick is exactly one period later, and nothing waits."""

    def __init__(self):
        self.t = 0.0

    def start(self) -> None:
        self.t = 0.0

    def wait_until(self, t: float) -> float:
        """Advance to ``t``; returns how late the tick is (always 0)."""
        self.t = t
        return 0.0


class WallClock:
    """Real time (``time.perf_counter``): a tick sleeps until its time, or reports lateness."""

    def start(self) -> None:
        self._t0 = time.perf_counter()

    def wait_until(self, t: float) -> float:
        """Sleep until ``t`` seconds after `start`; returns how late it already was [s]."""
        now = time.perf_counter() - self._t0
        if now < t:
            time.sleep(t - now)
            return 0.0
        return now - t


@dataclass
class LoopStats:
    """How a loop ran.

    Attributes:
        rate: the loop rate [Hz]; n_steps: plant steps taken.
        step_s: (n_steps,) wall time of each step (policy + plant) [s].
        overruns: steps that took longer than the period; late_s: how late each tick started.
    """

    rate: float
    n_steps: int = 0
    step_s: list = field(default_factory=list)
    late_s: list = field(default_factory=list)

    @property
    def period(self) -> float:
        return 1.0 / self.rate

    @property
    def overruns(self) -> int:
        return int(np.sum(np.asarray(self.step_s) > self.period))

    def summary(self) -> dict[str, float]:
        s = np.asarray(self.step_s) if self.step_s else np.zeros(1)
        return {
            "loop_rate_hz": self.rate,
            "steps": float(self.n_steps),
            "step_median_ms": 1e3 * float(np.median(s)),
            "step_max_ms": 1e3 * float(np.max(s)),
            "overruns": float(self.overruns),
            "late_max_ms": 1e3 * float(max(self.late_s, default=0.0)),
        }


class _GeneratorPolicy:
    """A generator policy (yield command, receive measurement) as command/observe."""

    def __init__(self, gen):
        self._gen, self._started, self._m = gen, False, None

    def command(self):
        try:
            if not self._started:
                self._started = True
                return next(self._gen)
            return self._gen.send(self._m)
        except StopIteration:
            return None

    def observe(self, measurement) -> None:
        self._m = measurement


def as_policy(policy):
    """``policy`` with ``command()``/``observe(m)``: itself, or a generator adapted."""
    if callable(getattr(policy, "command", None)) and callable(getattr(policy, "observe", None)):
        return policy
    if hasattr(policy, "send") and hasattr(policy, "__next__"):
        return _GeneratorPolicy(policy)
    raise TypeError(
        "policy must have command() and observe(measurement), or be a generator that yields "
        "commands and receives measurements"
    )


class Recorder:
    """A plant that keeps every measurement it returns (``measurements``): for evaluating a run
    against the simulator's truth afterwards, without the policy seeing it."""

    def __init__(self, plant):
        self.plant, self.rate, self.measurements = plant, plant.rate, []

    def step(self, command) -> Measurement:
        m = self.plant.step(command)
        self.measurements.append(m)
        return m


def run_loop(
    plant: Plant,
    policy,
    *,
    clock=None,
    max_steps: int | None = None,
    rate: float | None = None,
) -> LoopStats:
    """Run ``policy`` against ``plant`` at a fixed rate (see the module docstring).

    Each tick k: wait until k / rate on the clock; ``command = policy.command()`` (None ends
    the loop); ``measurement = plant.step(command)``; ``policy.observe(measurement)``.

    Args:
        plant: has ``rate`` [Hz] and ``step(command) -> Measurement``.
        policy: an object with ``command``/``observe`` or a generator (module docstring).
        clock: `SimulatedClock` (default) or `WallClock`.
        max_steps: an upper bound on the steps.
        rate: overrides ``plant.rate``.

    Returns:
        `LoopStats`: per-step times, lateness of each tick, overruns.
    """
    if not callable(getattr(plant, "step", None)):
        raise TypeError("plant must have a step(command) -> Measurement method")
    rate = float(rate if rate is not None else getattr(plant, "rate", 0.0))
    if not rate > 0:
        raise ValueError(f"rate must be > 0 Hz (the plant's or given), got {rate}")
    policy = as_policy(policy)
    clock = SimulatedClock() if clock is None else clock
    stats = LoopStats(rate=rate)
    clock.start()
    k = 0
    while max_steps is None or k < max_steps:
        late = clock.wait_until(k / rate)
        t0 = time.perf_counter()
        command = policy.command()
        if command is None:
            break
        policy.observe(plant.step(command))
        stats.step_s.append(time.perf_counter() - t0)
        stats.late_s.append(late)
        k += 1
        stats.n_steps = k
    return stats
