"""
A runtime parameter change through the node's parameter service, for every law, in real time.

The controller node runs each law in real time (timer trigger, steady clock) on the joint
states of a driver node; a ``SetParameters`` request (one of the law's own gains, and
``io.state_decimation``: the change that once killed law ``anticipating``) goes through
``/tde_controller/set_parameters`` like ``ros2 param set``.  The commands must keep coming:
none of the node's 1 kHz ticks is lost to an exception, the node stays active, and what
it reports is what runs.
"""

import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.srv import SetParameters  # noqa: E402, I100
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.core import Config, get_law, law_names  # noqa: E402
from tdectl_ros.ros.controller_node import ControllerNode  # noqa: E402

WAIT = 60.0


def _overrides(law):
    return [Parameter(k, value=v) for k, v in {
        'law': law, 'reference.type': 'constant', 'reference.offset': [0.1, 0.2],
        'options.gravity_compensation': True, 'gains.kp': [30.0, 10.0],
        'gains.kd': [3.0, 0.5], 'safety.joint_state_timeout': 0.5}.items()]


def _change(law):
    """Return one of the law's own gains, 20 % up (an accepted value), and the decimation."""
    gain = get_law(law).tunable[-1]
    value = [v * 1.2 for v in getattr(Config().gains, gain)]
    return {f'gains.{gain}': value, 'io.state_decimation': 3}


@pytest.mark.parametrize('law', law_names())
def test_a_runtime_change_keeps_the_commands_coming(ctx, law):
    node = ControllerNode(context=ctx, parameter_overrides=_overrides(law))
    driver = rclpy.create_node('driver', context=ctx)
    pub = driver.create_publisher(JointState, '/joint_states', 10)
    commands = []
    driver.create_subscription(Float64MultiArray, '/effort_controller/commands',
                               lambda m: commands.append(time.monotonic()),
                               QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    client = driver.create_client(SetParameters, '/tde_controller/set_parameters')
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(driver)

    def feed_for(seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until is not None and until()):
            msg = JointState()
            msg.header.stamp = driver.get_clock().now().to_msg()
            msg.name = ['joint1', 'joint2']
            msg.position = [0.15, 0.25]
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.001)

    try:
        assert client.wait_for_service(timeout_sec=WAIT)
        feed_for(WAIT, until=lambda: len(commands) > 200)        # the loop runs
        assert len(commands) > 200, node.last_error
        change = _change(law)
        request = SetParameters.Request()
        request.parameters = [Parameter(k, value=v).to_parameter_msg()
                              for k, v in change.items()]
        future = client.call_async(request)
        feed_for(WAIT, until=future.done)
        assert future.done() and all(r.successful for r in future.result().results), \
            [r.reason for r in future.result().results]
        n = len(commands)
        t_change = time.monotonic()
        feed_for(1.0)
        after = [t for t in commands[n:] if t > t_change]
        # the node kept ticking through the change: commands all along the second after it
        assert len(after) > 100, (law, len(after))
        gaps = [b - a for a, b in zip([t_change] + after, after)]
        assert max(gaps) < 0.3, (law, max(gaps))
        assert node.active and node.loop.state.counters.step_errors == 0
        assert node.loop.state.counters.update_errors == 0
        # what the node reports is what runs
        gain = next(k for k in change if k.startswith('gains.'))
        assert list(node.get_parameter(gain).value) == pytest.approx(change[gain])
        assert node.loop.config.io.state_decimation == 3
        assert list(getattr(node.loop.config.gains, gain.split('.')[1])) == \
            pytest.approx(change[gain])
    finally:
        ex.shutdown()
        node.destroy_node()
        driver.destroy_node()
