"""
Benchmark the controller node in real time against a bare rclpy timer, and lock-step.

Run:  python bench/bench_nodes.py [--duration 30] [--quick]

In one run, one after the other on the same machine, each real-time phase with
``sim_robot`` closing the loop from a second process (1 kHz, real time):

1. a bare node with an empty 1 kHz steady-clock timer, on rclpy's
   ``SingleThreadedExecutor`` (the nodes' executor) and on its experimental
   ``EventsExecutor`` (``TDECTL_EXECUTOR=events``): the floor rclpy sets;
2. the ``tde_controller`` node, ``loop.trigger: timer`` (the default): achieved
   rate, tick-to-tick period, timer callback start -> command publish, and the
   age of the joint state used (the subscription callback that took it in ->
   the publish);
3. the same with ``loop.trigger: sample``: the law steps in the subscription
   callback of each new joint state;
4. law ``anticipating`` (``config/anticipating.yaml``) in timer mode, its
   planner in its own process: the control callback with this law, plans per
   second, late plans and the planner's own time per plan;
5. pinned (``--no-pinned`` skips it): phases 1 (single-threaded), 2 and 4 again
   with the controller (this process, all its threads) on core 0 and
   everything else (``sim_robot``; the planner process by ``loop.planner_cpu:
   1``) on core 1 (``os.sched_setaffinity``): the controller's own cost apart
   from core sharing;
5a. phases 2 and 4 with only the control thread on core 0
   (``loop.control_cpu: 0``): the controller's other threads (DDS, watchdog,
   the planner's) on core 1 with ``sim_robot`` and the planner process;
5b. unpinned with ``loop.thread_priority: 50`` (the control thread under
   SCHED_FIFO, as ros2_control's controller manager runs its loop; skipped
   with the reason where the system refuses it): phases 2 and 4 again;
6. lock-step throughput of the one-process bring-up (``run_closed_loop``), and
   the wall time of ``tdectl demo`` (10 s of simulated time) as a command.

The law's backend (numba when the ``.[fast]`` extra is installed) is printed;
its compile or cache load is paid at ``configure``, before any phase starts.
"""

import argparse
import gc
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


#: The cores of the pinned phases: the controller's and everyone else's.
CONTROL_CORE, OTHER_CORE = 0, 1


class Pinned:
    """Pin this process to ``CONTROL_CORE`` for a ``with`` block (restored after)."""

    def __init__(self, on: bool):
        self.on = on
        self.saved = None

    def __enter__(self):
        if self.on:
            self.saved = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {CONTROL_CORE})
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            os.sched_setaffinity(0, self.saved)


def _other_core():
    os.sched_setaffinity(0, {OTHER_CORE})


def bare_timer(duration: float, events: bool, period: float = 1e-3):
    """Return the tick times (monotonic ns) of an empty steady-clock 1 kHz timer."""
    from rclpy.experimental import EventsExecutor

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bare_timer', context=ctx)
    ticks = []
    node.create_timer(period, lambda: ticks.append(time.monotonic_ns()),
                      clock=Clock(clock_type=ClockType.STEADY_TIME))
    ex = EventsExecutor(context=ctx) if events else SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    end = time.monotonic() + duration
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    ctx.destroy()   # the DDS participant too, not at garbage collection
    return np.array(ticks)


