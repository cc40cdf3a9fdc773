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
    assert '| `gains.mbar` | ctrl, sim | `[0.25, 0.035]` | kg m^2 | > 0.0 |' in text
    assert '| `limits.effort_max` | ctrl, sim | `[15.0, 15.0]` | N m |  | yes |' in text
    assert '| `guard.timeout` | guard | `0.01` | s |' in text


def test_check_gains_takes_the_config_as_a_positional_argument(capsys):
    assert main(['check-gains', str(config_path('paper_case1')), '--points', '9']) == 1
    assert 'Mbar = diag(0.35, 0.05)' in capsys.readouterr().out
    assert main(['check-gains', 'paper_case1', '--config', 'recommended']) == 2
