"""
Benchmark the controller node in real time against a bare rclpy timer, and lock-step.

Run:  python bench/bench_nodes.py [--duration 30] [--quick]

In one run, one after the other on the same machine, each real-time phase with
``sim_robot`` closing the loop from a second process (1 kHz, real time):

1. a bare node with an empty 1 kHz steady-clock timer, on the same executor as
   the controller (rclpy's ``EventsExecutor``; the ``SingleThreadedExecutor``
   for reference): the floor rclpy sets;
2. the ``tde_controller`` node, ``loop.trigger: timer`` (the default): achieved
   rate, tick-to-tick period, timer callback start -> command publish, and the
   age of the joint state used (the subscription callback that took it in ->
   the publish);
3. the same with ``loop.trigger: sample``: the law steps in the subscription
   callback of each new joint state;
4. law ``anticipating`` (``config/anticipating.yaml``) in timer mode, its
   planner in a thread: the control callback with this law, and the planner's
   own time per plan;
5. lock-step throughput of the one-process bring-up (``run_closed_loop``), and
   the wall time of ``tdectl demo`` (10 s of simulated time) as a command.

The law's backend (numba when the ``.[fast]`` extra is installed) is printed;
its compile or cache load is paid at ``configure``, before any phase starts.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

from machine import describe
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'recommended.yaml'
ANTICIPATING = ROOT / 'config' / 'anticipating.yaml'


def stats_us(values_ns):
    """Return p50, p99 and max of ``values_ns`` in µs."""
    v = np.asarray(values_ns, dtype=float) / 1e3
    return np.percentile(v, 50), np.percentile(v, 99), v.max()


def bare_timer(duration: float, events: bool, period: float = 1e-3):
    """Return the tick times (monotonic ns) of an empty steady-clock 1 kHz timer."""
    from tdectl_ros.ros.spin import make_executor

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bare_timer', context=ctx)
    ticks = []
    node.create_timer(period, lambda: ticks.append(time.monotonic_ns()),
                      clock=Clock(clock_type=ClockType.STEADY_TIME))
    ex = make_executor(ctx) if events else SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    return np.array(ticks)


def controller_realtime(duration: float, config: Path, extra=None):
    """
    Close the loop with ``sim_robot`` in a subprocess; return the timing records and more.

    Returns ``(records, counters, backend, planner, input_rate)``: ``records``
    rows are ``(tick_ns, publish_ns, sample_received_ns)`` per published
    command; ``input_rate`` is the joint states per second that reached the
    subscription callback (``sim_robot``'s achieved rate as this process sees it).
    """
    from rclpy.parameter import Parameter

    from tdectl_ros.core import load_config
    from tdectl_ros.ros.controller_node import ControllerNode
    from tdectl_ros.ros.params import to_overrides
    from tdectl_ros.ros.spin import make_executor

    sim = subprocess.Popen(
        [sys.executable, '-m', 'tdectl_ros.ros.sim_node', '--ros-args', '--params-file',
         str(config), '-p', f'sim.duration:={duration + 5.0}'],
        env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        overrides = to_overrides(load_config(config)) + [
            Parameter('io.state_decimation', value=10)] + [
            Parameter(k, value=v) for k, v in (extra or {}).items()]
        arrivals = []     # every joint state handed to the subscription callback

        class Counted(ControllerNode):

            def _on_joint_state(self, msg):
                arrivals.append(1)
                super()._on_joint_state(msg)

        node = Counted(context=ctx, parameter_overrides=overrides)
        ex = make_executor(ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 60.0
        while node.loop.state.counters.steps < 1000 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)      # settle: the first second of the loop
        node.timing = []
        arrivals.clear()
        c0 = dict(node.loop.state.counters.as_dict())
        law = node.loop.controller
        stats0 = getattr(law, 'stats', None)
        plans0 = (stats0.installed, stats0.seconds_total) if stats0 is not None else None
        end = time.monotonic() + duration
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        records = np.array(node.timing, dtype=np.int64)
        input_rate = len(arrivals) / duration
        c1 = node.loop.state.counters.as_dict()
        counters = {k: c1[k] - c0.get(k, 0) for k in c1 if c1[k] - c0.get(k, 0)}
        backend = getattr(law, 'backend', 'numpy')
        planner = None
        if plans0 is not None:
            s = law.stats
            n = s.installed - plans0[0]
            planner = (n, (s.seconds_total - plans0[1]) / max(n, 1), s.seconds_max, s.late)
        node.publish_safe_stop(wait=0.1)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        sim.terminate()
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
    return records, counters, backend, planner, input_rate


def lockstep_throughput(duration: float):
    """Return the steps per wall-clock second of the one-process lock-step bring-up."""
    from tdectl_ros.ros.bringup import run_closed_loop
    summary = run_closed_loop(CONFIG, duration=duration, lockstep=True)
    return summary.steps_per_second, summary.steps


def demo_wall_time(tmp: Path) -> float:
    """Return the wall time of ``tdectl demo`` (10 s simulated) as a command."""
    tdectl = Path(sys.executable).with_name('tdectl')
    start = time.perf_counter()
    subprocess.run([str(tdectl), 'demo', '--output', str(tmp)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def print_loop(label: str, rec: np.ndarray, T: float, bare99: float):
    ticks = np.unique(rec[:, 0])
    p50, p99, pmax = stats_us(np.diff(ticks))
    cb = stats_us(rec[:, 1] - rec[:, 0])
    age = stats_us((rec[:, 1] - rec[:, 2])[rec[:, 2] > 0])
    rate = len(ticks) / T
    print(f'| {label} | {rate:.1f} Hz ({rate / 10:.1f} %) | {p50:.0f} / {p99:.0f} / '
          f'{pmax:.0f} µs | {p99 / bare99:.2f} | {cb[0]:.0f} / {cb[1]:.0f} / {cb[2]:.0f} µs | '
          f'{age[0]:.0f} / {age[1]:.0f} / {age[2]:.0f} µs |')


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--duration', type=float, default=30.0)
    parser.add_argument('--quick', action='store_true', help='5 s per phase')
    args = parser.parse_args()
    T = 5.0 if args.quick else args.duration
    print(describe())
    print(f'command: python bench/bench_nodes.py --duration {T:g}')

    bare_ev = np.diff(bare_timer(T, events=True))
    bare_st = np.diff(bare_timer(T, events=False))
    timer = controller_realtime(T, CONFIG)
    sample = controller_realtime(T, CONFIG, {'loop.trigger': 'sample'})
    anti = controller_realtime(T, ANTICIPATING)
    b50, b99, bmax = stats_us(bare_ev)
    s50, s99, smax = stats_us(bare_st)
    print()
    print(f'law backend: {timer[2]} (anticipating: {anti[2]})')
    print()
    print('| 1 kHz, with sim_robot in a second process | ticks | period p50 / p99 / max | '
          'p99 / bare | callback start -> publish p50 / p99 / max | sample age at publish '
          'p50 / p99 / max |')
    print('|---|---|---|---|---|---|')
    print(f'| bare rclpy timer, EventsExecutor | {len(bare_ev) / T:.1f} Hz | {b50:.0f} / '
          f'{b99:.0f} / {bmax:.0f} µs | 1.00 | - | - |')
    print(f'| bare rclpy timer, SingleThreadedExecutor | {len(bare_st) / T:.1f} Hz | '
          f'{s50:.0f} / {s99:.0f} / {smax:.0f} µs | {s99 / b99:.2f} | - | - |')
    print_loop('tde_controller, proposed, loop.trigger: timer', timer[0], T, b99)
    print_loop('tde_controller, proposed, loop.trigger: sample', sample[0], T, b99)
    print_loop('tde_controller, anticipating (planner thread), timer', anti[0], T, b99)
    print()
    for label, run in (('timer', timer), ('sample', sample), ('anticipating', anti)):
        print(f'loop counters over the window ({label}): {run[1]}; joint states in: '
              f'{run[4]:.1f} /s')
    if anti[3] is not None:
        n, mean, worst, late = anti[3]
        print(f'anticipating planner: {n} plans installed, {mean * 1e3:.2f} ms per plan on '
              f'average, max {worst * 1e3:.2f} ms, {late} late')
    rate, steps = lockstep_throughput(min(T, 10.0))
    print(f'lock-step (one process, sim + controller): {steps} steps at {rate:.0f} steps/s')
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        print(f'tdectl demo (10 s simulated, lock-step, recorded, analysed): '
              f'{demo_wall_time(Path(tmp)):.1f} s of wall time')
    return 0


if __name__ == '__main__':
    sys.exit(main())
