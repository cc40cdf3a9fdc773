"""``loop.planner_cpu``: the planner process of law ``anticipating`` on the CPU asked."""

import os
from pathlib import Path
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip('rclpy')

from tdectl_ros.resources import config_path  # noqa: E402

pytestmark = pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity')


def _children(pid):
    """Return the pids of the processes whose parent is ``pid`` (from /proc/*/stat)."""
    out = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
        except OSError:           # gone meanwhile
            continue
        # pid (comm) state ppid ...: comm may hold spaces, so split after its ')'
        if int(stat.rsplit(')', 1)[1].split()[1]) == pid:
            out.append(int(entry.name))
    return out


def _planner_pid(pid):
    for child in _children(pid):
        try:
            cmdline = Path(f'/proc/{child}/cmdline').read_bytes()
        except OSError:
            continue
        if b'tdectl_ros.core.planning.process' in cmdline:
            return child
    return None


def test_the_planner_process_runs_on_the_cpu_asked(wait_bounds):
    cpu = max(os.sched_getaffinity(0))
    cmd = [sys.executable, '-m', 'tdectl_ros.ros.controller_node', '--ros-args',
           '--params-file', str(config_path('anticipating.yaml')),
           '-p', f'loop.planner_cpu:={cpu}']
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ))
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    said = []
    try:
        deadline = time.monotonic() + wait_bounds.first
        while time.monotonic() < deadline and not any('planner process on' in x for x in said):
            try:
                said.append(lines.get(timeout=0.5))
            except queue.Empty:
                assert proc.poll() is None, ''.join(said)
        line = next((x for x in said if 'planner process on' in x), None)
        assert line is not None, ''.join(said)
        assert f'planner process on CPU {cpu} (loop.planner_cpu)' in line, line
        child = _planner_pid(proc.pid)
        assert child is not None, _children(proc.pid)
        assert os.sched_getaffinity(child) == {cpu}
        assert os.sched_getaffinity(proc.pid) == os.sched_getaffinity(0)   # the node: untouched
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
