"""
``~/change_state`` for a transition the current state does not offer is refused; the node stays up.

rclpy's handler hands a transition id to the state machine unchecked, which
raises ``RCLError`` for an unavailable one (rclpy issue 1209); the exception
left the executor and the controller exited with code 1, with the driver
holding its last command.  Requests here come from another node through the
real service: in process (a private Context) and to a controller process.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from lifecycle_msgs.msg import State, Transition  # noqa: E402, I100
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.ros.controller_node import ControllerNode  # noqa: E402

PD = {'law': 'pd', 'reference.type': 'constant', 'reference.offset': [0.0, 0.0],
      'gains.kp': [10.0, 20.0], 'gains.kd': [0.0, 0.0], 'safety.joint_state_timeout': 1.0}


class Caller:
    """A peer node: lifecycle client, joint-state publisher, command recorder."""

    def __init__(self, ctx, executor, spin_until, node_name='/tde_controller'):
        self.node = rclpy.create_node('operator', context=ctx)
        self.executor = executor
        executor.add_node(self.node)
        self._spin = spin_until
        self.change = self.node.create_client(ChangeState, f'{node_name}/change_state')
        self.get = self.node.create_client(GetState, f'{node_name}/get_state')
        self.js_pub = self.node.create_publisher(JointState, '/joint_states', 10)
        self.commands = []
        self.node.create_subscription(
            Float64MultiArray, '/effort_controller/commands',
            lambda m: self.commands.append(list(m.data)),
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def _call(self, client, request):
        assert self._spin(self.executor, lambda: client.service_is_ready())
        future = client.call_async(request)
        assert self._spin(self.executor, future.done)
        return future.result()

    def transition(self, tid):
        return self._call(self.change, ChangeState.Request(transition=Transition(id=tid))).success

    def state(self):
        return self._call(self.get, GetState.Request()).current_state.id

    def command_after_a_state(self):
        """Publish joint states until a new command arrives; return it."""
        n = len(self.commands)
        deadline = time.monotonic() + 60.0
        while len(self.commands) <= n and time.monotonic() < deadline:
            msg = JointState(name=['joint1', 'joint2'], position=[0.1, 0.2])
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.js_pub.publish(msg)
            self.executor.spin_once(timeout_sec=0.005)
        return self.commands[-1] if len(self.commands) > n else None


@pytest.fixture
def operated(ctx, spin_until, request):
    overrides = dict(PD, **getattr(request, 'param', {}))
    ctrl = ControllerNode(context=ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in overrides.items()])
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(ctrl)
    caller = Caller(ctx, executor, spin_until)
    yield ctrl, caller
    executor.shutdown()
    caller.node.destroy_node()
    ctrl.destroy_node()


@pytest.mark.parametrize('operated', [{'loop.autostart': False}], indirect=True)
def test_activate_while_unconfigured_is_refused(operated):
    ctrl, op = operated
    assert op.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert op.transition(Transition.TRANSITION_ACTIVATE) is False
    assert op.transition(Transition.TRANSITION_DEACTIVATE) is False
    assert op.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert op.transition(Transition.TRANSITION_CONFIGURE) is True     # the valid one still works
    assert op.state() == State.PRIMARY_STATE_INACTIVE


@pytest.mark.parametrize('tid', [Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_CLEANUP,
                                 Transition.TRANSITION_ACTIVATE,
                                 Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 99])
def test_wrong_transitions_while_active_are_refused_and_the_loop_runs_on(operated, tid):
    ctrl, op = operated
    assert op.state() == State.PRIMARY_STATE_ACTIVE
    assert op.command_after_a_state() == pytest.approx([-1.0, -4.0])
    assert op.transition(tid) is False
    assert op.state() == State.PRIMARY_STATE_ACTIVE and ctrl.active
    assert op.command_after_a_state() == pytest.approx([-1.0, -4.0])   # still closing the loop


def test_the_controller_process_survives_a_wrong_transition(ctx, spin_until, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, '-m', 'tdectl_ros.ros.controller_node', '--ros-args',
         *[a for k, v in PD.items() for a in ('-p', f'{k}:={_ros(v)}')]],
        stdout=subprocess.DEVNULL, stderr=open(tmp_path / 'err.txt', 'w'), cwd=tmp_path,
        env=dict(os.environ))
    executor = SingleThreadedExecutor(context=ctx)
    op = Caller(ctx, executor, spin_until)
    try:
        assert op.state() == State.PRIMARY_STATE_ACTIVE
        assert op.transition(Transition.TRANSITION_CONFIGURE) is False
        assert op.transition(Transition.TRANSITION_CLEANUP) is False
        assert op.state() == State.PRIMARY_STATE_ACTIVE
        assert proc.poll() is None, (tmp_path / 'err.txt').read_text()[-2000:]
        # still the same node: a valid transition is taken
        assert op.transition(Transition.TRANSITION_DEACTIVATE) is True
        assert op.state() == State.PRIMARY_STATE_INACTIVE
    finally:
        executor.shutdown()
        op.node.destroy_node()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
    assert code == 0
    assert 'Traceback' not in (tmp_path / 'err.txt').read_text()


def _ros(value):
    if isinstance(value, list):
        return '[' + ','.join(_ros(v) for v in value) + ']'
    return str(value)
