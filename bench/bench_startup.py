"""
Time from launching ``sim_robot`` + ``controller`` to the first effort command, cold and warm.

Run:  python bench/bench_startup.py [--repeat 3] [--law proposed]

Each run starts both executables (the console scripts of this install, as ``ros2
run`` would) at the same instant in a fresh ROS domain and records, in a probe
node of this process, when the first command on ``/effort_controller/commands``
arrives and what the controller says of its kernels.  *cold*: an empty numba
cache (``NUMBA_CACHE_DIR`` set to a new directory: what a fresh colcon build or
pip install has); *warm*: the same directory again.  With a warm cache the nodes
load the compiled kernels before their loop starts; with a cold one they run on
the CPython kernels (the same numbers) while a child process fills the cache for
their next activation, so the first command never waits for a compile.

Two figures per launch: *robot*, when ``sim_robot`` logs that it applies its first
command (the robot side); *probe*, when a node of this process, started before the
launch, sees it (another process of the deployment that was already running: it
finds the new processes through their announcements, and they find it at its next
periodic one).  ``--sim-first S`` starts ``sim_robot`` S seconds before the
controller (a robot already running, a controller started or restarted later) and
times from the controller's launch.  ``--dds both`` (the default) measures each launch
with the executables on their DDS discovery profile (``tdectl dds-profile``) and on
Fast DDS's defaults (``TDECTL_DDS_PROFILE=none``), one after the other; the probe
keeps Fast DDS's defaults throughout (a process of the deployment that does not
use the profile).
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


def _first_mark(text: str, needle: str, wall0: float) -> float:
    """Return the time after ``wall0`` of the first log line of ``text`` holding ``needle``."""
    for line in text.splitlines():
        if needle in line and '] [' in line:
            return float(line.split('] [')[1].rstrip(']')) - wall0
    return float('nan')


def one_run(cache: str, domain: int, law: str, profile: bool, sim_first: float = 0.0,
            timeout: float = 180.0):
    """
    Return (robot's first command s, probe's s, kernels, log) of a launch.

    ``kernels``: ``(seconds, what)``, when the controller said it loaded the compiled
    kernels at ``configure`` (a warm cache) or that a child filled the cache for its
    next activation (a cold one), or None.
    """
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    for name in ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
                 'TDECTL_DDS_PROFILE'):
        env.pop(name, None)
    if not profile:
        env['TDECTL_DDS_PROFILE'] = 'none'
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
    sim_logs = tempfile.TemporaryFile()
    args = ['--ros-args', '-p', f'law:={law}'] if law != 'proposed' else []
    sim = subprocess.Popen([str(BIN / 'sim_robot')], env=env, stdout=sim_logs,
                           stderr=subprocess.STDOUT)
    if sim_first > 0:      # the robot already running: a controller (re)started later
        end = time.monotonic() + sim_first
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
    t0 = time.monotonic()
    wall0 = time.time()
    ctrl = subprocess.Popen([str(BIN / 'controller'), *args], env=env, stdout=logs,
                            stderr=subprocess.STDOUT)
    switched = None
    try:
        deadline = t0 + timeout
        applied = False
        while time.monotonic() < deadline and (not first or switched is None or not applied):
            ex.spin_once(timeout_sec=0.01)
            if switched is None:
                logs.seek(0)
                out = logs.read()
                if b'kernels: numba (loaded' in out:        # a warm cache: at configure
                    switched = (time.monotonic() - t0, 'numba from the first command')
                elif b'by a separate process' in out:      # a cold one: the child filled it
                    switched = (time.monotonic() - t0, 'CPython, the cache filled')
            if not applied:
                sim_logs.seek(0)
                applied = b'first effort command' in sim_logs.read()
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
    sim_logs.seek(0)
    robot = _first_mark(sim_logs.read().decode(), 'first effort command', wall0)
    return robot, (first[0] - t0 if first else float('nan')), switched, '\n'.join(marks)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--law', default='proposed')
    parser.add_argument('--dds', choices=('both', 'profile', 'defaults'), default='both',
                        help="the executables' DDS discovery: their profile, Fast DDS's "
                             'defaults, or both one after the other (default)')
    parser.add_argument('--bin', type=Path, default=None, metavar='DIR',
                        help='the executables of another install, e.g. a colcon '
                             "workspace's install/tdectl_ros/lib/tdectl_ros (with its "
                             'setup.bash sourced); default: those beside this interpreter')
    parser.add_argument('--sim-first', type=float, default=0.0, metavar='S',
                        help='start sim_robot S seconds before the controller and time from '
                             "the controller's launch (default 0: both at once)")
    args = parser.parse_args()
    global BIN
    if args.bin is not None:
        BIN = args.bin.resolve()
    print(describe())
    print(f'executables: {BIN}')
    print(f'command: python bench/bench_startup.py --repeat {args.repeat} --law {args.law} '
          f'--dds {args.dds}' + (f' --sim-first {args.sim_first:g}' if args.sim_first else ''))
    rows = []
    domain = 60
    modes = {'both': (False, True), 'profile': (True,), 'defaults': (False,)}[args.dds]
    for r in range(args.repeat):
        for profile in modes:
            dds = 'profile' if profile else 'defaults'
            cache = tempfile.mkdtemp(prefix='tdectl-numba-')
            try:
                for label in ('cold', 'warm'):
                    robot, probe, sw, log = one_run(cache, domain, args.law, profile,
                                                    args.sim_first)
                    domain += 1
                    rows.append((dds, label, robot, probe, sw))
                    kernels = 'kernels: ?' if sw is None else f'kernels: {sw[1]} at {sw[0]:.2f} s'
                    print(f'run {r + 1} {dds} {label}: first command applied by the robot '
                          f'{robot:.2f} s after launch, seen by the probe {probe:.2f} s; '
                          f'{kernels}')
                    if os.environ.get('BENCH_VERBOSE'):
                        print(log)
            finally:
                shutil.rmtree(cache, ignore_errors=True)
    print()
    print('| DDS discovery of the executables | cache | first command applied by the robot, '
          'median (min-max) | seen by the probe, median (min-max) | kernels, median |')
    print('|---|---|---|---|---|')

    def span(values):
        return f'{statistics.median(values):.2f} s ({min(values):.2f}-{max(values):.2f})'

    for dds in ('profile', 'defaults'):
        for label in ('cold', 'warm'):
            sel = [row for row in rows if row[0] == dds and row[1] == label]
            if not sel:
                continue
            sws = [row[4] for row in sel if row[4] is not None]
            what = sorted({w for _, w in sws})
            print(f'| {dds} | {label} | {span([row[2] for row in sel])} | '
                  f'{span([row[3] for row in sel])} | '
                  + (f'{" / ".join(what)}: {statistics.median([t for t, _ in sws]):.1f} s |'
                     if sws else '- |'))
    for dds in ('profile', 'defaults'):
        sel = [row[2] for row in rows if row[0] == dds]
        if sel:
            print(f'{dds}: first command applied by the robot within 3 s of launch in '
                  f'{sum(v <= 3.0 for v in sel)} of {len(sel)} launches')
    return 0


if __name__ == '__main__':
    sys.exit(main())
