"""``loop.thread_priority``: the control thread under SCHED_FIFO while active, or a refusal."""

import os
import threading

import pytest

pytest.importorskip('rclpy')

from tdectl_ros.resources import config_path  # noqa: E402
from tdectl_ros.ros.spin import set_thread_priority  # noqa: E402

pytestmark = pytest.mark.skipif(not hasattr(os, 'SCHED_FIFO'), reason='Linux scheduling')


def _in_a_thread(fn):
    out = []
    thread = threading.Thread(target=lambda: out.append(fn()))
    thread.start()
    thread.join(10.0)
    return out[0]


def test_set_thread_priority_changes_the_calling_thread_only():
    def run():
        done, what = set_thread_priority(5)
        inside = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
        back = set_thread_priority(0)
        return done, what, inside, back, os.sched_getscheduler(0)

    done, what, inside, back, after = _in_a_thread(run)
    if done:
        assert what == 'SCHED_FIFO priority 5' and inside == (os.SCHED_FIFO, 5)
    else:               # not permitted here: said, and nothing changed
        assert 'refused' in what and 'CAP_SYS_NICE' in what and inside[0] == os.SCHED_OTHER
    assert back == (True, 'SCHED_OTHER') and after == os.SCHED_OTHER
    assert os.sched_getscheduler(0) == os.SCHED_OTHER          # this thread: untouched


def test_the_controller_runs_its_control_thread_at_the_priority_asked(controller_until):
    with controller_until(config_path('recommended.yaml'), ['loop.thread_priority:=10'],
                          'control thread') as (proc, line):
        # the node's main thread (pid == its thread id) runs the executor: the control thread
        if 'control thread: SCHED_FIFO priority 10 while active' in line:
            assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
            assert os.sched_getparam(proc.pid).sched_priority == 10
        else:
            assert 'control thread at normal priority' in line and 'refused' in line, line
            assert os.sched_getscheduler(proc.pid) == os.SCHED_OTHER
