"""``tdectl bound`` and the ``--bound`` option of ``simulate`` and ``analyze``."""

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from tdectl_ros.bound import load_bound
from tdectl_ros.cli import main
from tdectl_ros.core import load_config, simulate
from tdectl_ros.resources import config_path

ROOT = Path(__file__).resolve().parents[2]


def test_importing_the_package_does_not_import_casadi():
    code = ('import sys; import tdectl_ros.core, tdectl_ros.bound, tdectl_ros.cli, '
            'tdectl_ros.bound.command; from tdectl_ros.cli import build_parser; build_parser(); '
            'print("casadi" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == 'False'


def test_missing_casadi_is_one_line_and_exit_2(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, 'casadi', None)      # `import casadi` raises ImportError
    rc = main(['bound', '--config', 'paper_case1', '--output', str(tmp_path / 'b')])
    captured = capsys.readouterr()
    assert rc == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and 'pip install "tdectl_ros[bound]"' in lines[0]
    assert captured.out == '' and not (tmp_path / 'b').exists()


@pytest.mark.parametrize('argv, message', [
    (['--config', 'paper_case1', '--grid', '0.00015'],
     'grid: expected a whole multiple of the control period L = 0.0001 s, got 0.00015 s'),
    (['--config', 'paper_case1', '--duration', '1.005'],
     'duration: expected a whole multiple of the grid 0.01 s, got 1.005 s'),
    (['--config', 'no_such_config'], 'no_such_config'),
    (['--config', 'paper_case1', '--set', 'gains.k2=[1.0]'], 'gains.k2: expected 2 values'),
])
def test_user_errors_exit_2(argv, message, capsys):
    pytest.importorskip('casadi')
    assert main(['bound'] + argv) == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


@pytest.fixture(scope='module')
def bound_dir(tmp_path_factory):
    """``tdectl bound`` on recommended.yaml, 0.5 s, grid = L = 1 ms."""
    pytest.importorskip('casadi')
    out = tmp_path_factory.mktemp('bound')
    rc = main(['bound', '--config', 'recommended', '--grid', '0.001', '--duration', '0.5',
               '--output', str(out)])
    assert rc == 0
    return out


def test_bound_writes_its_files(bound_dir):
    names = {p.name for p in bound_dir.iterdir()}
    assert names == {'bound.csv', 'bound_summary.yaml', 'bound.png'}
    summary = load_bound(bound_dir / 'bound_summary.yaml')
    assert summary.converged and summary.grid == pytest.approx(0.001)
    assert summary.samples['whole'] == 500 and summary.samples['from_2s'] == 0


def test_bound_prints_windows_and_status(capsys, tmp_path):
    pytest.importorskip('casadi')
    rc = main(['bound', '--config', 'recommended', '--duration', '0.2', '--output',
               str(tmp_path), '--no-figure'])
    text = capsys.readouterr().out
    assert rc == 0
    for label in ('0 <= t < T', 't >= 2 s', '4 <= t < T', 'solver: IPOPT Solve_Succeeded'):
        assert label in text
    assert not (tmp_path / 'bound.png').exists()


def test_not_converged_exits_1_and_still_writes(capsys, tmp_path):
    pytest.importorskip('casadi')
    rc = main(['bound', '--config', 'recommended', '--duration', '0.2', '--max-iter', '2',
               '--output', str(tmp_path), '--no-figure'])
    assert rc == 1
    assert 'NOT CONVERGED' in capsys.readouterr().out
    assert not load_bound(tmp_path / 'bound_summary.yaml').converged


def test_simulate_prints_ratios_to_the_bound(bound_dir, capsys):
    # The bound is on the grid L of the controller, same plant and integrator: the summed
    # mean squared error of the controller cannot be below the bound's.
    rc = main(['simulate', '--duration', '0.5', '--quiet', '--bound',
               str(bound_dir / 'bound_summary.yaml')])
    text = capsys.readouterr().out
    assert rc == 0
    assert 'RMSE as a multiple of the bound' in text and 'x' in text.split('0 <= t < T')[1]
    run = simulate(load_config(config_path('recommended')), duration=0.5)
    rmse = np.sqrt(np.mean(run.error ** 2, axis=0))
    bound = load_bound(bound_dir / 'bound_summary.yaml').rmse['whole']
    assert np.sum(rmse ** 2) >= np.sum(bound ** 2)
    for j, name in enumerate(('joint1', 'joint2')):
        assert f'{name} {rmse[j]:.4f} / {bound[j]:.4f} rad = {rmse[j] / bound[j]:.2f}x' in text


def test_simulate_refuses_a_foreign_bound_file(capsys):
    rc = main(['simulate', '--duration', '0.1', '--quiet', '--bound',
               str(ROOT / 'config' / 'recommended.yaml')])
    assert rc == 2
    assert 'expected a bound summary' in capsys.readouterr().err


def test_analyze_prints_ratios_to_the_bound(bound_dir, tmp_path, capsys):
    pytest.importorskip('rosbags')
    from tdectl_ros.analysis.synth import write_sim_bag
    run = simulate(load_config(config_path('recommended')), duration=0.5)
    bag = write_sim_bag(run, tmp_path / 'run', t0_ns=3 * 10**9)
    rc = main(['analyze', str(bag), '--no-plots', '--bound',
               str(bound_dir / 'bound_summary.yaml')])
    text = capsys.readouterr().out
    assert rc == 0
    rmse = np.sqrt(np.mean(run.error ** 2, axis=0))
    bound = load_bound(bound_dir).rmse['whole']
    assert f'joint1 {rmse[0]:.4f} / {bound[0]:.4f} rad = {rmse[0] / bound[0]:.2f}x' in text
    assert main(['analyze', str(bag), '--no-plots', '--bound', str(tmp_path)]) == 2
    assert 'cannot read the bound summary' in capsys.readouterr().err
