"""
Benchmark of the recorder: 3 topics at 1 kHz into a bag.

The recorder runs as its own process (``python -m tdectl_ros.ros.recorder_node``);
this process publishes ``/joint_states`` (2 joints), ``/effort_controller/commands``
and ``/tde_controller/state`` (16 x 2 matrix) at 1 kHz, reliable, depth 1000,
for ``--duration`` s.  Reported: messages published and recorded (lost =
difference), the recorder's CPU time over the publishing window divided by
the window (share of one core), and bag bytes per second.

    python bench/bench_recorder.py --duration 30
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def main(argv=None) -> int:
    """Run the benchmark and print one line per result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=30.0)
    parser.add_argument('--rate', type=float, default=1000.0)
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 101))

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from tdectl_ros.analysis.bag import read_bag
    from tdectl_ros.wire import joint_label, signal_label, STATE_SIGNALS

    topics = ['/joint_states', '/effort_controller/commands', '/tde_controller/state']
    out = Path(tempfile.mkdtemp(prefix='bench_rec_'))
    proc = subprocess.Popen(
        [sys.executable, '-m', 'tdectl_ros.ros.recorder_node', '--ros-args',
         '-p', f'recorder.output_dir:={out}', '-p', 'recorder.bag_name:=run',
         '-p', f'recorder.topics:=[{",".join(topics)}]',
         '-p', 'recorder.discovery_period:=0.1'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node('bench_talker')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(JointState, topics[0], qos),
            node.create_publisher(Float64MultiArray, topics[1], qos),
            node.create_publisher(Float64MultiArray, topics[2], qos)]
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    deadline = time.monotonic() + 30.0
    while not all(p.get_subscription_count() for p in pubs):
        if time.monotonic() > deadline or proc.poll() is not None:
            print('recorder did not subscribe', file=sys.stderr)
            proc.kill()
            return 1
        ex.spin_once(timeout_sec=0.05)

    js = JointState()
    js.name = ['joint1', 'joint2']
    cmd = Float64MultiArray()
    st = Float64MultiArray()
    S = len(STATE_SIGNALS)
    st.layout.dim = [MultiArrayDimension(label=signal_label(), size=S, stride=2 * S),
                     MultiArrayDimension(label=joint_label(js.name), size=2, stride=2)]
    sent = 0
    n_total = int(args.duration * args.rate)
    cpu0, t0 = _cpu_seconds(proc.pid), time.monotonic()
    while sent < n_total:
        due = min(n_total, int((time.monotonic() - t0) * args.rate) + 1)
        while sent < due:
            x = 1e-3 * sent
            js.header.stamp.sec, js.header.stamp.nanosec = divmod(sent * 1_000_000, 10**9)
            js.position, js.velocity, js.effort = [x, -x], [1.0, 2.0], [3.0, 4.0]
            cmd.data = [x, -x]
            st.data = [x] * (2 * S)
            for p, m in zip(pubs, (js, cmd, st)):
                p.publish(m)
            sent += 1
        time.sleep(max(0.0, t0 + sent / args.rate - time.monotonic()))
    from rclpy.duration import Duration
    for p in pubs:
        p.wait_for_all_acked(Duration(seconds=10.0))
    wall = time.monotonic() - t0
    cpu = _cpu_seconds(proc.pid) - cpu0
    # Let the recorder drain its queues: poll its CPU time until it stops rising.
    last = -1.0
    while _cpu_seconds(proc.pid) != last:
        last = _cpu_seconds(proc.pid)
        time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)
    bag = read_bag(out / 'run', require=())
    recorded = {t: i.count for t, i in bag.topics.items()}
    size = sum(f.stat().st_size for f in (out / 'run').iterdir())
    print(f'published per topic: {sent} in {wall:.2f} s ({sent / wall:.1f} Hz)')
    for t in topics:
        print(f'  {t}: recorded {recorded.get(t, 0)}, lost {sent - recorded.get(t, 0)}')
    print(f'recorder CPU: {cpu:.2f} s over {wall:.2f} s = {100.0 * cpu / wall:.1f} % of one core')
    print(f'bag: {size} bytes, {size / wall / 1024:.1f} KiB/s '
          f'({size / (3 * sent):.0f} bytes per message)')
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
