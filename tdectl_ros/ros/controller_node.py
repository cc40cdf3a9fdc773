"""
The ``controller`` node (``tde_controller``): a lifecycle node around the ``ControlLoop``.

The node converts and schedules; every rule about when the law steps, holds
or yields the safe effort lives in the ROS-free
:class:`~tdectl_ros.loop.ControlLoop` (see its module for the rules), and the
math in the core law it holds.  The route of a joint position::

    JointState --(convert.from_joint_state_msg: by name, signs, units)--> Sample
      --> ControlLoop.on_sample (accepted / rejected, counted)
      --> ControlLoop.tick (timer, or on the sample with loop.trigger: sample)
      --> Action (STEP / HOLD / SAFE / RESEND, with the reason)
      --> _publish: clip to the limits again, one OutputAdapter builds the message
          (or its serialized bytes: OutputAdapter.payload)

Lifecycle (``ros2 lifecycle set /tde_controller <transition>``)
    ``configure`` reads and validates the parameters (one frozen
    :class:`~tdectl_ros.core.config.Config`), builds the law (and pays any
    compile or warm-up cost), the publishers, the subscription and the
    timers; ``activate`` starts the loop: the law restarts from the next
    sample, bumplessly, with the reference at ``t = 0``; ``deactivate``
    publishes the safe effort and stops; ``cleanup`` and ``shutdown`` publish
    the safe effort and release everything.  With ``loop.autostart`` (default)
    the node configures itself at start and activates when
    ``safety.start_enabled``, so ``ros2 run tdectl_ros controller`` closes the
    loop with no other step.  The services ``~/set_enabled`` (``true``:
    activate, ``false``: deactivate) and ``~/reset`` (re-initialise the law from
    the measurement, keeping the applied torque) are conveniences over that.

Scheduling (``loop.lockstep``, ``loop.trigger``)
    Real time, ``timer`` (default): a steady-clock timer at the control period
    ticks the loop (not the ROS clock: a stalled ``/clock`` cannot stop the
    watchdog).  Real time, ``sample``: the loop ticks as each joint state
    arrives (lowest sample age), rate-limited to the period; the timer still
    ticks for the watchdog.  Lock-step: one tick per state of ``sim_robot``,
    answered with ``layout.dim[0].label = 'stamp_ns=<stamp>;seq=<n>'``.
    A watchdog thread publishes the safe effort if the executor thread itself
    stops publishing for ``safety.joint_state_timeout`` (a blocked callback).

Runtime parameter changes are validated as a whole new ``Config`` in the
set-parameters callback (refused with the table's message) and applied by the
loop at the top of its next tick (gains ramped in).  Everything under
``safety.*``, the joints, limits, law, period, topics and ``use_sim_time`` are
read-only.  On SIGINT/SIGTERM :func:`main` publishes the safe effort before
the node is destroyed, since an effort controller holds the last command.
"""

import array
import copy
import threading
import time
from typing import Any, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from lifecycle_msgs.msg import State as LifecycleStateMsg
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.subscription import Subscription
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool, Trigger

from tdectl_ros import wire
from tdectl_ros.core import build_controller, ConfigError, CoreError
from tdectl_ros.core.backend import BackgroundCompile, numba_available
from tdectl_ros.core.config import Config, CONTROLLER
from tdectl_ros.core.controller import Planning
from tdectl_ros.core.laws import get_law
from tdectl_ros.core.modes import Trigger as LoopTrigger
from tdectl_ros.core.planning.process import PlannerProcess
from tdectl_ros.loop import Action, ActionKind, ControlLoop, Sample, SampleVerdict
from tdectl_ros.ros.adapters import (base_angles_from_joint_state, CartesianForceAdapter,
                                     clip_to_limits, JointStateEffortAdapter,
                                     make_output_adapter, OutputAdapter)
from tdectl_ros.ros.convert import ConversionError, from_joint_state_msg, JointMap
from tdectl_ros.ros.params import declare_node_parameters, read_config, updates_from
from tdectl_ros.ros.qos import profile
from tdectl_ros.ros.rarelog import RareLog
from tdectl_ros.ros.sections import DiagnosticsConfig, IoConfig
from tdectl_ros.ros.spin import (freeze_heap, run_node, set_thread_priority, spin_executor,
                                 ThreadPlacement)

