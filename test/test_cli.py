"""The ``tdectl`` command line (offline subcommands, no ROS)."""

import csv

import numpy as np
import pytest

from tdectl_ros.cli import main
from tdectl_ros.core import load_config, simulate
from tdectl_ros.resources import config_path


def test_simulate_prints_the_metrics_and_writes_the_csv(tmp_path, capsys):
    out_csv = tmp_path / 'run.csv'
    rc = main(['simulate', '--duration', '0.5', '--quiet', '--csv', str(out_csv)])
    assert rc == 0
    text = capsys.readouterr().out
    assert 'proposed, L = 1 ms, T = 0.5 s, 500 steps' in text
    assert 'saturation_time [s]' in text and 'joint2' in text
    with open(out_csv) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ['t', 'q_1', 'qd_1', 'yd_1', 'tau_cmd_1', 'u_1',
                       'q_2', 'qd_2', 'yd_2', 'tau_cmd_2', 'u_2']
    assert len(rows) == 501
    ref = simulate(load_config(config_path('recommended')), duration=0.5)
    data = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(data[:, 1], ref.q[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(data[:, 10], ref.u[:, 1], rtol=0, atol=1e-12)


def test_simulate_overrides_controller_and_period(capsys):
    rc = main(['simulate', '--controller', 'tdc', '--period', '0.002', '--duration', '0.2',
               '--quiet', '--set', 'gains.kp=[50.0, 50.0]'])
    assert rc == 0
    assert 'tdc, L = 2 ms, T = 0.2 s, 100 steps' in capsys.readouterr().out


@pytest.mark.parametrize('config, rc', [('paper_case1', 1), ('recommended', 0)])
def test_check_gains_exit_code(config, rc, capsys):
    assert main(['check-gains', '--config', config, '--points', '25']) == rc
    text = capsys.readouterr().out
    assert ('VIOLATED' in text) == (rc == 1)
    assert 'max spectral radius' in text


@pytest.mark.parametrize('argv, message', [
    (['simulate', '--set', 'gains.k2=[1.0]', '--quiet'], 'gains.k2: expected 2 values'),
    (['simulate', '--set', 'gains.k2', '--quiet'], 'expected NAME=VALUE'),
    (['simulate', '--config', 'no_such_config', '--quiet'], 'no_such_config'),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


def test_params_table_lists_every_parameter(capsys):
    assert main(['params']) == 0
    text = capsys.readouterr().out
    assert '| `gains.mbar` | ctrl, sim | `[0.25, 0.035]` | kg m^2 | > 0.0, <= 1000.0 |' in text
    assert '| `limits.effort_max` | ctrl, sim | `[15.0, 15.0]` | N m |  | yes |' in text
    assert '| `guard.timeout` | guard | `0.01` | s |' in text


def test_check_gains_takes_the_config_as_a_positional_argument(capsys):
    assert main(['check-gains', str(config_path('paper_case1')), '--points', '9']) == 1
    assert 'Mbar = diag(0.35, 0.05)' in capsys.readouterr().out
    assert main(['check-gains', 'paper_case1', '--config', 'recommended']) == 2


def _alias_bomb_file(path):
    lines = ['/**:', '  ros__parameters:', '    a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol]']
    for i in range(1, 9):
        lines.append(f'    a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 9) + ']')
    path.write_text('\n'.join(lines) + '\n')
    return str(path)


def _file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


# Each: the arguments (a callable of tmp_path for those that need files) and a part of
# the one-line message.  Issue 20, rows 17, 19 and 20.
BAD_INPUT = [
    (['simulate', '--duration', '1e6', '--quiet'], 'needs about 328 GB of memory'),
    (['simulate', '--duration', 'inf', '--quiet'], "expected a finite number > 0, got 'inf'"),
    (['simulate', '--duration', '1e12', '--quiet'], 'of memory'),
    (['simulate', '--duration', 'nan', '--quiet'], "expected a finite number > 0, got 'nan'"),
    (['simulate', '--period', '0', '--quiet'], 'argument --period: expected a finite number > 0'),
    (['simulate', '--duration', '0.05', '--quiet', '--csv', '/dev/full'],
     '--csv /dev/full: No space left on device'),
    (['simulate', '--quiet', '--csv', '/dev/null/x.csv'], 'the folder /dev/null does not exist'),
    (['check-gains', '--points', '100000'], '--points 100000: a grid of 1e+10 points'),
    (['check-gains', '--points', '1'], 'argument --points: expected an integer >= 2'),
    (['check-gains', '--range', '1', '-1'], '--range: expected LO < HI, got 1 -1'),
    (['analyze', 'nobag', '--settle-time', '-5'], 'argument --settle-time: expected a finite'),
    (['study', '--config', 'recommended', '--draws', '1', '--duration', '1e9', '--quiet',
      '--no-figure'], 'needs about'),
    (['study', '--config', 'recommended', '--draws', '1', '--duration', '0.1', '--quiet',
      '--output', '/dev/null/x'], '--output /dev/null/x: /dev/null is not a folder'),
    (['study', '--config', 'recommended', '--draws', '0'], 'argument --draws: expected an '
                                                           'integer >= 1'),
    (['demo', '--duration', '-1'], 'argument --duration: expected a finite number > 0'),
    (['demo', '--duration', 'nan'], 'argument --duration: expected a finite number > 0'),
    (['simulate', '--config', '/abs/missing.yaml'], '/abs/missing.yaml: no such parameter file'),
    (lambda p: ['simulate', '--config', _file(p, 'deep.yaml', 'a: ' + '[' * 20000 + ']' * 20000)],
     'not valid YAML'),
    (lambda p: ['simulate', '--config', _file(p, 'bad.yaml', '/**:\n  ros__parameters:\n'
                                              '    a: [1.0\n')], 'not valid YAML at line 4'),
    (lambda p: ['simulate', '--config', str(p / 'missing.yaml')], 'no such parameter file'),
    (lambda p: ['simulate', '--config', _alias_bomb_file(p / 'bomb.yaml')],
     'aliases (*a0) are not supported'),
    (['tune', '--config', 'recommended', '--budget', '0'], 'argument --budget: expected an '
                                                           'integer >= 1'),
]


@pytest.mark.parametrize('argv, message', BAD_INPUT)
def test_bad_input_is_one_line_exit_2_in_bounded_time(tmp_path, argv, message, capsys):
    import time
    argv = argv(tmp_path) if callable(argv) else argv
    start = time.perf_counter()
    assert main(argv) == 2
    seconds = time.perf_counter() - start
    err = capsys.readouterr().err
    assert message in err, err
    assert 'Traceback' not in err and err.count('\n') == 1, err
    assert seconds < 10.0, seconds


def test_bound_refuses_a_duration_that_cannot_fit(capsys):
    pytest.importorskip('casadi')
    assert main(['bound', '--config', 'recommended', '--duration', '1e6']) == 2
    err = capsys.readouterr().err
    assert 'the bound over 1e+06 s (1e+09 samples' in err and 'of memory' in err
    assert err.count('\n') == 1


def test_numbers_follow_one_rule_for_files_set_and_arguments(capsys):
    # 1.0e300 is a number (YAML 1.1 would make it a string): refused by the gain's range
    assert main(['simulate', '--quiet', '--set', 'gains.k2=[1.0e300, 20.0]']) == 2
    assert ('gains.k2: expected values > 0.0 and <= 100000.0, got [1e+300, 20.0]'
            in capsys.readouterr().err)
    assert main(['simulate', '--quiet', '--duration', '1e-1', '--period', '2e-3']) == 0
    assert 'L = 2 ms, T = 0.1 s, 50 steps' in capsys.readouterr().out
