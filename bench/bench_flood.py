"""
Benchmark the controller's rate under floods of joint states it must refuse (issue 20 row 9).

Run:  python bench/bench_flood.py [--duration 10] [--tree LABEL=PATH ...]

For each source tree (this checkout by default; ``--tree before=/path`` adds
another, run from the same interpreter with ``PYTHONPATH`` set to it), one
after the other in one run, the ``controller`` node runs in a subprocess at
1 kHz (law ``proposed``, timer trigger, the defaults) and this process feeds
it joint states from a paced thread, in three phases:

* ``normal``: one state per millisecond;
* ``duplicates``: each state published twice (a driver that sends every
  message twice: half the samples are duplicates to refuse);
* ``zero stamps``: ``loop.stamp_source: header``, each state followed by a
  copy with a zero stamp (every copy refused).

Each phase runs ``--repeat`` times, the trees and phases interleaved, and the
medians are reported: the controller's command rate (from its ``commands``
diagnostics counter over the window), the ratio to the ``normal`` phase of
the same tree, the controller's steps per second, and the controller
process's CPU share (``/proc``).  The node's timer and the feed both run at
1 kHz on different clocks, so a rate below 1000/s in every phase is the beat
between them and the machine's load, not the flood.  A micro
benchmark of one refused-sample warning compares rclpy's
``throttle_duration_sec`` with :class:`tdectl_ros.ros.rarelog.RareLog`.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

from machine import describe
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def run_phase(tree: Path, phase: str, duration: float, domain: int, warmup: float):
    """Return ``(commands per second, CPU share of one core, refused counters)``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONPATH=str(tree),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    params = ['-p', 'diagnostics.period:=0.5']
    if phase == 'zero stamps':
        params += ['-p', 'loop.stamp_source:=header']
    proc = subprocess.Popen([sys.executable, '-m', 'tdectl_ros.ros.controller_node',
                             '--ros-args', *params], env=env, cwd=str(tree),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node('flood_feeder', context=ctx)
    pub = node.create_publisher(JointState, '/joint_states', 10)
    latest = {}

    def on_diag(msg):
        for st in msg.status:
            if 'control loop' in st.name:
                latest.update({kv.key: kv.value for kv in st.values})
                latest['_t'] = time.monotonic()

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    stop = threading.Event()

    def feed():
        clock = node.get_clock()
        msg = JointState()
        msg.name, msg.position = ['joint1', 'joint2'], [0.1, 0.2]
        zero = JointState().header.stamp
        due = time.monotonic()
        while not stop.is_set():
            msg.header.stamp = clock.now().to_msg()
            pub.publish(msg)
            if phase == 'duplicates':
                pub.publish(msg)
            elif phase == 'zero stamps':
                msg.header.stamp = zero
                pub.publish(msg)
            due += 1e-3
            pause = due - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            elif pause < -0.05:
                due = time.monotonic()          # fell behind: no burst to catch up

    feeder = threading.Thread(target=feed, daemon=True)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + 180.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        feeder.start()
        end_warm = time.monotonic() + warmup
        while time.monotonic() < end_warm or latest.get('backend') not in ('numba', 'python'):
            ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError(f'{tree}: no diagnostics from the controller')
        first = dict(latest)
        cpu0, t0 = _cpu_seconds(proc.pid), time.monotonic()
        while time.monotonic() < t0 + duration:
            ex.spin_once(timeout_sec=0.05)
        last = dict(latest)
        cpu1, t1 = _cpu_seconds(proc.pid), time.monotonic()
    finally:
        stop.set()
        if feeder.is_alive():
            feeder.join()
        proc.terminate()
        proc.wait(timeout=30)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()   # the DDS participant too, not at garbage collection
    span = last['_t'] - first['_t']
    rate = (int(last['commands']) - int(first['commands'])) / span
    counts = {k: (int(last.get(k, 0)) - int(first.get(k, 0))) / span
              for k in ('duplicates', 'zero_stamps', 'steps')}
    return rate, (cpu1 - cpu0) / (t1 - t0), counts, last.get('backend', '?')


def log_micro(n: int = 5000):
    """Return µs per call of a throttled rclpy warning and of RareLog, one after the other."""
    import rclpy
    from rclpy.context import Context
    from tdectl_ros.ros.rarelog import RareLog

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('log_micro', context=ctx)
    logger = node.get_logger()
    rare = RareLog(logger)
    t = time.perf_counter()
    for _ in range(n):
        logger.warning('joint state not used: duplicate', throttle_duration_sec=1.0)
    a = (time.perf_counter() - t) / n
    t = time.perf_counter()
    for _ in range(n):
        rare.warning('duplicate', 'joint state not used: duplicate')
    b = (time.perf_counter() - t) / n
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    ctx.destroy()   # the DDS participant too, not at garbage collection
    return a * 1e6, b * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=10.0, help='window per phase, s')
    ap.add_argument('--warmup', type=float, default=3.0, help='feed before the window, s')
    ap.add_argument('--repeat', type=int, default=3, help='runs of each phase (medians)')
    ap.add_argument('--tree', action='append', default=[],
                    help='LABEL=PATH of another source tree to run first (e.g. before=...)')
    args = ap.parse_args()
    trees = [tuple(t.split('=', 1)) for t in args.tree] + [('this', str(ROOT))]
    print(describe())
    print(f'command: python bench/bench_flood.py --duration {args.duration:g} '
          f'--repeat {args.repeat} ' + ' '.join(f'--tree {t}' for t in args.tree))
    phases = ('normal', 'duplicates', 'zero stamps')
    runs = {(label, phase): [] for label, _ in trees for phase in phases}
    domain = 150 + os.getpid() % 50
    for r in range(args.repeat):
        for label, path in trees:
            for phase in phases:
                domain += 1
                runs[label, phase].append(run_phase(Path(path), phase, args.duration, domain,
                                                    args.warmup))
                rate, cpu, counts, backend = runs[label, phase][-1]
                print(f'  run {r + 1}: {label}, {phase}: {rate:.0f} commands/s, '
                      f'{counts["steps"]:.0f} steps/s, CPU {100 * cpu:.0f} %, {backend}',
                      flush=True)
    print()
    print('| tree | phase | commands/s | vs normal | steps/s | refused/s | controller CPU |')
    print('|---|---|---|---|---|---|---|')
    for label, _ in trees:
        normal = float(np.median([x[0] for x in runs[label, 'normal']]))
        for phase in phases:
            rows = runs[label, phase]
            rate = float(np.median([x[0] for x in rows]))
            steps = float(np.median([x[2]['steps'] for x in rows]))
            refused = float(np.median([x[2]['duplicates'] + x[2]['zero_stamps']
                                       for x in rows]))
            cpu = float(np.median([x[1] for x in rows]))
            print(f'| {label} | {phase} | {rate:.0f} | {rate / normal:.3f} | {steps:.0f} | '
                  f'{refused:.0f} | {100 * cpu:.0f} % |')
    throttled, rare = log_micro()
    print()
    print(f'one refused-sample warning: rclpy throttle_duration_sec {throttled:.1f} us, '
          f'RareLog {rare:.2f} us (ratio {throttled / rare:.0f})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
