"""``loop.planner_cpu``: the planner process of law ``anticipating`` on the CPU asked."""

import os
from pathlib import Path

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


def test_the_planner_process_runs_on_the_cpu_asked(controller_until):
    cpu = max(os.sched_getaffinity(0))
    with controller_until(config_path('anticipating.yaml'), [f'loop.planner_cpu:={cpu}'],
                          'planner process on') as (proc, line):
        assert f'planner process on CPU {cpu} (loop.planner_cpu)' in line, line
        child = _planner_pid(proc.pid)
        assert child is not None, _children(proc.pid)
        assert os.sched_getaffinity(child) == {cpu}
        assert os.sched_getaffinity(proc.pid) == os.sched_getaffinity(0)   # the node: untouched
