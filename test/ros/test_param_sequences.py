"""
Any sequence of parameter requests leaves the node reporting exactly what runs (issue 20).

A property test (hypothesis, seeded) on the controller node: a sequence of set-parameters
requests, each atomic (``set_parameters_atomically``: all or nothing, what
``ros2 service call .../set_parameters_atomically`` sends) or not (``set_parameters``:
one decision per parameter, what ``ros2 param load`` and rqt send), of one to four
runtime-settable parameters with values the table accepts or refuses (out of range, NaN,
a wrong length).  The node's own set-parameters methods are the services' handlers.
Between requests the node runs a few control periods on joint states fed to its
callbacks by hand (no executor: deterministic).

After every request and its periods, every parameter the node reports (read back as a
configuration) equals the configuration its loop runs; after the last, once the gain
ramp is over, the law runs exactly the parameters that configuration gives.
"""

import math

from hypothesis import event, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402, I100
from sensor_msgs.msg import JointState  # noqa: E402

from tdectl_ros.core import Config  # noqa: E402
from tdectl_ros.core.config import CONTROLLER, node_params  # noqa: E402
from tdectl_ros.core.laws import law_names, law_params  # noqa: E402
from tdectl_ros.core.laws.spec import ChangeKind  # noqa: E402
from tdectl_ros.ros.controller_node import ControllerNode  # noqa: E402
from tdectl_ros.ros.params import read_config  # noqa: E402

TABLE = node_params(CONTROLLER)
#: Runtime-settable and meaningful to vary here (topics would only move the wiring).
SETTABLE = tuple(s for s in TABLE if not s.read_only
                 and (s.choices or s.kind in ('bool', 'int', 'float', 'float[]')))
BASE = {'reference.type': 'constant', 'reference.offset': [0.1, 0.2],
        'options.gravity_compensation': True, 'gains.kp': [30.0, 10.0],
        'gains.kd': [3.0, 0.5], 'safety.joint_state_timeout': 1.0,
        'safety.gain_ramp_time': 0.01}


def _float(draw, spec, current):
    lo = -1e6 if spec.min is None else spec.min
    hi = 1e6 if spec.max is None else spec.max
    if draw(st.booleans()):                    # near the current value: mostly accepted
        base = current if current != 0.0 else 1.0
        value = base * 10.0 ** draw(st.floats(-0.5, 0.5))
    else:                                      # anywhere in (or just outside) the range
        value = draw(st.floats(lo - 1.0, hi + 1.0, allow_nan=False))
    return float(value)


@st.composite
def values(draw, spec, cfg):
    """Return a value for ``spec``: usually one the table accepts, sometimes not."""
    current = spec.get(cfg)
    if spec.choices:
        return draw(st.sampled_from(spec.choices))
    if spec.kind == 'bool':
        return draw(st.booleans())
    if spec.kind == 'int':
        return int(draw(st.integers(int(current) - 3, int(current) + 3)))
    if spec.kind == 'float':
        return math.nan if draw(st.integers(0, 9)) == 0 else _float(draw, spec, float(current))
    n = len(current)
    if draw(st.integers(0, 9)) == 0:           # a wrong length
        n = draw(st.sampled_from([1, 3]))
    out = [_float(draw, spec, float(current[i % len(current)])) for i in range(n)]
    if draw(st.integers(0, 9)) == 0:
        out[0] = math.nan
    return out


@st.composite
def requests(draw):
    """Return ``(law, [(atomic, {name: value}, periods)])``."""
    law = draw(st.sampled_from([name for name in law_names() if name != 'anticipating']))
    cfg = Config().with_params({**BASE, 'law': law})
    out = []
    for _ in range(draw(st.integers(1, 5))):
        specs = draw(st.lists(st.sampled_from(SETTABLE), min_size=1, max_size=4,
                              unique_by=lambda s: s.name))
        out.append((draw(st.booleans()), {s.name: draw(values(s, cfg)) for s in specs},
                    draw(st.integers(1, 3))))
    return law, out


class _Driver:
    """Stamped joint states at 1 kHz, handed to the node's callbacks, one period each."""

    def __init__(self, node):
        self.node = node
        self.k = 0

    def periods(self, n):
        for _ in range(n):
            msg = JointState()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                10 ** 12 + self.k * 1_000_000, 1_000_000_000)
            msg.name = ['joint1', 'joint2']
            msg.position = [0.1 + 1e-4 * math.sin(self.k * 1e-2), 0.2]
            msg.effort = [0.0, 0.0]
            self.node._on_joint_state(msg)
            self.node._on_timer()
            self.k += 1


def _reported(node):
    cfg = read_config(node, CONTROLLER)
    return {s.name: s.get(cfg) for s in TABLE}


def _running(loop):
    return {s.name: s.get(loop.next_config) for s in TABLE}


def _same(a, b):
    """Compare two reports (tuples of floats compare by value; NaN never appears)."""
    assert a.keys() == b.keys()
    diff = {k: (a[k], b[k]) for k in a if a[k] != b[k]}
    assert not diff, diff


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(case=requests())
def test_the_node_reports_what_runs_after_any_sequence_of_requests(ctx, case):
    law, sequence = case
    node = ControllerNode(context=ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in {**BASE, 'law': law}.items()])
    try:
        loop = node.loop
        assert loop is not None and loop.state.active
        driver = _Driver(node)
        driver.periods(5)
        for atomic, updates, periods in sequence:
            params = [Parameter(k, value=v) for k, v in updates.items()]
            if atomic:
                results = [node.set_parameters_atomically(params)]
            else:
                results = node.set_parameters(params)
            event(f'{"atomic" if atomic else "one by one"}, {len(params)} parameters, '
                  f'{sum(r.successful for r in results)} of {len(results)} results accepted')
            driver.periods(periods)
            assert loop.next_config is loop.config         # applied at the cycle boundary
            _same(_reported(node), _running(loop))
        for _ in range(100):                               # the ramp ends (<= 10 s / 1 kHz)
            if not loop.ramping:
                break
            driver.periods(100)
        assert not loop.ramping
        assert loop.controller.change(loop.controller.params,
                                      law_params(loop.config)) is ChangeKind.SAME
        assert np.all(np.isfinite(loop.state.last_u))
    finally:
        node.destroy_node()
