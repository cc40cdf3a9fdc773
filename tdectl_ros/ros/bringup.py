"""
Start ``sim_robot`` and ``controller`` (and optional extra nodes) in one process.

:func:`run_closed_loop` is what ``tdectl demo`` calls: one executor
(:func:`tdectl_ros.ros.spin.make_executor`) spins every node until the
simulator has run ``duration`` seconds of simulated time, in lock-step
(deterministic, as fast as the machine allows; reproduces
:func:`tdectl_ros.core.simulate`) or in real time (wall-clock paced, like a
real robot).
"""

from dataclasses import dataclass
from pathlib import Path
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import numpy as np

from tdectl_ros.core.config import Config, load_config

__all__ = ['ClosedLoopSummary', 'run_closed_loop']


@dataclass(frozen=True)
class ClosedLoopSummary:
    """
    What one closed-loop run did.

    Attributes
    ----------
    steps : int
        Plant steps simulated (``duration / L``).
    sim_time : float
        Simulated time reached, s.
    wall_time : float
        Wall-clock time of the run, s (excluding node creation).
    lockstep : bool
        Mode of the run.
    completed : bool
        True if the whole duration was simulated before the wall-clock limit.
    q_final : numpy.ndarray
        Final joint position, rad.
    controller_counters : dict
        The controller's counters (steps, commands, rejected, timeouts,
        saturated_steps).

    """

    steps: int
    sim_time: float
    wall_time: float
    lockstep: bool
    completed: bool
    q_final: np.ndarray
    controller_counters: Dict[str, int]

    @property
    def steps_per_second(self) -> float:
        """Control steps per wall-clock second."""
        return self.steps / self.wall_time if self.wall_time > 0 else float('nan')


def run_closed_loop(config: Union[str, Path, Config], *, duration: float,
                    lockstep: bool = True, extra_nodes: Sequence[Any] = (),
                    progress: Optional[Callable[[int, int], None]] = None,
                    context: Any = None, timeout: Optional[float] = None,
                    drain: float = 0.2) -> ClosedLoopSummary:
    """
    Run the simulated arm under the controller for ``duration`` s of sim time.

    Parameters
    ----------
    config : str, pathlib.Path or Config
        A parameter file or a validated configuration (used by both nodes).
    duration : float
        Simulated time, s (``round(duration / L)`` steps).
    lockstep : bool
        Lock-step (deterministic, ``use_sim_time`` on the controller) or
        real time.
    extra_nodes : sequence
        More nodes to spin in the same executor (e.g. a recorder): node
        objects created with ``context``, or callables ``f(context) -> Node``
        (use those when ``context`` is None, since it is created here).
    progress : callable, optional
        Called as ``progress(done_steps, total_steps)`` about 100 times.
    context : rclpy.context.Context, optional
        An initialised context to use; by default a private one is created,
        initialised and shut down.
    timeout : float, optional
        Wall-clock limit, s (default: 60 s plus 3x the duration).
    drain : float
        Wall time (s) to keep spinning after the last step, so that messages
        in flight reach the extra nodes (a recorder gets the last ~/state).

    Returns
    -------
    ClosedLoopSummary

    """
    import rclpy
    from rclpy.context import Context

    from tdectl_ros.ros.controller_node import ControllerNode
    from tdectl_ros.ros.params import to_overrides
    from tdectl_ros.ros.sim_node import SimRobotNode
    from tdectl_ros.ros.spin import make_executor

    cfg = config if isinstance(config, Config) else load_config(config)
    own = context is None
    if own:
        context = Context()
        rclpy.init(context=context)
    nodes: List[Any] = []
    executor = make_executor(context, events=bool(lockstep))     # see make_executor
    try:
        # No parameter services: nothing outside this process can reach them,
        # and each service adds entities to every executor wait (measured: the
        # wait set build dominates a lock-step step).
        common = {'loop.lockstep': bool(lockstep)}
        sim = SimRobotNode(context=context, parameter_overrides=to_overrides(
            cfg, {**common, 'sim.duration': float(duration)}), start_parameter_services=False)
        nodes.append(sim)
        ctrl = ControllerNode(context=context, parameter_overrides=to_overrides(
            cfg, {**common, 'use_sim_time': bool(lockstep)}), start_parameter_services=False,
            enable_communication_interface=False)
        nodes.append(ctrl)
        for extra in extra_nodes:
            nodes.append(extra(context) if callable(extra) and not hasattr(extra, 'context')
                         else extra)
        for node in nodes:
            executor.add_node(node)
        total = int(sim.max_steps or 0)
        every = max(1, total // 100)
        limit = 60.0 + 3.0 * float(duration) if timeout is None else float(timeout)
        start = time.perf_counter()
        reported = -1
        while not sim.done and time.perf_counter() - start < limit:
            executor.spin_once(timeout_sec=0.05)
            if progress is not None and sim.k // every != reported:
                reported = sim.k // every
                progress(sim.k, total)
        wall = time.perf_counter() - start
        # A last status of the run (a recorder then has one however short the run),
        # and the messages still in flight (the controller's answer to the last
        # state, its last ~/state) reach the other nodes.
        if ctrl.loop is not None:
            ctrl.publish_diagnostics()
        drain_end = time.perf_counter() + float(drain)
        while time.perf_counter() < drain_end:
            executor.spin_once(timeout_sec=0.01)
        if progress is not None and sim.done:
            progress(total, total)
        counters = dict(ctrl.loop.state.counters.as_dict()) if ctrl.loop is not None else {}
        counters.update(ctrl.counters)
        ctrl.publish_safe_stop(wait=0.1)
        return ClosedLoopSummary(steps=sim.k, sim_time=sim.t, wall_time=wall,
                                 lockstep=bool(lockstep), completed=sim.done,
                                 q_final=sim.q.copy(), controller_counters=counters)
    finally:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown()
        for node in nodes[:2]:
            node.destroy_node()
        if own:
            rclpy.try_shutdown(context=context)
            # The DDS participant too, now: one left to the garbage collector stays on
            # the domain after the shutdown, and two other processes of this machine
            # then exchanged nothing for 150 s although they had matched.
            context.destroy()
