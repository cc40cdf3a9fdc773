"""Configuration: files, validation messages, the parameter table."""

from pathlib import Path

import pytest

from tdectl_ros.core import Config, ConfigError, load_config, load_params_file, param_table

CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize('name', ['paper_case1', 'paper_case2', 'recommended'])
def test_shipped_configs_load(name):
    cfg = load_config(CONFIG_DIR / f'{name}.yaml')
    assert cfg.joints == ('joint1', 'joint2')
    assert cfg.torque_limits.upper == (15.0, 15.0)
    assert cfg.torque_limits.lower == (-16.0, -16.0)


def test_paper_cases_hold_the_printed_gains(case1):
    case2 = load_config(CONFIG_DIR / 'paper_case2.yaml')
    assert case1.gains.k2 == (20.0, 20.0) and case2.gains.k2 == (10.0, 10.0)
    for cfg in (case1, case2):
        assert cfg.gains.mbar == (0.35, 0.05) and cfg.gains.j == (440.0, 440.0)
        assert cfg.gains.p2 == (260.0, 260.0) and cfg.gains.mu == 0.8
        assert cfg.options.compensation == 'paper'
        assert cfg.plant.gravity == 'corrected'
        assert cfg.disturbance.type == 'paper_simulation'


def test_round_trip_through_params():
    cfg = Config()
    again = Config.from_params(cfg.to_params())
    assert again == cfg
    assert set(cfg.to_params()) == {s.name for s in param_table()}


def test_read_only_flags():
    ro = {s.name for s in param_table() if s.read_only}
    runtime = {s.name for s in param_table() if not s.read_only}
    # the law's identity, the limits, every safety, loop, input and output setting,
    # and the topics are fixed at start
    for name in ('joints', 'control_period', 'law', 'limits.effort_min', 'limits.effort_max',
                 'io.joint_states_topic', 'io.command_topic'):
        assert name in ro
    for prefix in ('safety.', 'loop.', 'input.', 'output.', 'diagnostics.'):
        assert all(n in ro for n in (s.name for s in param_table()) if n.startswith(prefix))
    # gains and options are what a user tunes while the loop runs
    assert {'gains.k1', 'gains.mbar', 'options.compensation', 'io.state_decimation'} <= runtime


def test_recommended_yaml_holds_the_table_defaults():
    flat = load_params_file(CONFIG_DIR / 'recommended.yaml')
    table = {s.name: s for s in param_table()}
    for name, value in flat.items():
        spec = table[name]
        assert spec.coerce(value) == spec.default, name
    assert load_config(CONFIG_DIR / 'recommended.yaml') == Config()


def test_node_parameters_are_validated_and_ros_keys_pass():
    cfg = Config.from_params({'io.command_topic': '/x', 'use_sim_time': True,
                              'qos_overrides./clock.subscription.depth': 5,
                              'safety.joint_state_timeout': 0.1})
    assert cfg.io.command_topic == '/x' and cfg.safety.joint_state_timeout == 0.1
    with pytest.raises(ConfigError, match=r'safety.joint_state_timeout: expected values '
                                          r'>= 0.0001 and <= 10.0, got 100.0'):
        Config.from_params({'safety.joint_state_timeout': 100.0})
    with pytest.raises(ConfigError, match=r'output.axes: expected a signed permutation'):
        Config.from_params({'output.axes': [1.0] * 9})
    with pytest.raises(ConfigError, match=r'loop.trigger: expected one of'):
        Config.from_params({'loop.trigger': 'sometimes'})


def test_every_node_declares_its_own_parameters():
    from tdectl_ros.core.config import node_params
    ctrl = {s.name for s in node_params('controller')}
    sim = {s.name for s in node_params('sim_robot')}
    rec = {s.name for s in node_params('recorder')}
    assert 'safety.joint_state_timeout' in ctrl and 'safety.joint_state_timeout' not in sim
    assert 'sim.command_timeout' in sim and 'sim.command_timeout' not in ctrl
    assert 'gains.k1' in ctrl and 'gains.k1' in sim and 'gains.k1' not in rec
    assert rec == {s.name for s in param_table() if s.name.startswith('recorder.')}


