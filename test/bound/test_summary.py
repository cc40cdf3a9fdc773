"""The bound summary file: loading, refusing foreign files, ratios of a run to the bound."""

import math
from pathlib import Path

import numpy as np
import pytest

from tdectl_ros.bound.summary import (bound_ratio_table, BoundFileError, BoundSummary,
                                      load_bound, window_rmse)

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def _summary(duration=6.0, rmse=None, converged=True):
    rmse = rmse or {'whole': np.array([0.02, 0.01]), 'from_2s': np.array([0.01, 0.005]),
                    'from_4s': np.array([0.01, 0.004])}
    return BoundSummary(joints=('joint1', 'joint2'), control_period=0.001, grid=0.01,
                        duration=duration, rmse=rmse, samples={}, converged=converged,
                        status='Solve_Succeeded' if converged else 'Maximum_Iterations_Exceeded',
                        path='b.yaml')


def test_window_rmse_uses_the_core_windows():
    # t = 0, 0.5, ..., 5.5 s (12 samples); error 1 rad before t = 2, 2 rad from 2 to 4,
    # 3 rad from 4 on: whole sqrt((4 * 1 + 4 * 4 + 4 * 9) / 12) = sqrt(56 / 12).
    t = np.arange(12) * 0.5
    err = np.where(t < 2.0, 1.0, np.where(t < 4.0, 2.0, 3.0))
    q = np.stack([err, -err], axis=1)
    out = window_rmse(t, q, np.zeros_like(q))
    assert out['whole'][0] == pytest.approx([math.sqrt(56 / 12)] * 2)
    assert out['from_2s'][0] == pytest.approx([math.sqrt(52 / 8)] * 2)
    assert out['from_4s'][0] == pytest.approx([3.0, 3.0]) and out['from_4s'][1] == 4
    short = window_rmse(t[:3], q[:3], np.zeros_like(q[:3]))
    assert np.isnan(short['from_2s'][0]).all() and short['from_2s'][1] == 0


def test_ratio_table_divides_matching_windows():
    # A run with a constant error of (0.03, 0.002) rad over 6 s at L = 1 ms: 0.03 / 0.02 =
    # 1.50x on joint 1 over the whole run, 0.002 / 0.004 = 0.50x on joint 2 from 4 s.
    t = np.arange(6000) * 0.001
    q = np.tile([0.03, 0.002], (t.size, 1))
    text = bound_ratio_table(_summary(), t, q, np.zeros_like(q), ('joint1', 'joint2'))
    assert 'joint1 0.0300 / 0.0200 rad = 1.50x' in text
    assert 'joint2 0.0020 / 0.0040 rad = 0.50x' in text
    assert 't >= 2 s' in text and '4 <= t < T' in text and 'NOT' not in text


def test_ratio_table_says_when_windows_do_not_match():
    t = np.arange(4000) * 0.001
    q = np.zeros((t.size, 2))
    text = bound_ratio_table(_summary(converged=False), t, q, q, ('joint1', 'joint2'))
    assert 'n/a (run T = 4 s, bound T = 6 s)' in text
    assert 'solver NOT converged (Maximum_Iterations_Exceeded)' in text
    with pytest.raises(BoundFileError, match='the bound has 2 joints'):
        bound_ratio_table(_summary(), t, q[:, :1], q[:, :1], ('joint1',))
    renamed = bound_ratio_table(_summary(duration=4.0), t, q, q, ('a', 'b'))
    assert 'joint names differ' in renamed


@pytest.mark.parametrize('content, message', [
    (None, 'cannot read the bound summary'),
    ('a: [1, 2\n', 'not a YAML file'),
    ('- 1\n- 2\n', "got kind 'list'"),
    ('kind: tdectl_bound_summary\nversion: 7\n', 'expected summary version 1, got 7'),
    ('kind: tdectl_bound_summary\nversion: 1\njoints: [a]\n', 'lacks or mangles a field'),
])
def test_bad_files_give_a_clear_error(tmp_path, content, message):
    path = tmp_path / 'summary.yaml'
    if content is not None:
        path.write_text(content)
    with pytest.raises(BoundFileError, match=message):
        load_bound(path)


def test_a_parameter_file_is_not_a_bound():
    with pytest.raises(BoundFileError, match='expected a bound summary .kind: '
                                             'tdectl_bound_summary'):
        load_bound(CONFIG / 'paper_case1.yaml')
