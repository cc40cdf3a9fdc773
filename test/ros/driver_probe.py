"""
A stand-in robot driver in a process of its own, for the shutdown tests.

Run:  python driver_probe.py OUT [MAX_SECONDS]

Publishes a joint state far from the reference every 5 ms on ``/joint_states``
(no velocity, no effort) and writes each command it receives on
``/effort_controller/commands`` to ``OUT``, one line of comma-separated values,
flushed at once; exits on SIGTERM or SIGINT, or after ``MAX_SECONDS``.

A process of its own, not a node of the test process: the commands the test
checks are the ones a driver on the wire would see, whatever earlier tests
left in the test process's DDS participants.
"""

import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


def main() -> int:
    out = open(sys.argv[1], 'w', buffering=1)
    max_seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 600.0
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node('driver_probe')
    node.create_subscription(
        Float64MultiArray, '/effort_controller/commands',
        lambda m: out.write(','.join(repr(float(v)) for v in m.data) + '\n'),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    pub = node.create_publisher(JointState, '/joint_states', 10)

    def publish_state() -> None:
        msg = JointState()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.name = ['joint1', 'joint2']
        msg.position = [1.5, -1.0]      # far from the reference: a non-zero torque
        pub.publish(msg)

    node.create_timer(0.005, publish_state)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = time.monotonic() + max_seconds
    try:
        while not stop and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
    except ExternalShutdownException:
        pass
    out.close()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
