"""
What one command publish costs the controller's thread, against whom it is sent to.

Run:  python bench/bench_publish.py [--count 5000]

In one run, one after the other: a bare rclpy publisher (this process, the
command topic's QoS: reliable, depth 1) publishes ``--count`` commands of the
controller's shape (``Float64MultiArray``, 2 efforts, the label) at ~1 kHz,
alternately as the message object (``Float64ArrayAdapter.message``, which
rclpy converts) and as the bytes the node publishes
(``Float64ArrayAdapter.payload``: the same command serialized directly), each
timed from its build to the return of ``publish()``

1. to a bare subscriber process (a ``SingleThreadedExecutor`` doing nothing
   else): the floor of rclpy and Fast DDS on this machine;
2. to ``sim_robot`` (its own 1 kHz loop, publishing joint states): the
   subscriber the controller has in the benchmarks and the tests.

The time of ``publish()`` is what the controller's callback pays before its
command is on the wire (``rmw_fastrtps`` publishes synchronously); its p50 is
compared with the controller's "callback start -> publish" p50 of
``bench/bench_nodes.py``, which contains it.
"""

import argparse
import os
import subprocess
import sys
import time

from machine import describe
import numpy as np

SUBSCRIBER = """
import time, rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray
from tdectl_ros.ros.qos import profile
ctx = Context(); rclpy.init(context=ctx)
node = rclpy.create_node('bench_publish_sub', context=ctx)
node.create_subscription(Float64MultiArray, '/effort_controller/commands', lambda m: None,
                         profile('commands_in'))
ex = SingleThreadedExecutor(context=ctx); ex.add_node(node)
end = time.monotonic() + float(__import__('sys').argv[1])
while time.monotonic() < end:
    ex.spin_once(timeout_sec=0.1)
"""


def publish_times(count: int, subscriber: list) -> np.ndarray:
    """
    Start ``subscriber``, publish ``count`` commands at ~1 kHz; return µs per publish.

    Rows: the message object's build + ``publish()``; the bytes' build +
    ``publish()`` (alternating, so both see the same machine).
    """
    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import Float64MultiArray

    from tdectl_ros import wire
    from tdectl_ros.ros.adapters import Float64ArrayAdapter
    from tdectl_ros.ros.qos import profile

    sub = subprocess.Popen(subscriber, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           env=dict(os.environ))
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('bench_publish', context=ctx)
        pub = node.create_publisher(Float64MultiArray, wire.COMMAND_TOPIC, profile('command'))
        deadline = time.monotonic() + 120.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(2.0)                 # the subscriber's process settled (its kernels loaded)
        adapter = Float64ArrayAdapter(['j1', 'j2'])
        u = np.zeros(2)
        out = ([], [])
        for k in range(count):
            t0 = time.perf_counter_ns()
            if k % 2:
                pub.publish(adapter.payload(u, answer_ns=123456789, seq=k)[0])
            else:
                pub.publish(adapter.message(u, answer_ns=123456789, seq=k)[0])
            out[k % 2].append((time.perf_counter_ns() - t0) / 1e3)
            time.sleep(0.0008)
        node.destroy_node()
        skip = count // 20                       # the first tenth of the run: settling
        return np.array(out[0][skip:]), np.array(out[1][skip:])
    finally:
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()
        sub.terminate()
        try:
            sub.wait(10)
        except subprocess.TimeoutExpired:
            sub.kill()


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('--count', type=int, default=5000)
    args = parser.parse_args()
    print(describe())
    print(f'command: python bench/bench_publish.py --count {args.count}')
    seconds = args.count * 1e-3 + 60.0
    config = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                          'recommended.yaml')
    runs = [('a bare subscriber process', [sys.executable, '-c', SUBSCRIBER, str(seconds)]),
            ('sim_robot (1 kHz loop, joint states out)',
             [sys.executable, '-m', 'tdectl_ros.ros.sim_node', '--ros-args', '--params-file',
              config, '-p', f'sim.duration:={seconds}'])]
    print()
    print('| command publish to | message: build + publish() p50 / p90 / p99 | bytes: build + '
          'publish() p50 / p90 / p99 | bytes / message, p50 |')
    print('|---|---|---|---|')
    for label, cmd in runs:
        rows = [np.percentile(t, [50, 90, 99]) for t in publish_times(args.count, cmd)]
        cells = ' | '.join(f'{a:.1f} / {b:.1f} / {c:.1f} µs' for a, b, c in rows)
        print(f'| {label} | {cells} | {rows[1][0] / rows[0][0]:.2f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
