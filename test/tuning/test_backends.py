"""Execution back ends: in process, and a Dask cluster that loses a worker mid-run."""

from dataclasses import replace
import logging
import os
import signal

import numpy as np
import pytest

from tdectl_ros.tuning.backends import InProcessRunner, open_runner
from tdectl_ros.tuning.chunks import plan_chunks


def chunk_list(cfg, count, members, duration):
    over = [{'gains.k1': [1.0 + 0.25 * i, 2.0], 'plant.masses': [2.0 + 0.01 * i, 0.85]}
            for i in range(count * members)]
    chunks, _ = plan_chunks(cfg, over, chunk_size=members, duration=duration, settle=0.5)
    return chunks


def test_in_process_runner_returns_results_in_chunk_order(recommended):
    chunks = chunk_list(recommended, 3, 2, 0.6)
    seen = []
    results = InProcessRunner().run(chunks, seen.append)
    assert [r.index for r in results] == [0, 1, 2] == [r.index for r in seen]
    assert all(r.pid == os.getpid() for r in results)


def test_options_are_checked(recommended):
    with pytest.raises(ValueError, match='give --workers or --scheduler, not both'):
        open_runner(workers=2, scheduler='tcp://127.0.0.1:1')
    with pytest.raises(ValueError, match='--workers: expected at least 1, got 0'):
        open_runner(workers=0)


def test_a_worker_killed_mid_run_loses_and_duplicates_nothing(recommended):
    distributed = pytest.importorskip('distributed')
    # A short chunk first, long ones after: when the first result arrives, the other
    # worker is ~1 s into a long chunk. That worker's process is killed (SIGKILL); its
    # nanny starts a new one and the scheduler runs the lost chunk again.
    chunks = chunk_list(recommended, 1, 1, 0.3) + [
        replace(c, index=c.index + 1) for c in chunk_list(recommended, 5, 6, 8.0)]
    expected = InProcessRunner().run(chunks)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host='127.0.0.1', scheduler_port=0,
                                       dashboard_address=None, silence_logs=logging.ERROR)
    try:
        with open_runner(scheduler=cluster.scheduler_address) as runner:
            assert runner.workers == 2
            pids = runner.worker_pids()
            taken = []
            killed = {}

            def on_result(result):
                taken.append(result.index)
                if killed:
                    return
                busy = {w: keys for w, keys in runner.client.processing().items() if keys}
                victim = sorted(busy)[0]
                killed.update(pid=pids[victim], keys=list(busy[victim]))
                os.kill(pids[victim], signal.SIGKILL)
            results = runner.run(chunks, on_result)
            after = runner.worker_pids()
    finally:
        cluster.close()
    assert killed, 'no worker was busy when the first result arrived'
    # every chunk's result taken exactly once, in any order, returned in chunk order
    assert sorted(taken) == list(range(len(chunks)))
    assert [r.index for r in results] == list(range(len(chunks)))
    # the chunks the killed worker was running were computed again elsewhere
    lost = [int(k.rsplit('-', 1)[1]) for k in killed['keys']]
    assert lost and all(results[i].pid != killed['pid'] for i in lost)
    assert killed['pid'] not in after.values()
    # and nothing differs from the in-process run
    for a, b in zip(expected, results):
        assert a.metrics.keys() == b.metrics.keys()
        for name in a.metrics:
            assert np.array_equal(a.metrics[name], b.metrics[name], equal_nan=True), name
