"""
Runtime parameter changes, for every law and every parameter a running controller accepts.

A property test (hypothesis, seeded): a law runs a closed loop on the simulated arm,
then one runtime-settable parameter of the controller's table (every one that is not
read-only) changes to a random value the table accepts, through the loop's update path
(what the node's set-parameters callback queues).  Whatever the law and the parameter:

* the loop keeps stepping: every tick of the 0.5 s after the change is a STEP;
* every torque is finite and inside the limits;
* the law itself says how it changes (ChangeKind): a numbers-only change (RAMP) moves
  the torque, in any period of the ramp, at most 1.5 times as fast as the law moves it
  by itself just before the change or just after the ramp, plus 0.1 % of the torque
  range (the gentle reference moves the torque by a few mN m per period, the size of the
  estimation noise; a change applied at once steps it by N m: 9.7 N m for K1 2 -> 8 in
  ``test_gain_changes_are_ramped_in_without_a_torque_step``); a discrete change (SWITCH)
  restarts the law bumplessly (its reset takes the torque it replaces as ``u_prev``);
  a change that alters nothing (SAME) leaves the torques exactly as without it.

The reference of the runs is a gentle one that never saturates, so that two runs that
differ only by the change stay comparable (no saturation episode to amplify a rounding).
"""

import math

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from tdectl_ros.core import Config
from tdectl_ros.core.config import node_params
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.laws import law_names, law_params
from tdectl_ros.core.laws.spec import ChangeKind
from tdectl_ros.loop import ActionKind, ControlLoop

from test_control_loop import FakeRobot, run

#: Every parameter the running controller accepts (not read-only in the table).
SETTABLE = tuple(s for s in node_params('controller') if not s.read_only)
BASE = {'simulation.duration': 2.0, 'reference.sin_amplitude': [0.1, 0.1],
        'reference.cos_amplitude': [0.1, 0.1], 'simulation.q0': [0.1, 0.1],
        'disturbance.type': 'none', 'options.gravity_compensation': True,
        'gains.kp': [30.0, 10.0], 'gains.kd': [3.0, 0.5]}
RAMP_STEPS = 200        # safety.gain_ramp_time 0.2 s at L = 1 ms (the default)


def _number(draw, spec, current):
    """Return a value of a float parameter: in its bounds, log-uniform around ``current``."""
    lo = -math.inf if spec.min is None else spec.min
    hi = math.inf if spec.max is None else spec.max
    if math.isfinite(lo) and math.isfinite(hi) and hi - lo <= 10.0:
        value = draw(st.floats(lo, hi, allow_nan=False, exclude_min=spec.min_open,
                               exclude_max=spec.max_open))
    else:
        base = current if current not in (0.0,) else 1.0
        value = base * 10.0 ** draw(st.floats(-1.0, 1.0))
        if draw(st.booleans()) and current == 0.0:
            value = 0.0
    return float(value)


@st.composite
def changes(draw, cfg):
    """Return ``(name, value)``: one runtime-settable parameter and a new value for it."""
    spec = draw(st.sampled_from(SETTABLE))
    current = spec.get(cfg)
    kind = spec.kind
    if spec.choices:
        value = draw(st.sampled_from(spec.choices))
    elif kind == 'bool':
        value = draw(st.booleans())
    elif kind == 'int':
        value = int(draw(st.integers(max(0, int(current) - 5), int(current) + 5)))
    elif kind == 'float':
        value = _number(draw, spec, float(current))
    elif kind == 'float[]':
        value = [_number(draw, spec, float(v)) for v in current]
    else:                                             # str, str[]: names of topics
        value = current if not isinstance(current, tuple) else list(current)
    return spec.name, value


def _start(law):
    cfg = Config().with_params({**BASE, 'law': law})
    robot = FakeRobot(cfg)
    loop = ControlLoop(cfg)
    loop.activate()
    run(loop, robot, 700)                         # past the start (and the first plans)
    return cfg, robot, loop


def _torques(actions):
    return np.array([a.u for a in actions])