def controller_realtime(duration: float, config: Path, extra=None, pinned: str = ''):
    """
    Close the loop with ``sim_robot`` in a subprocess; return the timing records and more.

    Returns ``(records, counters, backend, planner, input_rate, extras)``: ``records``
    rows are ``(tick_ns, publish_ns, sample_received_ns)`` per published
    command; ``input_rate`` is the joint states per second that reached the
    subscription callback (``sim_robot``'s achieved rate as this process sees it);
    ``planner`` (a planning law) is ``(plans installed, mean and max seconds per
    plan in the planner, late plans, requests, the planner process's timing)`` over
    the window; ``extras`` the command ``publish()`` times (µs) and the full garbage
    collections (ms) in the window.  ``pinned``: ``'process'``, this process
    (the controller, all its threads) on ``CONTROL_CORE``; ``'thread'``, only the
    control thread (this process's main thread, which spins the executor) there
    (``loop.control_cpu``) and the process's other threads on ``OTHER_CORE``;
    either way ``sim_robot`` and the planner process on ``OTHER_CORE``.
    """
    from rclpy.parameter import Parameter

    from tdectl_ros.core import load_config
    from tdectl_ros.ros.controller_node import ControllerNode
    from tdectl_ros.ros.params import to_overrides
    from tdectl_ros.ros.spin import make_executor

    sim = subprocess.Popen(
        [sys.executable, '-m', 'tdectl_ros.ros.sim_node', '--ros-args', '--params-file',
         str(config), '-p', f'sim.duration:={duration + 130.0}'],   # terminated at the end
        env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        preexec_fn=_other_core if pinned else None)
    ctx = Context()
    rclpy.init(context=ctx)
    pin = Pinned(pinned == 'process')
    pin.__enter__()
    try:
        if pinned:      # the planner process (of a planning law) beside the simulator
            extra = {**(extra or {}), 'loop.planner_cpu': OTHER_CORE}
        if pinned == 'thread':
            extra['loop.control_cpu'] = CONTROL_CORE
        overrides = to_overrides(load_config(config)) + [
            Parameter('io.state_decimation', value=10)] + [
            Parameter(k, value=v) for k, v in (extra or {}).items()]
        arrivals = []     # every joint state handed to the subscription callback

        class Counted(ControllerNode):

            def _on_joint_state(self, msg):
                arrivals.append(1)
                super()._on_joint_state(msg)

        node = Counted(context=ctx, parameter_overrides=overrides)
        # the command publish's own time (rmw_fastrtps publishes synchronously) and the
        # full garbage collections, over the window
        publish_ns, gc_full = [], []
        real_publish = node.command_pub.publish

        def timed_publish(msg, _publish=real_publish):
            t0 = time.perf_counter_ns()
            _publish(msg)
            publish_ns.append(time.perf_counter_ns() - t0)

        node.command_pub.publish = timed_publish
        gc_started = []

        def on_gc(phase, info):
            if info['generation'] == 2:
                if phase == 'start':
                    gc_started.append(time.perf_counter())
                elif gc_started:
                    gc_full.append(time.perf_counter() - gc_started.pop())

        gc.callbacks.append(on_gc)
        ex = make_executor(ctx)
        ex.add_node(node)
        loop = node.loop
        deadline = time.monotonic() + 120.0
        # settle: the compiled kernels in use (loaded in the background) and, for a
        # planning law, its planner process ready, then one more second of the loop
        while time.monotonic() < deadline and not (
                loop.controller.backend == 'numba'
                and (loop.planner is None or loop.planner.ready)):
            ex.spin_once(timeout_sec=0.01)
        if loop.controller.backend != 'numba' or (loop.planner is not None
                                                  and not loop.planner.ready):
            raise SystemExit(f'{config.name}: the loop did not settle in 120 s (kernels '
                             f'{loop.controller.backend}, planner ready: '
                             f'{None if loop.planner is None else loop.planner.ready})')
        steps = loop.state.counters.steps + 1000
        while loop.state.counters.steps < steps and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        node.timing = []
        arrivals.clear()
        publish_ns.clear()
        gc_full.clear()
        c0 = dict(loop.state.counters.as_dict())
        stats = loop.planning.stats if loop.planning is not None else None
        plans0 = None if stats is None else (stats.installed, stats.seconds_total, stats.late,
                                             stats.requests)
        answered0 = 0 if loop.planner is None else len(loop.planner.timing())
        end = time.monotonic() + duration
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        if sim.poll() is not None:
            raise SystemExit(f'sim_robot exited (code {sim.returncode}) before the window ended')
        records = np.array(node.timing, dtype=np.int64)
        input_rate = len(arrivals) / duration
        c1 = loop.state.counters.as_dict()
        counters = {k: c1[k] - c0.get(k, 0) for k in c1 if c1[k] - c0.get(k, 0)}
        backend = loop.controller.backend
        planner = None
        if stats is not None and plans0 is not None:
            n = stats.installed - plans0[0]
            timing = (np.zeros((0, 3)) if loop.planner is None
                      else loop.planner.timing()[answered0:])
            planner = (n, (stats.seconds_total - plans0[1]) / max(n, 1), stats.seconds_max,
                       stats.late - plans0[2], stats.requests - plans0[3], timing)
        extras = {'publish_us': np.array(publish_ns, dtype=float) / 1e3,
                  'gc_full_ms': [1e3 * s for s in gc_full]}
        gc.callbacks.remove(on_gc)
        node.publish_safe_stop(wait=0.1)
        ex.shutdown()
        node.destroy_node()
    finally:
        from tdectl_ros.ros.spin import set_thread_priority
        set_thread_priority(0)        # this thread ran the loop (loop.thread_priority)
        pin.__exit__()
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()   # the DDS participant too, not at garbage collection
        sim.terminate()
        try:
            sim.wait(10)
        except subprocess.TimeoutExpired:
            sim.kill()
    return records, counters, backend, planner, input_rate, extras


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


