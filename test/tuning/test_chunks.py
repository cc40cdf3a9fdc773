"""Batch chunks: members are independent of their batch, planning, gathering, evaluation."""

import numpy as np
import pytest

from tdectl_ros.core import compute_metrics, simulate, simulate_batch
from tdectl_ros.core.backend import numba_module
from tdectl_ros.tuning.chunks import (Chunk, ChunkResult, evaluate_chunk, gather_metrics,
                                      ideal_chattering, plan_chunks)

BACKENDS = ['python'] + (['numba'] if numba_module() is not None else [])


def members(cfg):
    """Six members that differ in everything a batch lets differ."""
    over = [
        {},
        {'gains.k1': [3.0, 1.5], 'gains.mbar': [0.2, 0.03]},
        {'plant.masses': [2.3, 0.7], 'plant.lengths': [0.35, 0.33]},
        {'reference.omega': [3.5, 2.9], 'reference.sin_amplitude': [0.3, 0.5]},
        {'disturbance.scale': 1.4, 'simulation.q0': [0.2, -0.1]},
        {'gains.j': [120.0, 80.0], 'gains.k2': [35.0, 12.0], 'disturbance.scale': 0.3},
    ]
    return [cfg.with_params(o) for o in over]


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_member_does_not_depend_on_the_rest_of_its_batch(recommended, backend):
    # The property the chunking relies on (bit for bit): each member of a batch
    # computes exactly what it computes alone, in any company and position.
    configs = members(recommended)
    T = 1.0 if backend == 'numba' else 0.2
    full = simulate_batch(configs, duration=T, backend=backend)
    groupings = ([[i] for i in range(6)], [[0, 1, 2], [3, 4, 5]], [[5, 3], [1], [4, 0, 2]])
    for grouping in groupings:
        for group in grouping:
            part = simulate_batch([configs[i] for i in group], duration=T, backend=backend)
            for name in ('q', 'qd', 'tau_cmd', 'u', 'saturated'):
                assert np.array_equal(getattr(part, name), getattr(full, name)[:, group]), \
                    (name, grouping, group)


def test_plan_groups_by_limits_in_order_and_cuts_chunks(recommended):
    low = {'limits.effort_min': [-14.0, -14.0], 'limits.effort_max': [13.0, 13.0]}
    over = [{}, low, {'gains.k1': [1.0, 1.0]}, dict(low), {}, {}, low]
    chunks, where = plan_chunks(recommended, over, chunk_size=2, duration=0.5, settle=0.1)
    assert where == [[0, 2], [4, 5], [1, 3], [6]]
    assert [c.index for c in chunks] == [0, 1, 2, 3]
    assert all(c.duration == 0.5 and c.settle == 0.1 for c in chunks)
    for c in chunks:            # each chunk is a valid batch: one set of limits
        assert len({tuple(m.get('limits.effort_max', (15.0, 15.0))) for m in c.members}) == 1
    with pytest.raises(ValueError, match='chunk_size: expected >= 1'):
        plan_chunks(recommended, over, chunk_size=0, duration=0.5, settle=0.1)


def test_gather_puts_members_back_and_refuses_lost_or_repeated_ones():
    def result(index, values):
        return ChunkResult(index, {'rmse': np.array(values, dtype=float)}, 0.0, 0.0, 0)
    where = [[2, 0], [1]]
    got = gather_metrics([result(0, [[2.0], [0.0]]), result(1, [[1.0]])], where, 3)
    assert got['rmse'][:, 0].tolist() == [0.0, 1.0, 2.0]
    with pytest.raises(ValueError, match='1 missing and 0 repeated'):
        gather_metrics([result(0, [[2.0], [0.0]])], where[:1], 3)
    with pytest.raises(ValueError, match='0 missing and 1 repeated'):
        gather_metrics([result(0, [[2.0], [0.0]]), result(1, [[1.0]]), result(2, [[1.0]])],
                       where + [[1]], 3)


def test_evaluate_chunk_is_the_metrics_of_each_member_alone(recommended):
    over = ({}, {'plant.masses': [2.3, 0.7], 'gains.k1': [3.0, 3.0]})
    chunk = Chunk(4, recommended, over, duration=1.5, settle=0.5, ideal_chattering=True)
    res = evaluate_chunk(chunk)
    assert res.index == 4 and res.members == 2
    for b, o in enumerate(over):
        cfg = recommended.with_params(o)
        alone = simulate(cfg, duration=1.5)
        m = compute_metrics(alone.t, alone.q, alone.yd, alone.u, alone.tau_cmd,
                            limits=cfg.torque_limits, settle_time=0.5)
        for name in ('rmse', 'rmse_settled', 'max_abs_error', 'saturation_time', 'chattering'):
            np.testing.assert_allclose(res.metrics[name][b], getattr(m, name), rtol=1e-12,
                                       err_msg=name)
        # the whole window of the bound is the plain RMSE; from_2s is empty at 1.5 s
        np.testing.assert_allclose(res.metrics['rmse_whole'][b], m.rmse, rtol=1e-12)
        assert np.all(np.isnan(res.metrics['rmse_from_2s'][b]))
        np.testing.assert_allclose(res.metrics['chattering_ideal'][b],
                                   ideal_chattering(cfg, alone.t), rtol=1e-12)