@pytest.mark.parametrize('law', law_names())
@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=st.data())
def test_any_accepted_runtime_change_keeps_the_law_stepping_within_the_limits(law, data):
    cfg, robot, loop = _start(law)
    name, value = data.draw(changes(cfg))
    try:
        new = loop.config.with_params({name: value})
    except ConfigError:
        assume(False)                              # the table refuses it: not a case here
    before = _torques(run(loop, robot, 100))
    kind = loop.controller.change(loop.controller.params, law_params(new))
    loop.request_update(new)
    actions = run(loop, robot, 500)
    assert all(a.kind is ActionKind.STEP for a in actions), \
        (name, value, [a.reason for a in actions if a.kind is not ActionKind.STEP][:3])
    u = _torques(actions)
    lo, hi = cfg.torque_limits.lower_array, cfg.torque_limits.upper_array
    assert np.all(np.isfinite(u)) and np.all(u >= lo) and np.all(u <= hi), (name, value)
    assert loop.config is new and not loop.ramping
    if kind is ChangeKind.RAMP:
        own_before = np.abs(np.diff(before, axis=0)).max()
        own_after = np.abs(np.diff(u[RAMP_STEPS:], axis=0)).max()
        ramp = np.abs(np.diff(np.vstack([before[-1:], u[:RAMP_STEPS + 1]]), axis=0)).max()
        span = float(np.max(hi - lo))
        assert ramp <= 1.5 * max(own_before, own_after) + 1e-3 * span, \
            (name, value, ramp, own_before, own_after)


@pytest.mark.parametrize('law', law_names())
def test_a_change_that_alters_nothing_leaves_the_torques_bit_for_bit(law):
    # e.g. io.state_decimation: the update crashed law anticipating once (its nested
    # parameters compared with !=); now the law says SAME and nothing moves.
    runs = []
    for change in (None, {'io.state_decimation': 7}):
        cfg, robot, loop = _start(law)
        if change is not None:
            new = loop.config.with_params(change)
            assert loop.controller.change(loop.controller.params,
                                          law_params(new)) is ChangeKind.SAME
            loop.request_update(new)
        runs.append(_torques(run(loop, robot, 300)))
    np.testing.assert_array_equal(runs[1], runs[0])


@pytest.mark.parametrize('law', law_names())
def test_every_law_declares_every_field_of_its_parameters(law):
    # RAMPED + DISCRETE + FIXED must name each field once (no silent reflection)
    params = law_params(Config().with_params({**BASE, 'law': law}))
    for p in (params, getattr(params, 'tracker', None)):
        if p is not None and hasattr(type(p), '_check_declared'):
            type(p)._check_declared()


def test_an_update_the_law_refuses_keeps_the_running_parameters(monkeypatch):
    # Defense in depth: the table validates the law's parameters first, but should a law
    # still refuse them when they are set, the loop keeps stepping on the old ones.
    cfg, robot, loop = _start('proposed')
    old = loop.controller.params

    def refuse(params):
        raise ConfigError('gains.k2: refused')

    monkeypatch.setattr(loop.controller, 'set_params', refuse)
    new = loop.config.with_params({'options.observer': False})      # a SWITCH: set at once
    loop.request_update(new)
    actions = run(loop, robot, 50)
    assert all(a.kind is ActionKind.STEP for a in actions)
    assert loop.config is not new and loop.controller.params is old
    assert loop.state.counters.update_errors == 1
    assert 'refused by the law: gains.k2: refused' in loop.state.last_error


def test_planner_timing_that_does_not_fit_the_period_is_refused_by_the_table():
    # the loop once raised from its tick on this (the law's own check, not the table's)
    cfg = Config().with_params({**BASE, 'law': 'anticipating'})
    with pytest.raises(ConfigError, match='anticipation.replan_period: expected more than'):
        cfg.with_params({'anticipation.install_delay': 0.2})
    with pytest.raises(ConfigError, match='anticipation.horizon: expected at least two'):
        cfg.with_params({'anticipation.horizon': 0.015})