def test_rules_are_named_functions_that_return_the_reason():
    from tdectl_ros.core.config import RULES, two_link_has_two_joints
    assert all(callable(r) and r.__doc__ for r in RULES)
    assert two_link_has_two_joints(Config()) is None
    # a rule reads only what it checks, so a stand-in shows the reason it returns
    from types import SimpleNamespace
    from tdectl_ros.core.modes import PlantModel
    three = SimpleNamespace(n_joints=3, plant=SimpleNamespace(
        model=PlantModel.TWO_LINK, masses=(1.0, 1.0), lengths=(1.0, 1.0)))
    assert two_link_has_two_joints(three) == 'plant.model: two_link expects 2 joints, got 3'


@pytest.mark.parametrize('update, match', [
    ({'gains.k1': [1.0]}, r'gains.k1: expected 2 values \(one per joint'),
    ({'gains.k1': [1.0, -1.0]}, r'gains.k1: expected values > 0.0'),
    ({'gains.mu': 1.0}, r'gains.mu: expected values > 0.0 and < 1.0, got 1.0'),
    ({'gains.p1': [0.4, 2.0]}, r'gains.p1: expected values > 0.5'),
    ({'gains.kk1': [1.0, 1.0]}, r"gains.kk1: unknown parameter \(did you mean 'gains.k1'\?\)"),
    ({'law': 'mpc'}, r"law: expected one of \['proposed'"),
    ({'control_period': 0}, r'control_period: expected values >= 1e-05 and <= 0.1, got 0'),
    ({'control_period': '1ms'}, r'control_period: expected a number'),
    ({'control_period': 1.0}, r'control_period: expected values >= 1e-05 and <= 0.1'),
    ({'gains.beta': 'high'}, r'gains.beta: expected a number'),
    ({'options.observer': 1}, r'options.observer: expected true or false'),
    ({'gains.mbar': [0.25, float('nan')]}, r'gains.mbar: expected finite numbers'),
    ({'limits.effort_min': [20.0, -16.0]}, r'effort_min < effort_max for every joint'),
    ({'joints': ['a', 'a']}, r'joints: expected unique names'),
    ({'joints': ['a', 'b', 'c']}, r'limits.effort_min: expected 3 values'),
    ({'simulation.substeps': 1.5}, r'simulation.substeps: expected an integer'),
    ({'gains.k2': [1e300, 20.0]}, r'gains.k2: expected values > 0.0 and <= 100000.0'),
    ({'gains.k2': [5000.0, 20.0]}, r'gains.k2\[0\]: expected a value below 1/L = 1000 for '
                                   r'law proposed at L = 0.001 s, got 5000: .* bang-bang'),
    ({'gains.j': [50.0, 1000.0]}, r'gains.j\[1\]: expected a value below 1/L = 1000'),
    ({'law': 'tdc', 'gains.kp': [1e6, 1.0]}, r'gains.kp\[0\]: expected a value below '
                                             r'1/L\^2 = 1e\+06'),
])
def test_invalid_updates_name_the_field(update, match):
    with pytest.raises(ConfigError, match=match):
        Config().with_params(update)


def test_integer_literal_accepted_for_float_parameter():
    # YAML `k: 2` for a float parameter is accepted offline (ROS would refuse it;
    # our shipped files write 2.0).
    assert Config().with_params({'gains.beta': 1}).gains.beta == 1.0


@pytest.mark.parametrize('text, match', [
    ('a: [1, 2', 'not valid YAML'),
    ('tde_controller:\n  gains: 1\n', 'found no ros__parameters'),
    ('x:\n  ros__parameters: 3\n', 'ros__parameters must be a mapping'),
])
def test_bad_parameter_files(tmp_path, text, match):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_params_file(path)


def test_missing_file_and_merge_order(tmp_path):
    with pytest.raises(ConfigError, match='cannot read the parameter file'):
        load_params_file(tmp_path / 'nope.yaml')
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    gains:\n      k1: [1.0, 1.0]\n'
                    'tde_controller:\n  ros__parameters:\n    gains:\n      k1: [3.0, 3.0]\n')
    assert load_config(path).gains.k1 == (3.0, 3.0)
    with pytest.raises(ConfigError, match=f'{path}: gains.k2'):
        load_config(path, {'gains.k2': [0.0, 1.0]})
