"""``loop.control_cpu``: the control thread alone on the CPU asked, the other threads off it."""

import os
from pathlib import Path
import threading

import pytest

pytest.importorskip('rclpy')

from tdectl_ros.resources import config_path  # noqa: E402
from tdectl_ros.ros.spin import ThreadPlacement  # noqa: E402

pytestmark = pytest.mark.skipif(not hasattr(os, 'sched_setaffinity'), reason='Linux affinity')


def _cpus(pid, tid):
    """Return the CPUs thread ``tid`` of process ``pid`` may run on (its Cpus_allowed_list)."""
    text = Path(f'/proc/{pid}/task/{tid}/status').read_text()
    spec = next(x.split(':', 1)[1].strip() for x in text.splitlines()
                if x.startswith('Cpus_allowed_list:'))
    out = set()
    for part in spec.split(','):
        lo, _, hi = part.partition('-')
        out.update(range(int(lo), int(hi or lo) + 1))
    return out


def _threads(pid):
    return {int(t): _cpus(pid, t) for t in os.listdir(f'/proc/{pid}/task')}


def test_the_placement_pins_the_calling_thread_and_moves_the_others_and_restores_them():
    allowed = os.sched_getaffinity(0)
    cpu = max(allowed)
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    out = {}

    def run():
        placement = ThreadPlacement()
        out['pin'] = placement.pin(cpu)
        out['during'] = _threads(os.getpid()), threading.get_native_id()
        placement.restore()
        out['after'] = _threads(os.getpid())
        out['refused'] = ThreadPlacement().pin(max(allowed) + 64)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join(30.0)
    stop.set()
    done, what = out['pin']
    assert done, what
    during, me = out['during']
    assert during[me] == {cpu}
    if len(allowed) > 1:
        assert f'control thread on CPU {cpu}, ' in what and 'other threads on CPU' in what
        assert all(cpus == allowed - {cpu} for tid, cpus in during.items() if tid != me)
        assert during[other.native_id] == allowed - {cpu}
    assert all(cpus == allowed for cpus in out['after'].values())
    done, what = out['refused']
    assert not done and f'CPU {max(allowed) + 64} refused' in what
    assert os.sched_getaffinity(0) == allowed


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason='needs two CPUs')
def test_the_controller_runs_its_control_thread_alone_on_the_cpu_asked(controller_until):
    allowed = os.sched_getaffinity(0)
    cpu = min(allowed)
    with controller_until(config_path('recommended.yaml'), [f'loop.control_cpu:={cpu}'],
                          '(loop.control_cpu)') as (proc, line):
        assert f'control thread on CPU {cpu}, ' in line and 'while active' in line, line
        threads = _threads(proc.pid)
        # the node's main thread (its pid) runs the executor: the control thread
        assert threads.pop(proc.pid) == {cpu}
        assert threads and all(cpus == allowed - {cpu} for cpus in threads.values()), threads
