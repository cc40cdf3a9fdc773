"""
Time from launching ``sim_robot`` + ``controller`` to the first effort command, cold and warm.

Run:  python bench/bench_startup.py [--repeat 3] [--law proposed]

Each run starts both executables (the console scripts of this install, as ``ros2
run`` would) at the same instant in a fresh ROS domain and records, in a probe
node of this process, when the first command on ``/effort_controller/commands``
arrives and when the controller reports that it steps on the compiled kernels.
*cold*: an empty numba cache (``NUMBA_CACHE_DIR`` set to a new directory: what a
fresh colcon build or pip install has); *warm*: the same directory again.  The
nodes start on the CPython kernels and switch to numba in the background, so the
first command does not wait for a compile.
"""

import argparse
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from machine import describe
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def one_run(cache: str, domain: int, law: str, timeout: float = 180.0):
    """Return (first command s, switch-to-numba s or None, controller log) of one launch."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('startup_probe', context=ctx)
    first = []
    node.create_subscription(Float64MultiArray, '/effort_controller/commands',
                             lambda m: first.append(time.monotonic()) if not first else None,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    logs = tempfile.TemporaryFile()
    args = ['--ros-args', '-p', f'law:={law}'] if law != 'proposed' else []
    t0 = time.monotonic()
    wall0 = time.time()
    sim = subprocess.Popen([str(BIN / 'sim_robot')], env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    ctrl = subprocess.Popen([str(BIN / 'controller'), *args], env=env, stdout=logs,
                            stderr=subprocess.STDOUT)
    switched = None
    try:
        deadline = t0 + timeout
        while time.monotonic() < deadline and (not first or switched is None):
            ex.spin_once(timeout_sec=0.01)
            if switched is None:
                logs.seek(0)
                if b'numba kernels' in logs.read():
                    switched = time.monotonic() - t0
    finally:
        for p in (ctrl, sim):
            p.send_signal(2)
        for p in (ctrl, sim):
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()   # the DDS participant too, not at garbage collection
    logs.seek(0)
    text = logs.read().decode()
    marks = []
    for line in text.splitlines():
        if line.startswith('[INFO] [') or line.startswith('[WARN] ['):
            stamp = float(line.split('] [')[1].rstrip(']'))
            marks.append(f'{stamp - wall0:.2f} s {line.split("]: ", 1)[-1][:60]}')
    return (first[0] - t0 if first else float('nan')), switched, '\n'.join(marks)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--law', default='proposed')
    args = parser.parse_args()
    print(describe())
    print(f'command: python bench/bench_startup.py --repeat {args.repeat} --law {args.law}')
    rows = []
    for r in range(args.repeat):
        cache = tempfile.mkdtemp(prefix='tdectl-numba-')
        try:
            for label in ('cold', 'warm'):
                cmd, sw, log = one_run(cache, 60 + 2 * r + (label == 'warm'), args.law)
                rows.append((label, cmd, sw))
                print(f'run {r + 1} {label}: first command {cmd:.2f} s after launch; '
                      f'numba kernels in use after {sw if sw is None else round(sw, 2)} s')
                if os.environ.get('BENCH_VERBOSE'):
                    print(log)
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    print()
    print('| cache | first command after launch, median (min-max) | on numba after, median |')
    print('|---|---|---|')
    for label in ('cold', 'warm'):
        cmds = [c for lab, c, _ in rows if lab == label]
        sws = [s for lab, _, s in rows if lab == label and s is not None]
        print(f'| {label} | {statistics.median(cmds):.2f} s ({min(cmds):.2f}-{max(cmds):.2f}) | '
              f'{statistics.median(sws):.1f} s |' if sws else f'| {label} | ... | - |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
