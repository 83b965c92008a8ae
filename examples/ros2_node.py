"""A ROS 2 node that runs a continuumkit loop on a real robot (a skeleton to adapt).

The node wraps the robot as a :class:`continuumkit.loop.Plant`: ``step(command)`` publishes the
command and returns the latest measurement the subscriptions received. The control law is a
loop policy (here: the magnet localizer feeding an online-Jacobian resolved-rate controller of a
growing robot); :func:`continuumkit.loop.run_loop` runs it on the wall clock at the loop rate
and reports overruns. Topic names, message types and the sensor geometry are the same as in a
``continuumkit replay`` configuration, so a recorded run can be replayed with the same settings.

Run it (ROS 2 sourced, ``pip install continuumkit``; rclpy comes with ROS, it is not a
dependency of continuumkit)::

    python examples/ros2_node.py --sensors 8 --rate 20
"""

from __future__ import annotations

import argparse
import threading

import numpy as np

from continuumkit.control import OnlineJacobian
from continuumkit.localization import MagnetLocalizer, ring_magnet_moment, sensor_array
from continuumkit.loop import Measurement, WallClock, run_loop


class RosRobot:
    """The plant: the latest magnetometer readings in, actuator commands out."""

    def __init__(self, node, n_sensors: int, rate: float):
        from sensor_msgs.msg import MagneticField
        from std_msgs.msg import Float64MultiArray

        self.node, self.rate = node, rate
        self._lock = threading.Lock()
        self._fields = np.full((n_sensors, 3), np.nan)
        self._stamp = 0.0
        self._cmd = node.create_publisher(Float64MultiArray, "/robot/command", 10)
        self._msg_type = Float64MultiArray
        for i in range(n_sensors):
            node.create_subscription(
                MagneticField, f"/array/sensor_{i}", lambda m, i=i: self._on_field(i, m), 10
            )

    def _on_field(self, i, msg):
        with self._lock:
            f = msg.magnetic_field
            self._fields[i] = (f.x, f.y, f.z)
            self._stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    def step(self, command) -> Measurement:
        self._cmd.publish(self._msg_type(data=[float(c) for c in command]))
        with self._lock:  # the newest complete reading of the array
            return Measurement(self._stamp, {"fields": self._fields.copy()})


def reaching_policy(localizer, q0, J0, target, gain=0.5, step_limit=2e-3):
    """Resolved-rate reaching with the corrected online Jacobian (a generator policy)."""
    est = OnlineJacobian(J0, orientation="tangent")
    q, pose = np.asarray(q0, float), None
    m = yield q
    x_prev = t_prev = None
    dq = np.zeros_like(q)  # the step that led to the current measurement
    while True:
        if np.all(np.isfinite(m["fields"])):
            pose = localizer.solve(m["fields"], pose)  # warm start from the last pose
            x, t = pose.position, pose.direction
            if x_prev is not None:
                est.update(dq, x - x_prev, t_prev, t)
            x_prev, t_prev = x, t
            dq = est.command(gain * (target - x), step_limit=step_limit)
        else:  # the array has not reported yet: hold
            dq = np.zeros_like(q)
        q = q + dq
        m = yield q


def main():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensors", type=int, default=8)
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()

    rclpy.init()
    node = Node("continuumkit_loop")
    robot = RosRobot(node, args.sensors, args.rate)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)  # callbacks beside the loop
    spinner.start()

    localizer = MagnetLocalizer(sensor_array(), ring_magnet_moment(), estimate_background=True)
    J0 = np.eye(3, 4) * 1e-5  # replace with your finite-difference Jacobian
    policy = reaching_policy(localizer, np.zeros(4), J0, target=np.array([0.0, 0.02, 0.25]))
    stats = run_loop(robot, policy, clock=WallClock(), max_steps=args.steps)
    node.get_logger().info(f"loop: {stats.summary()}")
    rclpy.shutdown()


if __name__ == "__main__":
    main()