__all__ = ['ControllerNode', 'main']

_THROTTLE = 1.0   # s between repeated warnings of one kind
#: Reasons of a safe effort that are a decision, not a fault (no warning).
_DELIBERATE = ('deactivated', 'stopping', 'cleaned up', 'shut down', 'error', 'inactive')
_SUMMARY = ('Runs the configured control law on sensor_msgs/JointState input and publishes '
            'joint efforts clipped to per-joint limits (a lifecycle node that autostarts).')


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _unused(verdict: SampleVerdict) -> str:
    return f'joint state not used: {verdict.value}'


class ControllerNode(LifecycleNode):
    """
    The control loop as a managed node.

    Parameters
    ----------
    node_name : str
        Node name (default ``tde_controller``).
    enable_communication_interface : bool
        Offer the lifecycle services (``~/change_state``, ...); the one-process
        bring-up turns them off.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).

    Attributes
    ----------
    loop : ControlLoop or None
        The loop, once configured.
    counters : dict
        Node-level counts: ``rejected`` (messages that failed conversion),
        ``commands`` (published), ``force_limited``, ``watchdog`` (safe efforts
        published by the watchdog thread); the loop has its own.
    timing : list or None
        Set to a list to record ``(tick_start_ns, publish_ns, sample_received_ns)``
        per published command (``time.monotonic_ns``), for benchmarks.

    """

    def __init__(self, node_name: str = wire.CONTROLLER_NODE, *,
                 enable_communication_interface: bool = True, **kwargs: Any):
        super().__init__(node_name, enable_communication_interface=enable_communication_interface,
                         **kwargs)
        declare_node_parameters(self, CONTROLLER)
        # The time base must not change under a running loop (it could stop every clock).
        sim_time = copy.deepcopy(self.describe_parameter('use_sim_time'))
        sim_time.read_only = True
        sim_time.description = 'fixed at start: the time base cannot change under the loop'
        self.set_descriptor('use_sim_time', sim_time)
        self.loop: Optional[ControlLoop] = None
        self.config: Optional[Config] = None
        self.adapter: Optional[OutputAdapter] = None
        self.counters: Dict[str, int] = {'rejected': 0, 'commands': 0, 'force_limited': 0,
                                         'watchdog': 0, 'publishers': 0}
        self.timing: Optional[List[Tuple[int, int, int]]] = None
        self.last_error = ''
        self._entities: List[Any] = []
        self._timer: Any = None
        self._seq = 0
        self._lock = threading.Lock()
        self._last_publish_ns = 0
        self._watchdog: Optional[threading.Thread] = None
        self._watchdog_stop = threading.Event()
        self._force_info: Any = None
        self._last_sample_extra: Any = None
        self._planner_seen = (0, 0)
        self._priority_raised = False      # loop.thread_priority in force (while active)
        self._placement = ThreadPlacement()   # loop.control_cpu (while active)
        self._rare = RareLog(self.get_logger(), _THROTTLE)
        self.command_pub: Any = None
        if enable_communication_interface:
            self._refuse_unavailable_transitions()
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/set_enabled', self._on_set_enabled)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.get_parameter('loop.autostart').value:
            self.trigger_configure()
            if self.loop is None:
                raise ConfigError(self.last_error or 'configure failed')
            if self.get_parameter('safety.start_enabled').value:
                self.trigger_activate()

    # ------------------------------------------------------------------ lifecycle
    @property
    def lifecycle_state(self) -> str:
        """Label of the current lifecycle state (``unconfigured``, ``inactive``, ``active``...)."""
        return str(self._state_machine.current_state[1])

    def _refuse_unavailable_transitions(self) -> None:
        """
        Answer ``~/change_state`` for a transition the current state does not offer with false.

        rclpy's own handler passes a transition id straight to the state
        machine, which raises for an unavailable one (activate while
        unconfigured, configure or cleanup while active: rclpy issue 1209);
        the exception left the executor and ended the controller with exit
        code 1.  The request is now refused (``success = false``, a warning)
        and the node stays in its state.
        """
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        service = self._service_change_state
        handle = service.callback

        def checked(request, response):
            wanted = request.transition
            offered = self._state_machine.available_transitions
            ok = any(t[1] == wanted.label for t in offered) if wanted.label else \
                any(t[0] == wanted.id for t in offered)
            if ok:
                try:
                    return handle(request, response)
                except _rclpy.RCLError as err:    # not expected once checked: refuse all the same
                    self.last_error = f'transition refused: {err}'
            response.success = False
            self.get_logger().warning(
                f'change_state: transition {wanted.label or wanted.id} is not available from '
                f"'{self.lifecycle_state}' (available: {[t[1] for t in offered]}): refused")
            return response

        service.callback = checked

    @property
    def active(self) -> bool:
        """Whether the loop is active."""
        return self.loop is not None and self.loop.state.active

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Validate the parameters, build the law and every entity of the loop."""
        try:
            cfg = read_config(self, CONTROLLER)
            jmap = JointMap(names=tuple(cfg.joints), signs=cfg.input.signs,
                            offsets=cfg.input.offsets, position_scale=cfg.input.position_scale,
                            effort_scale=cfg.input.effort_scale)
            adapter = make_output_adapter(cfg, jmap)
            # The CPython kernels are ready at once; the compiled ones (the same numbers)
            # are loaded here when the cache holds them, else compiled by a child process
            # for the next activation: never loaded while the loop runs (BackgroundCompile).
            compiled = numba_available()
            controller = build_controller(cfg, backend='python' if compiled else 'auto')
        except (ConfigError, ConversionError, CoreError) as err:
            self.last_error = str(err)
            self.get_logger().error(f'invalid configuration: {err}')
            return TransitionCallbackReturn.FAILURE
        self.config = cfg
        self.jmap = jmap
        self.adapter = adapter
        # A law that plans (anticipating) plans in a process of its own in real time
        # (its plans never hold this process's lock); in lock-step inline at the same
        # defined steps, as tdectl simulate does.
        self.loop = ControlLoop(cfg, controller,
                                planner=None if cfg.loop.lockstep else self._start_planner)
        self._kernels = None
        kernels = 'python (CPython)'
        if compiled:
            self._kernels = BackgroundCompile(
                (cfg.law,), ('step',) + get_law(cfg.law).kernel_groups,
                on_cached=self._on_kernels_cached,
                on_error=lambda why: self.get_logger().warning(
                    f'numba kernels not available ({why}): staying on the CPython kernels'))
            loaded = self._load_kernels()
            if loaded is not None:
                kernels = f'numba (loaded from the cache in {loaded:.1f} s)'
            elif self._kernels is not None:
                kernels += ('; the compiled ones are not in the cache: a separate process '
                            'compiles them for the next activation (the same numbers)')
                self._kernels.start()
        self._seq = 0
        io = cfg.section(IoConfig)
        topic = cfg.output.topic or io.command_topic
        self.command_pub = self.create_publisher(adapter.msg_type(), topic, profile('command'))
        self._entities.append(self.command_pub)
        self.command_js_pub = None
        if io.command_joint_state_topic:
            # the same efforts with joint names, through its own adapter (own message)
            self._command_js = JointStateEffortAdapter(cfg.joints, jmap)
            self.command_js_pub = self.create_publisher(
                self._command_js.msg_type(), io.command_joint_state_topic,
                profile('command'))
            self._entities.append(self.command_js_pub)
        self.state_pub = self.create_publisher(Float64MultiArray, '~/state', profile('state'))
        self.diag_pub = self.create_publisher(DiagnosticArray, wire.DIAGNOSTICS_TOPIC,
                                              profile('diagnostics'))
        self.js_sub = self.create_subscription(JointState, io.joint_states_topic,
                                               self._on_joint_state, profile('joint_states_in'))
        self._entities += [self.state_pub, self.diag_pub, self.js_sub]
        self._init_state_message(cfg)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        if not cfg.loop.lockstep:
            self._timer = self.create_timer(cfg.control_period, self._on_timer, clock=steady)
            self._timer.cancel()
            self._entities.append(self._timer)
        self._entities.append(self.create_timer(cfg.section(DiagnosticsConfig).period,
                                                self.publish_diagnostics, clock=steady))
        self._entities.append(self.create_timer(0.1, self._check_publishers, clock=steady))
        self.get_logger().info(
            f'configured: law {cfg.law} on joints {list(cfg.joints)} at '
            f'{1.0 / cfg.control_period:g} Hz, '
            f"{'lock-step' if cfg.loop.lockstep else 'real time, ' + cfg.loop.trigger.value}; "
            f'{adapter.kind.value} commands on {topic}; kernels: {kernels}')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start the loop from the next sample (bumpless, reference at t = 0)."""
        assert self.loop is not None
        if self.loop.controller.backend != 'numba':
            loaded = self._load_kernels()        # when a child has filled the cache since
            if loaded is not None:
                self.get_logger().info(f'numba kernels loaded from the cache in {loaded:.1f} s: '
                                       'the law steps on them from now on (the same numbers)')
        self.loop.activate()
        # before the first period: no full garbage collection of the set-up's objects
        # inside the loop (one took ~100 ms in this process, spin.freeze_heap)
        freeze_heap(collect=True)
        self._raise_priority()
        if self._timer is not None:
            self._timer.reset()
        self._start_watchdog()
        self._pin_control_thread()          # after the watchdog's start: it moves off the CPU
        self.get_logger().info('active: closing the loop from the next joint state')
        self.publish_diagnostics()         # every transition is reported at once
        return TransitionCallbackReturn.SUCCESS

    def _raise_priority(self) -> None:
        """Put this (the executor's) thread under SCHED_FIFO per ``loop.thread_priority``."""
        assert self.loop is not None
        priority = int(self.loop.config.loop.thread_priority)
        if priority <= 0:
            return
        done, what = set_thread_priority(priority)
        self._priority_raised = done
        if done:
            self.get_logger().info(f'control thread: {what} while active')
        else:
            self.get_logger().warning(f'control thread at normal priority: {what}')

    def _lower_priority(self) -> None:
        if self._priority_raised:
            set_thread_priority(0)
            self._priority_raised = False
        self._placement.restore()

    def _pin_control_thread(self) -> None:
        """Put this (the executor's) thread alone on ``loop.control_cpu``, the others off it."""
        assert self.loop is not None
        cpu = int(self.loop.config.loop.control_cpu)
        if cpu < 0:
            return
        done, what = self._placement.pin(cpu)
        if done:
            self.get_logger().info(f'{what} while active (loop.control_cpu)')
        else:
            self.get_logger().warning(f'control thread where the scheduler puts it: {what} '
                                      '(loop.control_cpu)')

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Publish the safe effort and stop stepping."""
        self._lower_priority()
        self._stop_watchdog()
        if self.loop is not None:
            self.loop.deactivate()
            if self._timer is not None:
                self._timer.cancel()
            self._publish(self.loop.safe_action('deactivated'))
            self.publish_diagnostics()
        self.get_logger().info('inactive: safe effort published')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Leave the safe effort on the wire and release the loop's entities."""
        self._release('cleaned up')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Leave the safe effort on the wire and release everything."""
        self._release('shut down')
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Leave the safe effort on the wire; go back to unconfigured."""
        self._release('error')
        return TransitionCallbackReturn.SUCCESS

    def _release(self, why: str) -> None:
        self._lower_priority()
        self._stop_watchdog()
        if self.loop is not None and self.command_pub is not None:
            self.loop.deactivate()
            self._publish(self.loop.safe_action(why))
            self.command_pub.wait_for_all_acked(Duration(seconds=0.2))
        for entity in self._entities:
            if isinstance(entity, Timer):
                entity.cancel()
                self.destroy_timer(entity)
            elif isinstance(entity, Subscription):
                self.destroy_subscription(entity)
            else:
                self.destroy_publisher(entity)
        self._entities = []
        self._timer = None
        self.command_pub = None
        if self.loop is not None:
            self.loop.close()
        self.loop = None

    def _load_kernels(self) -> Optional[float]:
        """
        Load the compiled kernels from the cache into this process, no loop running.

        Return the seconds it took, or None when the cache lacks them (or the load
        failed: logged, the law stays on the CPython kernels).  No loop runs (the
        node is configuring or activating), so the law is switched here: its next
        step and what /diagnostics reports are on numba.
        """
        kernels, loop = self._kernels, self.loop
        if kernels is None or loop is None or not kernels.cached():
            return None
        try:
            seconds = kernels.load()
        except Exception as err:  # noqa: B902 - any failure leaves the python kernels running
            self.get_logger().warning(f'numba kernels not loaded ({type(err).__name__}: {err}): '
                                      'staying on the CPython kernels')
            self._kernels = None
            return None
        loop.controller.switch_backend('numba')
        return seconds

    def _on_kernels_cached(self, seconds: float, compiled: bool) -> None:
        """Log that the child filled the cache (its thread): they load at the next activation."""
        how = 'compiled (a cold cache)' if compiled else 'found in the cache'
        self.get_logger().info(
            f'numba kernels {how} by a separate process in {seconds:.1f} s: the law uses them '
            'from its next activation (loading them now would hold this loop up to ~70 ms); '
            'until then the CPython kernels run (the same numbers)')

    def _start_planner(self, planning: Planning) -> PlannerProcess:
        """Start the planner process of a planning law (its losses are logged once each)."""
        assert self.config is not None      # configured just before the loop is built
        cpu = int(self.config.loop.planner_cpu)
        planner = PlannerProcess(planning.offer, on_lost=planning.planner_lost,
                                 on_restored=planning.planner_restored,
                                 cpu=None if cpu < 0 else cpu)
        planner.start()
        if planner.placement is not None:
            refused = 'refused' in planner.placement
            (self.get_logger().warning if refused else self.get_logger().info)(
                f'planner process on {planner.placement} (loop.planner_cpu)'
                + (": it runs on the controller's CPUs" if refused else ''))
        return planner

    # ------------------------------------------------------------------ input
    def _on_joint_state(self, msg: JointState) -> None:
        """Convert, hand to the loop; in lock-step or sample mode, tick at once."""
        loop = self.loop
        if loop is None:
            return
        received = time.monotonic_ns()
        stamp_ns = _stamp_ns(msg.header.stamp)
        early = loop.prefilter(stamp_ns)
        if early is not None:
            if early is not SampleVerdict.INACTIVE:
                self._rare.warning(early.value, _unused(early))
            return
        try:
            js = from_joint_state_msg(msg, self.jmap)
            q_base = (base_angles_from_joint_state(msg.name, msg.position, self.adapter.mapping)
                      if isinstance(self.adapter, CartesianForceAdapter) else None)
        except ConversionError as err:
            self.counters['rejected'] += 1
            self.last_error = str(err)
            self._rare.warning('rejected', f'rejected JointState '
                               f'({self.counters["rejected"]} so far): {err}')
            return
        sample = Sample(js.q, js.qd, js.effort, stamp_ns, received, q_base)
        verdict = loop.on_sample(sample)
        if verdict is not SampleVerdict.ACCEPTED:
            if verdict is not SampleVerdict.INACTIVE:
                self._rare.warning(verdict.value, _unused(verdict))
            return
        if loop.settings.lockstep or loop.settings.trigger is LoopTrigger.SAMPLE:
            self._run_tick(received, from_sample=not loop.settings.lockstep)

    def _on_timer(self) -> None:
        self._run_tick(time.monotonic_ns(), from_sample=False)

    def _run_tick(self, received_ns: int, *, from_sample: bool) -> None:
        loop = self.loop
        if loop is None:
            return
        tick = time.monotonic_ns()
        action = loop.tick(tick, from_sample=from_sample)
        if action.publishes:
            self._publish(action, tick)
        loop.submit_plan_request()        # after the command: the request's copies wait

    def _check_publishers(self) -> None:
        loop = self.loop
        if loop is None:
            return
        for level, text in loop.take_notices():
            (self.get_logger().error if level == 'ERROR' else self.get_logger().warning)(text)
        if loop.settings.lockstep:
            return
        self._check_planner(loop)
        n = self.js_sub.get_publisher_count()
        self.counters['publishers'] = n
        if n > 1 and not loop.config.safety.allow_multiple_publishers:
            topic = loop.config.section(IoConfig).joint_states_topic
            reason = (f'{n} publishers on {topic}: refusing mixed joint states '
                      '(safety.allow_multiple_publishers)')
            if loop.state.external_fault is None:
                self.get_logger().error(reason)
            loop.set_external_fault(reason)
        elif loop.state.external_fault is not None:
            loop.set_external_fault(None)

    def _check_planner(self, loop: ControlLoop) -> None:
        """Log each loss and each restart of the planner process once."""
        planner = loop.planner
        if not isinstance(planner, PlannerProcess):
            return
        seen = self._planner_seen
        if planner.losses > seen[0]:
            self.get_logger().error(
                f'planner lost ({planner.last_error}; {planner.losses} so far): the law '
                'returns bumplessly to its reactive tracker'
                + ('' if planner.restarts < planner.max_restarts else
                   '; no more restarts'))
        if planner.ready and planner.restarts > seen[1]:
            self.get_logger().info('planner process restarted: anticipation resumes')
        self._planner_seen = (planner.losses, planner.restarts if planner.ready else seen[1])

    # ------------------------------------------------------------------ output
    def _publish(self, action: Action, tick_ns: int = 0) -> None:
        """Publish the action's torque, clipped again; the safe command for SAFE."""
        loop = self.loop
        adapter = self.adapter
        if loop is None or adapter is None or self.command_pub is None:
            return
        limits = loop.limits
        u = clip_to_limits(action.u, limits.lower, limits.upper, loop.safe_u)
        q_base = action.sample.extra if action.sample is not None else None
        with self._lock:
            self._seq += 1
            seq = self._seq
            stamp_ns = self.get_clock().now().nanoseconds if adapter.stamped else 0
            safe = action.kind is ActionKind.SAFE
            try:
                if safe or (adapter.needs_base_angles and q_base is None):
                    msg, info = adapter.zero_message(answer_ns=action.stamp_ns, seq=seq,
                                                     stamp_ns=stamp_ns), None
                else:
                    msg, info = adapter.payload(u, answer_ns=action.stamp_ns, seq=seq,
                                                stamp_ns=stamp_ns, q_base=q_base)
            except ConversionError as err:     # not expected: inputs are validated
                self.last_error = f'output adapter failed, publishing the safe command: {err}'
                self._rare.error('adapter', self.last_error)
                msg, info = adapter.zero_message(answer_ns=action.stamp_ns, seq=seq,
                                                 stamp_ns=stamp_ns), None
            self.command_pub.publish(msg)
            self._last_publish_ns = time.monotonic_ns()
        self.counters['commands'] += 1
        if self.timing is not None and action.sample is not None:
            self.timing.append((tick_ns, self._last_publish_ns, action.sample.received_ns))
        if info is not None:
            self._force_info = info
            if info.limited:
                self.counters['force_limited'] += 1
                self._rare.warning('force_limited', lambda: (
                    f'force limited near a singularity or at output.max_force (sigma_min '
                    f'{info.sigma_min:.4f} m/rad, {self.counters["force_limited"]} commands so '
                    'far): the applied torque differs from the command'))
        elif safe:
            self._force_info = None
        if action.kind is ActionKind.SAFE and action.reason not in _DELIBERATE:
            self._rare.warning('safe', f'safe effort: {action.reason}')
        if self.command_js_pub is not None:
            msg, _ = self._command_js.message(u, stamp_ns=self.get_clock().now().nanoseconds)
            self.command_js_pub.publish(msg)
        if action.kind is ActionKind.STEP and action.result is not None:
            every = loop.config.section(IoConfig).state_decimation
            if every and loop.state.counters.steps % every == 0:
                self._publish_state(action)

    def _init_state_message(self, cfg: Config) -> None:
        n = cfg.n_joints
        rows = len(wire.STATE_SIGNALS)
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [
            MultiArrayDimension(label=wire.signal_label(), size=rows, stride=rows * n),
            MultiArrayDimension(label=wire.joint_label(cfg.joints), size=n, stride=n)]
        # One buffer, filled in place; assigning it to the message is one C-level copy
        # (rclpy's setter copies an array.array), no Python objects per cycle.
        self._state_data = array.array('d', bytes(8 * rows * n))
        self._state_buf = np.frombuffer(self._state_data, dtype=np.float64).reshape(rows, n)
        self._state_buf[:] = np.nan
        self._rows = {name: i for i, name in enumerate(wire.STATE_SIGNALS)}
        self._state_buf[self._rows['effort_min']] = cfg.limits.effort_min
        self._state_buf[self._rows['effort_max']] = cfg.limits.effort_max

    def _publish_state(self, action: Action) -> None:
        """Fill the reused ``~/state`` message in place and publish it."""
        res, buf, rows = action.result, self._state_buf, self._rows
        assert res is not None and action.sample is not None
        buf[rows['stamp']] = action.t
        buf[rows['q']] = action.sample.q
        buf[rows['tau_cmd']] = res.tau_cmd
        buf[rows['u']] = res.u
        buf[rows['saturated']] = res.saturated
        for name, value in res.diagnostics.items():
            row = rows.get(name)
            if row is not None:
                buf[row] = value
        self._state_msg.data = self._state_data
        self.state_pub.publish(self._state_msg)

    # ------------------------------------------------------------------ watchdog thread
    def _start_watchdog(self) -> None:
        loop = self.loop
        if loop is None or loop.settings.lockstep or self._watchdog is not None:
            return
        self._watchdog_stop.clear()
        self._last_publish_ns = time.monotonic_ns()
        self._watchdog = threading.Thread(target=self._watch, name='tdectl-watchdog',
                                          daemon=True)
        self._watchdog.start()

    def _stop_watchdog(self) -> None:
        if self._watchdog is not None:
            self._watchdog_stop.set()
            self._watchdog.join(timeout=1.0)
            self._watchdog = None

    def _watch(self) -> None:
        """Publish the safe command if the executor thread stops publishing (steady clock)."""
        loop = self.loop
        adapter = self.adapter
        if loop is None or adapter is None:
            return
        period = max(loop.settings.period_ns, 1_000_000)
        # The executor's own path (a SAFE tick once the input is stale) goes first;
        # this thread only acts when that path itself has stopped.
        timeout = loop.settings.timeout_ns + max(5 * period, loop.settings.timeout_ns // 2)
        # Polled at a twentieth of that (3.75 ms for the 50 ms default), not every
        # period: a thread waking at 1 kHz competes for the GIL and the two cores
        # with the executor it watches.  The safe command goes out within
        # timeout + poll of the last publish.
        poll = max(period, timeout // 20)
        while not self._watchdog_stop.wait(poll * 1e-9):
            state = loop.state
            if not state.active or state.last_u is None:
                continue        # nothing was commanded yet: nothing to take back
            if time.monotonic_ns() - self._last_publish_ns <= timeout:
                continue
            got = self._lock.acquire(timeout=poll * 1e-9)
            try:
                self._seq += 1
                msg = adapter.zero_message(seq=self._seq, stamp_ns=0)
                pub = self.command_pub
                if pub is not None:
                    pub.publish(msg)
                self._last_publish_ns = time.monotonic_ns()
                self.counters['watchdog'] += 1
            finally:
                if got:
                    self._lock.release()

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, params) -> SetParametersResult:
        updates = {k: v for k, v in updates_from(params).items() if k != 'use_sim_time'}
        if not updates:
            return SetParametersResult(successful=True)
        loop = self.loop
        try:
            # rclpy calls this once per parameter of a non-atomic request (what `ros2
            # param load` and rqt send): each builds on the ones before it, so all of
            # them reach the loop and apply together at its next cycle boundary.
            base = (loop.next_config if loop is not None else read_config(self, CONTROLLER))
            new = base.with_params(updates)
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if loop is not None:
            loop.request_update(new)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ services
    def _on_reset(self, request, response):
        loop = self.loop
        ok = loop is not None and loop.request_reset()
        response.success = bool(ok)
        response.message = ('re-initialising from the measurement at the next control step'
                            if ok else 'not active or no valid joint state yet: nothing to '
                            'reset from')
        return response

    def _on_set_enabled(self, request, response):
        """Activate (``true``) or deactivate (``false``) through the lifecycle."""
        current = self._state_machine.current_state[0]
        if request.data:
            if current == LifecycleStateMsg.PRIMARY_STATE_UNCONFIGURED:
                self.trigger_configure()
            if self._state_machine.current_state[0] == LifecycleStateMsg.PRIMARY_STATE_INACTIVE:
                self.trigger_activate()
        elif current == LifecycleStateMsg.PRIMARY_STATE_ACTIVE:
            self.trigger_deactivate()
        response.success = self.active == bool(request.data)
        response.message = (('enabled' if self.active else f'not enabled: {self.last_error}')
                            if request.data else 'disabled: the safe effort was published')
        return response

    def publish_safe_stop(self, wait: float = 0.5) -> bool:
        """
        Publish the safe effort once (deactivating) and wait until it is acknowledged.

        Returns whether every matched subscriber acknowledged it within
        ``wait`` seconds (always true when there is none or nothing is configured).
        """
        if self._state_machine.current_state[0] == LifecycleStateMsg.PRIMARY_STATE_ACTIVE:
            self.trigger_deactivate()
        elif self.loop is not None:
            self._publish(self.loop.safe_action('stopping'))
        if self.command_pub is None:
            return True
        return self.command_pub.wait_for_all_acked(Duration(seconds=wait))

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_status(self) -> DiagnosticStatus:
        """Return the node's status (also published on ``/diagnostics``)."""
        loop = self.loop
        name = f'{self.get_name()}: control loop'
        if loop is None:
            return DiagnosticStatus(level=DiagnosticStatus.WARN, name=name,
                                    message=f'{self.lifecycle_state}: not configured',
                                    values=[KeyValue(key='last_error', value=self.last_error)])
        st = loop.status(time.monotonic_ns())
        level = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
                 'ERROR': DiagnosticStatus.ERROR}[st.level]
        values: Dict[str, Any] = dict(st.values)
        values.update({'lifecycle': self.lifecycle_state,
                       'backend': loop.controller.backend,
                       'output_adapter': self.adapter.kind.value if self.adapter else '',
                       'rejected_messages': self.counters['rejected'],
                       'commands': self.counters['commands'],
                       'watchdog_safe_commands': self.counters['watchdog'],
                       'joint_state_publishers': self.counters['publishers'],
                       'node_error': self.last_error})
        if isinstance(self.adapter, CartesianForceAdapter):
            info = self._force_info
            values['limited'] = bool(info is not None and info.limited)
            values['sigma_min'] = 'nan' if info is None else f'{info.sigma_min:.5f}'
            values['force'] = '0' if info is None else ' '.join(f'{v:.4f}' for v in info.force)
            values['force_limited_commands'] = self.counters['force_limited']
        return DiagnosticStatus(
            level=level, name=name, message=st.message, hardware_id=','.join(loop.config.joints),
            values=[KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                    for k, v in values.items()])

    def publish_diagnostics(self) -> None:
        """Publish the diagnostics message."""
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostics_status()]
        self.diag_pub.publish(msg)

    def destroy_node(self):
        """
        Stop the watchdog and planner threads, then destroy the node and its state machine.

        rclpy's ``LifecycleNode`` leaves its lifecycle state machine alive, and
        the state machine holds the node's handle: the node, and with the last
        node of its context the DDS participant, would outlive ``destroy_node``.
        A participant left behind in a process that goes on (``tdectl demo``'s
        one-process bring-up, a test process) is a zombie on the domain: after
        one, two other processes on this machine exchanged nothing for 15 s to
        over 120 s although they had matched (``test/ros/test_closed_loop.py``).
        """
        self._stop_watchdog()
        if self.loop is not None:
            self.loop.close()
        self._state_machine.destroy_when_not_in_use()
        return super().destroy_node()


def main(args=None) -> int:
    """Run the controller node (``ros2 run tdectl_ros controller``)."""
    return run_node(args, executable='controller', table=CONTROLLER, summary=_SUMMARY,
                    factory=ControllerNode, run=spin_executor,
                    errors=(ConfigError, ConversionError), own_signals=True)


if __name__ == '__main__':
    raise SystemExit(main())