def loop_figures(rec: np.ndarray, T: float):
    """Return rate (Hz), period p50/p99/max, callback p50/p99/max and sample age p50/p99/max."""
    ticks = np.unique(rec[:, 0])
    return (len(ticks) / T, stats_us(np.diff(ticks)), stats_us(rec[:, 1] - rec[:, 0]),
            stats_us((rec[:, 1] - rec[:, 2])[rec[:, 2] > 0]))


def print_loop(label: str, rec: np.ndarray, T: float, bare99: float):
    rate, (p50, p99, pmax), cb, age = loop_figures(rec, T)
    print(f'| {label} | {rate:.1f} Hz ({rate / 10:.1f} %) | {p50:.0f} / {p99:.0f} / '
          f'{pmax:.0f} µs | {p99 / bare99:.2f} | {cb[0]:.0f} / {cb[1]:.0f} / {cb[2]:.0f} µs | '
          f'{age[0]:.0f} / {age[1]:.0f} / {age[2]:.0f} µs |')


def print_planner(label: str, run, T: float):
    if run[3] is None:
        return
    n, mean, worst, late, requests, timing = run[3]
    print(f'anticipating planner ({label}): {requests} requests, {n} plans installed '
          f'({n / T:.1f} per s), {mean * 1e3:.2f} ms per installed plan in the planner process '
          f'on average (max {worst * 1e3:.2f} ms), {late} late')
    if len(timing):
        p = np.percentile(timing * 1e3, [50, 99], axis=0)
        print(f'  {len(timing)} answers: submit -> answer p50 / p99 {p[0, 0]:.1f} / '
              f'{p[1, 0]:.1f} ms; the child per request: wall {p[0, 1]:.1f} / {p[1, 1]:.1f} ms, '
              f'CPU {p[0, 2]:.1f} / {p[1, 2]:.1f} ms')


