"""The files of a bound result: CSV, summary (round trip) and figure."""

import csv

import numpy as np
import pytest

from tdectl_ros.bound import compute_bound, load_bound, SolverOptions

pytest.importorskip('casadi')

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture
def result(double_integrator, small_config):
    # 1 s: the 2 s and 4 s windows are empty (NaN -> null -> NaN in the round trip).
    cfg = small_config(**{'reference.type': 'sinusoid', 'reference.offset': [0.1, 0.0],
                          'reference.omega': [5.0, 3.0], 'limits.effort_min': [-2.0, -1.0],
                          'limits.effort_max': [2.0, 1.0]})
    return compute_bound(cfg, grid=0.05, config_path='in-memory', **double_integrator((1.0, 1.0)))


def test_summary_round_trips(result, tmp_path):
    path = result.write_summary(tmp_path / 'bound_summary.yaml')
    back = load_bound(path)
    assert back.joints == ('a', 'b') and back.grid == pytest.approx(0.05)
    assert back.duration == pytest.approx(1.0) and back.control_period == 0.01
    assert back.converged and back.status == 'Solve_Succeeded'
    assert back.config == 'in-memory' and back.path == str(path)
    for name in ('whole', 'from_2s', 'from_4s'):
        np.testing.assert_array_equal(back.rmse[name], result.rmse[name])   # NaN == NaN here
        assert back.samples[name] == result.samples[name]
    assert np.isnan(back.rmse['from_2s']).all() and back.samples['whole'] == 100
    assert load_bound(tmp_path).rmse['whole'].tolist() == back.rmse['whole'].tolist()


def test_csv_has_the_simulate_columns_and_exact_values(result, tmp_path):
    path = result.write_csv(tmp_path / 'bound.csv')
    with open(path) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ['t', 'q_1', 'qd_1', 'yd_1', 'tau_cmd_1', 'u_1',
                       'q_2', 'qd_2', 'yd_2', 'tau_cmd_2', 'u_2']
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (100, 11)
    np.testing.assert_array_equal(data[:, 1], result.q[:, 0])
    np.testing.assert_array_equal(data[:, 10], result.u[:, 1])
    np.testing.assert_array_equal(data[:, 4], data[:, 5])


def test_figure_and_write_all(result, tmp_path):
    files = result.write(tmp_path / 'out')
    assert sorted(files) == ['csv', 'figure', 'summary']
    assert files['figure'].read_bytes()[:8] == PNG_SIGNATURE
    text = result.report()
    assert '0 <= t < T' in text and 'n/a' in text and 'Solve_Succeeded (converged)' in text


def test_not_converged_is_marked(double_integrator, small_config, tmp_path):
    cfg = small_config(**{'reference.type': 'constant', 'reference.offset': [0.3, 0.2]})
    r = compute_bound(cfg, grid=0.1, options=SolverOptions(max_iter=1),
                      **double_integrator((1.0, 1.0)))
    assert not r.converged and r.status.return_status == 'Maximum_Iterations_Exceeded'
    back = load_bound(r.write_summary(tmp_path / 's.yaml'))
    assert not back.converged and back.status == 'Maximum_Iterations_Exceeded'
    assert 'NOT CONVERGED' in r.report()
