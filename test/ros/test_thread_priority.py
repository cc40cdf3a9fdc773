"""``loop.thread_priority``: the control thread under SCHED_FIFO while active, or a refusal."""

import os
import queue
import signal
import subprocess
import sys
import threading
import time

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


def test_the_controller_runs_its_control_thread_at_the_priority_asked(wait_bounds):
    cmd = [sys.executable, '-m', 'tdectl_ros.ros.controller_node', '--ros-args',
           '--params-file', str(config_path('recommended.yaml')),
           '-p', 'loop.thread_priority:=10']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    said = []
    try:
        deadline = time.monotonic() + wait_bounds.first
        while time.monotonic() < deadline and not any('control thread' in x for x in said):
            try:
                said.append(lines.get(timeout=0.5))
            except queue.Empty:
                assert proc.poll() is None, ''.join(said)
        line = next((x for x in said if 'control thread' in x), None)
        assert line is not None, ''.join(said)
        # the node's main thread (pid == its thread id) runs the executor: the control thread
        if 'control thread: SCHED_FIFO priority 10 while active' in line:
            assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
            assert os.sched_getparam(proc.pid).sched_priority == 10
        else:
            assert 'control thread at normal priority' in line and 'refused' in line, line
            assert os.sched_getscheduler(proc.pid) == os.SCHED_OTHER
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
