"""
Floods of refused samples and the effort fallback, through the node (issue 20 rows 6, 9).

A refused sample must cost the controller microseconds: the count comes
first and the log at most once per second.  Every call into rclpy's logger
costs a fraction of a millisecond even when its throttle prints nothing, so
the tests count the calls that reach it (``RcutilsLogger.log``, through
which every ``warning``/``error`` goes) during a flood.  The cost itself is
measured in ``bench/bench_flood.py``.
"""

import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.impl.rcutils_logger import RcutilsLogger  # noqa: E402, I100
from sensor_msgs.msg import JointState  # noqa: E402

from test_controller_node import Harness, NAMES, PD  # noqa: E402

FLOOD = 400


@pytest.fixture
def log_calls(monkeypatch):
    """Record every message that reaches rclpy's logger (throttled or not; none printed)."""
    calls = []

    def log(self, message, severity, **kwargs):    # counted, not printed
        calls.append(str(message))
        return True

    monkeypatch.setattr(RcutilsLogger, 'log', log)
    return calls


def _rig(ctx, spin_until, feed_until, **overrides):
    params = dict(PD)
    params.update(overrides)
    return Harness(ctx, params, spin_until, feed_until)


def _seconds(start):
    """Return the warnings allowed since ``start``: one, and one per full second after."""
    return 1 + math.ceil(time.monotonic() - start)


def _state(harness, stamp=None):
    msg = JointState()
    msg.header.stamp = harness.driver.get_clock().now().to_msg() if stamp is None else stamp
    msg.name, msg.position = NAMES, [0.1, 0.2]
    return msg


def test_a_flood_of_duplicates_is_counted_not_logged(ctx, spin_until, feed_until, log_calls):
    h = _rig(ctx, spin_until, feed_until)
    try:
        assert h.feed_until(NAMES, [0.1, 0.2], lambda: len(h.commands) >= 3)
        counters = h.ctrl.loop.state.counters
        before, logged = counters.duplicates, len(log_calls)
        msg = _state(h)
        h.js_pub.publish(msg)                       # one new state, then its copies
        start = time.monotonic()
        for k in range(1, FLOOD + 1):               # one at a time: no queue drops any
            h.js_pub.publish(msg)
            assert h.spin_until(lambda: counters.duplicates >= before + k)
        assert counters.duplicates == before + FLOOD
        flood_logs = [m for m in log_calls[logged:] if 'duplicate' in m]
        # one warning per second of flood (with how many it left out), not one per copy
        assert 1 <= len(flood_logs) <= _seconds(start), flood_logs[:3]
    finally:
        h.close()


def test_a_flood_of_zero_stamps_is_counted_not_logged(ctx, spin_until, feed_until, log_calls):
    h = _rig(ctx, spin_until, feed_until, **{'loop.stamp_source': 'header'})
    try:
        assert h.feed_until(NAMES, [0.1, 0.2], lambda: len(h.commands) >= 3)
        counters = h.ctrl.loop.state.counters
        logged = len(log_calls)
        msg = _state(h, stamp=JointState().header.stamp)       # zero
        start = time.monotonic()
        for k in range(1, FLOOD + 1):
            h.js_pub.publish(msg)
            assert h.spin_until(lambda: counters.zero_stamps >= k)
        assert counters.zero_stamps == FLOOD
        flood_logs = [m for m in log_calls[logged:] if 'zero' in m]
        assert 1 <= len(flood_logs) <= _seconds(start), flood_logs[:3]
    finally:
        h.close()


def test_missing_effort_fallback_is_announced_once_and_shown(ctx, spin_until, feed_until,
                                                             log_calls):
    # the proposed law takes u(t-L) from the reported effort (options.u_prev: measured,
    # the default); these states carry none
    h = _rig(ctx, spin_until, feed_until, law='proposed',
             **{'reference.type': 'constant'})
    try:
        assert h.ctrl.loop.controller.reported_effort
        loop = h.ctrl.loop
        assert h.feed_until(NAMES, [0.1, 0.2],
                            lambda: len(h.commands) >= 20 and 'missing_effort' in
                            loop.state.announced and not loop.state.notices)
        h.feed_for(NAMES, [0.1, 0.2], 0.3)          # three more checks of the node's
        said = [m for m in log_calls if 'options.u_prev' in m]
        assert len(said) == 1, said
        assert 'effort_fallback_hz = 50.0 Hz' in said[0]
        assert h.ctrl.loop.state.counters.missing_efforts >= 20
        values = {kv.key: kv.value for kv in h.ctrl.diagnostics_status().values}
        assert values['effort_source'] == 'fallback: none reported'
        assert int(values['missing_efforts']) >= 20
        # the same states with an effort: the reported one is used again
        assert feed_until(h.executor, lambda: h.publish(NAMES, [0.1, 0.2], (), (0.5, -0.5)),
                          lambda: loop.state.latest.effort is not None)
        values = {kv.key: kv.value for kv in h.ctrl.diagnostics_status().values}
        assert values['effort_source'] == 'reported'
    finally:
        h.close()


def test_no_announcement_when_the_law_does_not_read_the_effort(
        ctx, spin_until, feed_until, log_calls):
    h = _rig(ctx, spin_until, feed_until, law='proposed',
             **{'reference.type': 'constant', 'options.u_prev': 'applied'})
    try:
        loop = h.ctrl.loop
        assert h.feed_until(NAMES, [0.1, 0.2], lambda: len(h.commands) >= 20)
        h.feed_for(NAMES, [0.1, 0.2], 0.2)
        assert not [m for m in log_calls if 'options.u_prev' in m]
        assert not loop.state.announced
        values = {kv.key: kv.value for kv in h.ctrl.diagnostics_status().values}
        assert values['effort_source'] == 'not used'
    finally:
        h.close()