def print_aims(label: str, proposed, anticipating, T: float, bare99: float):
    """Print the aims: anticipating against proposed, and proposed against its own."""
    pr, (_, pp99, _), pcb, _ = loop_figures(proposed[0], T)
    ar, _, acb, _ = loop_figures(anticipating[0], T)
    print(f'{label}: anticipating rate {ar / 10:.1f} % vs proposed {pr / 10:.1f} % '
          f'({(ar - pr) / 10:+.1f} points; aim >= -1); callback p99 {acb[1]:.0f} vs '
          f'{pcb[1]:.0f} µs ({acb[1] / pcb[1]:.2f}x; aim <= 1.25x); proposed: rate '
          f'{pr / 10:.1f} % (aim >= 99.5), period p99 / bare {pp99 / bare99:.2f} (aim <= 1.3), '
          f'callback p50 {pcb[0]:.0f} µs (aim <= 100)')


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('--duration', type=float, default=30.0)
    parser.add_argument('--quick', action='store_true', help='5 s per phase')
    parser.add_argument('--no-pinned', action='store_true', help='skip the pinned phases')
    args = parser.parse_args()
    T = 5.0 if args.quick else args.duration
    pinned = not args.no_pinned and len(os.sched_getaffinity(0)) >= 2
    print(describe())
    print(f'command: python bench/bench_nodes.py --duration {T:g}'
          + (' --no-pinned' if args.no_pinned else ''))

    # the compiled kernels in the cache first: a node with a cold cache runs the CPython
    # kernels until its next activation (README, "First start"), which is not what is timed
    warm = subprocess.run([sys.executable, '-m', 'tdectl_ros.core.warm', '--law', 'proposed',
                           '--law', 'anticipating'], check=True, capture_output=True, text=True)
    print(f'kernels in the cache: {warm.stdout.strip()}')
    bare_ev = np.diff(bare_timer(T, events=True))
    bare_st = np.diff(bare_timer(T, events=False))
    timer = controller_realtime(T, CONFIG)
    sample = controller_realtime(T, CONFIG, {'loop.trigger': 'sample'})
    anti = controller_realtime(T, ANTICIPATING)
    if pinned:
        with Pinned(True):
            bare_pin = np.diff(bare_timer(T, events=False))
        timer_pin = controller_realtime(T, CONFIG, pinned='process')
        anti_pin = controller_realtime(T, ANTICIPATING, pinned='process')
        timer_thr = controller_realtime(T, CONFIG, pinned='thread')
        anti_thr = controller_realtime(T, ANTICIPATING, pinned='thread')
    from tdectl_ros.ros.spin import set_thread_priority
    fifo, why = set_thread_priority(50)
    set_thread_priority(0)
    if fifo:
        rt = {'loop.thread_priority': 50}
        timer_rt = controller_realtime(T, CONFIG, rt)
        anti_rt = controller_realtime(T, ANTICIPATING, rt)
    # the reference: a bare timer on the nodes' executor (the single-threaded one)
    b50, b99, bmax = stats_us(bare_st)
    e50, e99, emax = stats_us(bare_ev)
    print()
    print(f'law backend: {timer[2]} (anticipating: {anti[2]})')
    print()
    print('| 1 kHz, with sim_robot in a second process | ticks | period p50 / p99 / max | '
          'p99 / bare | callback start -> publish p50 / p99 / max | sample age at publish '
          'p50 / p99 / max |')
    print('|---|---|---|---|---|---|')
    print(f'| bare rclpy timer, SingleThreadedExecutor (what the nodes spin) | '
          f'{len(bare_st) / T:.1f} Hz | {b50:.0f} / {b99:.0f} / {bmax:.0f} µs | 1.00 | - | - |')
    print(f'| bare rclpy timer, EventsExecutor (TDECTL_EXECUTOR=events) | '
          f'{len(bare_ev) / T:.1f} Hz | {e50:.0f} / {e99:.0f} / {emax:.0f} µs | '
          f'{e99 / b99:.2f} | - | - |')
    print_loop('tde_controller, proposed, loop.trigger: timer', timer[0], T, b99)
    print_loop('tde_controller, proposed, loop.trigger: sample', sample[0], T, b99)
    print_loop('tde_controller, anticipating (planner process), timer', anti[0], T, b99)
    if pinned:
        p50, p99, pmax = stats_us(bare_pin)
        print(f'| pinned: bare rclpy timer, SingleThreadedExecutor, core {CONTROL_CORE} | '
              f'{len(bare_pin) / T:.1f} Hz | {p50:.0f} / {p99:.0f} / {pmax:.0f} µs | 1.00 '
              '(pinned bare) | - | - |')
        print_loop(f'pinned: tde_controller, proposed, timer (core {CONTROL_CORE}; sim on '
                   f'{OTHER_CORE})', timer_pin[0], T, p99)
        print_loop(f'pinned: tde_controller, anticipating, timer (core {CONTROL_CORE}; sim '
                   f'and planner on {OTHER_CORE})', anti_pin[0], T, p99)
        print_loop(f'loop.control_cpu {CONTROL_CORE}: proposed, timer (the other threads and '
                   f'sim on {OTHER_CORE})', timer_thr[0], T, p99)
        print_loop(f'loop.control_cpu {CONTROL_CORE}: anticipating, timer (the other threads, '
                   f'sim and planner on {OTHER_CORE})', anti_thr[0], T, p99)
    if fifo:
        print_loop('loop.thread_priority 50: proposed, timer', timer_rt[0], T, b99)
        print_loop('loop.thread_priority 50: anticipating, timer', anti_rt[0], T, b99)
    else:
        print(f'(loop.thread_priority phases skipped: {why})')
    print()
    runs = [('timer', timer), ('sample', sample), ('anticipating', anti)]
    if pinned:
        runs += [('pinned timer', timer_pin), ('pinned anticipating', anti_pin),
                 ('control_cpu timer', timer_thr), ('control_cpu anticipating', anti_thr)]
    if fifo:
        runs += [('SCHED_FIFO timer', timer_rt), ('SCHED_FIFO anticipating', anti_rt)]
    for label, run in runs:
        pub = run[5]['publish_us']
        print(f'loop counters over the window ({label}): {run[1]}; joint states in: '
              f'{run[4]:.1f} /s; command publish() p50 / p99 '
              f'{np.percentile(pub, 50):.0f} / {np.percentile(pub, 99):.0f} µs; full garbage '
              f'collections: {len(run[5]["gc_full_ms"])} '
              f'{[round(x, 1) for x in run[5]["gc_full_ms"]]} ms')
    print_planner('unpinned', anti, T)
    if pinned:
        print_planner('pinned', anti_pin, T)
        print_planner('loop.control_cpu', anti_thr, T)
    if fifo:
        print_planner('loop.thread_priority 50', anti_rt, T)
    print()
    print_aims('unpinned', timer, anti, T, b99)
    if pinned:
        print_aims('pinned', timer_pin, anti_pin, T, stats_us(bare_pin)[1])
        print_aims('loop.control_cpu', timer_thr, anti_thr, T, stats_us(bare_pin)[1])
    if fifo:
        print_aims('loop.thread_priority 50', timer_rt, anti_rt, T, b99)
    rate, steps = lockstep_throughput(min(T, 10.0))
    print(f'lock-step (one process, sim + controller): {steps} steps at {rate:.0f} steps/s')
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        print(f'tdectl demo (10 s simulated, lock-step, recorded, analysed): '
              f'{demo_wall_time(Path(tmp)):.1f} s of wall time')
    return 0


if __name__ == '__main__':
    sys.exit(main())
