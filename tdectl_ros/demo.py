"""
``tdectl demo``: the simulated arm, the controller and the recorder, then the analysis.

All three nodes run in one process on one executor
(:func:`tdectl_ros.ros.bringup.run_closed_loop`), in lock-step by default so
the run is deterministic and finishes faster than real time.  The bag is then
read back like any recorded run (``tdectl analyze``): metrics table, figures
and CSV next to the bag.
"""

import sys
import time

from .cli import _load, _progress_printer

__all__ = ['run_demo']


def run_demo(args) -> int:
    """Run the demo described by the parsed ``args`` of ``tdectl demo``."""
    from rclpy.parameter import Parameter

    from .analysis.report import analyze_main
    from .ros.bringup import run_closed_loop
    from .ros.recorder_node import RecorderNode

    cfg = _load(args)
    holder = {}

    def make_recorder(context):
        node = RecorderNode(context=context, parameter_overrides=[
            Parameter('recorder.output_dir', value=str(args.output)),
            Parameter('recorder.discovery_period', value=0.05)])
        holder['recorder'] = node
        return node

    mode = 'real time' if args.realtime else 'lock-step'
    print(f'tdectl demo: {cfg.law} on the simulated {cfg.plant.model} arm, '
          f'L = {cfg.control_period * 1e3:g} ms, {args.duration:g} s of simulated time, '
          f'{mode}')
    start = time.perf_counter()
    summary = run_closed_loop(cfg, duration=args.duration, lockstep=not args.realtime,
                              extra_nodes=(make_recorder,),
                              progress=_progress_printer('closed loop'))
    recorder = holder['recorder']
    bag = recorder.close()
    counts = recorder.counts
    recorder.destroy_node()
    wall = time.perf_counter() - start
    print(f'{summary.steps} control steps in {summary.wall_time:.1f} s of wall time '
          f'({summary.steps_per_second:.0f} steps/s); controller counters: '
          f'{summary.controller_counters}')
    print(f'bag: {bag} ({sum(counts.values())} messages: '
          f'{", ".join(f"{t} {c}" for t, c in sorted(counts.items()))})')
    if not summary.completed:
        print('tdectl demo: error: the closed loop did not finish in time', file=sys.stderr)
        return 1
    rc = analyze_main([str(bag), '--csv', str(bag.with_name(bag.name + '.csv'))])
    print(f'demo finished in {time.perf_counter() - start:.1f} s (closed loop {wall:.1f} s)')
    print(f'replay or re-analyse: tdectl analyze {bag}')
    return rc
