"""
Where a controller process gets its compiled kernels: never while its loop runs.

With the kernels in the cache, the controller loads them at ``configure`` and
steps on numba from its first command; without them (a fresh install: here a
copy of the cache without its records, so that no compile is needed), it closes
the loop on the CPython kernels at once, a separate process fills the cache, and
the kernels are loaded at the next activation, not during the active one (a load
holds a 1 kHz loop up to ~70 ms: core.backend.BackgroundCompile).
"""

import os
import shutil
import subprocess
import sys
import tempfile
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100
from lifecycle_msgs.msg import Transition  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from tdectl_ros import wire  # noqa: E402
from tdectl_ros.core import backend  # noqa: E402
from test_closed_loop import _kill, _output  # noqa: E402
from test_lifecycle_refusals import _ros, Caller, PD  # noqa: E402

pytestmark = pytest.mark.skipif(backend.numba_module() is None, reason='needs numba')


def _backend_of(diag):
    """Return the ``backend`` the controller's last diagnostics reported, or None."""
    for msg in reversed(diag):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'backend' in values:
                return values['backend']
    return None


def _controller(tmp_path, cache):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [sys.executable, '-m', 'tdectl_ros.ros.controller_node', '--ros-args',
         *[a for k, v in PD.items() for a in ('-p', f'{k}:={_ros(v)}')]],
        stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path, env=env)
    proc.log = log
    return proc


@pytest.fixture
def operator(ctx, spin_until):
    executor = SingleThreadedExecutor(context=ctx)
    op = Caller(ctx, executor, spin_until)
    diag = []
    op.node.create_subscription(DiagnosticArray, wire.DIAGNOSTICS_TOPIC, diag.append, 50)
    op.diag = diag
    yield op
    executor.shutdown()
    op.node.destroy_node()


def _closes_the_loop(op, seconds=60.0):
    """Publish joint states until the PD command of them comes back (after safe zeros)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        command = op.command_after_a_state()
        if command is not None and command == pytest.approx([-1.0, -4.0]):
            return True
    return False


def _cache_copy(tmp_path, ready):
    """Return a copy of this process's kernel cache, with or without its records."""
    src = backend.cache_dir()
    assert backend.is_cached([], ('step',)), 'the session fixture fills the cache first'
    dest = tmp_path / 'cache'
    shutil.copytree(src, dest / src.name)
    if not ready:
        shutil.rmtree(dest / src.name / 'ready')
    return dest


def test_a_warm_cache_is_loaded_at_configure(tmp_path, operator, spin_until, wait_bounds):
    proc = _controller(tmp_path, _cache_copy(tmp_path, ready=True))
    try:
        assert _closes_the_loop(operator), _output(proc)
        # every report says numba, the first ones (configure, activate) included
        assert spin_until(operator.executor, lambda: _backend_of(operator.diag) is not None,
                          timeout=wait_bounds.wait)
        reported = {_backend_of([m]) for m in operator.diag} - {None}
        assert reported == {'numba'}, (reported, _output(proc))
    finally:
        _kill(proc)
    text = _output(proc)
    assert 'kernels: numba (loaded from the cache in' in text, text
    assert 'separate process' not in text, text


def test_a_cold_cache_is_filled_by_a_child_and_loaded_at_the_next_activation(
        tmp_path, operator, spin_until, wait_bounds):
    cache = _cache_copy(tmp_path, ready=False)
    proc = _controller(tmp_path, cache)
    try:
        assert _closes_the_loop(operator), _output(proc)
        assert 'kernels: python (CPython); the compiled ones are not in the cache' in _output(proc)
        # the child fills the cache (from numba's own files here: no compile)
        assert spin_until(operator.executor, lambda: 'by a separate process' in _output(proc),
                          timeout=wait_bounds.first), _output(proc)
        ready = cache / backend.cache_dir().name / 'ready'
        assert any(p.name.startswith('law-') for p in ready.iterdir())
        # while active it stays on the CPython kernels: no load in the loop
        n = len(operator.diag)
        assert spin_until(operator.executor, lambda: len(operator.diag) > n,
                          timeout=wait_bounds.wait)
        assert _backend_of(operator.diag) == 'python'
        assert _closes_the_loop(operator)
        assert 'numba kernels loaded' not in _output(proc)
        # the next activation loads them; the numbers are the same
        assert operator.transition(Transition.TRANSITION_DEACTIVATE) is True
        assert operator.transition(Transition.TRANSITION_ACTIVATE) is True
        assert 'numba kernels loaded from the cache in' in _output(proc), _output(proc)
        assert _closes_the_loop(operator)
        n = len(operator.diag)
        deadline = time.monotonic() + wait_bounds.wait
        while time.monotonic() < deadline and _backend_of(operator.diag[n:]) != 'numba':
            operator.command_after_a_state()
        assert _backend_of(operator.diag[n:]) == 'numba', _output(proc)
    finally:
        _kill(proc)
    assert 'Traceback' not in _output(proc)


def test_the_records_name_what_was_warmed(tmp_path, monkeypatch):
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))
    from tdectl_ros.core.laws import get_law
    pd, tdc = get_law('pd').kernel.step, get_law('tdc').kernel.step
    assert not backend.is_cached([pd], ('step',))
    backend.mark_cached([pd], ('step', 'plant'))
    assert backend.is_cached([pd], ('step',)) and backend.is_cached([], ('plant',))
    assert backend.is_cached([pd], ('plant',))
    assert not backend.is_cached([tdc], ('step',))           # another law
    assert not backend.is_cached([pd], ('batch',))           # another group
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'elsewhere'))
    assert not backend.is_cached([pd], ('step',))
