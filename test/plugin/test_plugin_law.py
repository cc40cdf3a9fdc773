"""
A law from another package: one file, registered through the ``tdectl_ros.laws`` entry point.

``gravity_pd.py`` (beside this file, outside the package) defines law ``gravity_pd``.
The fixture installs it the way pip would, as far as Python can tell: a distribution's
metadata (``*.dist-info`` with ``entry_points.txt``) on the path, for this process and
for the subprocesses of the tests.  Then the law runs through ``tdectl simulate``,
``simulate_batch``, the lock-step node pair and ``tdectl tune``, and no file of the
package names it.
"""

import os
from pathlib import Path
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tdectl_ros.core import Config, law_names, load_config, simulate, simulate_batch
from tdectl_ros.core import laws as registry
from tdectl_ros.core.backend import numba_module
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.model import TwoLinkArm
from tdectl_ros.resources import config_path

HERE = Path(__file__).resolve().parent
PACKAGE = Path(registry.__file__).resolve().parents[2]
RECOMMENDED = str(config_path('recommended.yaml'))
BACKENDS = ['python'] + (['numba'] if numba_module() is not None else [])
WAIT = 180.0         # s: a subprocess that imports (and may compile) before it answers


def _install(site: Path, name: str, entry: str) -> None:
    dist = site / f'{name}-1.0.dist-info'
    dist.mkdir(parents=True)
    (dist / 'METADATA').write_text(f'Metadata-Version: 2.1\nName: {name}\nVersion: 1.0\n')
    (dist / 'entry_points.txt').write_text(f'[tdectl_ros.laws]\n{entry}\n')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """Install ``gravity_pd`` (and a broken plugin) for this process and its children."""
    site = tmp_path / 'site'
    _install(site, 'gravity_pd_law', 'gravity_pd = gravity_pd')
    _install(site, 'broken_law', 'broken = no_such_module_here')
    for path in (HERE, site):
        monkeypatch.syspath_prepend(str(path))
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [str(HERE), str(site)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep)
                                  if p]))
    registry.refresh()
    yield site
    registry.refresh()


def _cfg(**extra):
    return load_config(RECOMMENDED, {'law': 'gravity_pd', 'gains.kp': [60.0, 20.0],
                                     'gains.kd': [6.0, 1.0], **extra})


def _run(args, timeout=WAIT):
    return subprocess.run([sys.executable, '-m', 'tdectl_ros.cli', *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


def test_the_package_does_not_name_the_law():
    hits = [str(p) for p in (PACKAGE / 'tdectl_ros').rglob('*.py')
            if 'gravity_pd' in p.read_text(encoding='utf-8')]
    assert hits == []


def test_the_entry_point_makes_the_law_selectable_and_a_broken_plugin_is_one_line(plugin):
    assert 'gravity_pd' in law_names()
    problems = registry.plugin_problems()
    assert len(problems) == 1 and "law plugin 'broken' (no_such_module_here)" in problems[0]
    assert 'ModuleNotFoundError' in problems[0] and '\n' not in problems[0]
    with pytest.raises(ConfigError, match="law: expected one of .*'gravity_pd'.*got 'brokn'; "
                                          "law plugin 'broken'"):
        Config().with_params({'law': 'brokn'})
    out = _run(['simulate', '--controller', 'brokn', '--duration', '0.1'])
    assert out.returncode == 2 and 'Traceback' not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


@pytest.mark.parametrize('backend', BACKENDS)
def test_the_first_step_is_the_hand_calculation_and_the_arm_tracks(plugin, backend):
    cfg = _cfg(**{'reference.type': 'constant', 'reference.offset': [0.4, 0.2],
                  'disturbance.type': 'none'})
    # First step at q0 = (0.55, 0.55), at rest: x2 = 0, e = q0 - yd = (0.15, 0.35);
    # tau = -Kp e + G(q0) = -(60 * 0.15, 20 * 0.35) + G = (-9, -7) + G(q0).
    g = TwoLinkArm().gravity(np.array([0.55, 0.55]))
    r = simulate(cfg, duration=1.5, backend=backend)
    np.testing.assert_allclose(r.tau_cmd[0], np.array([-9.0, -7.0]) + g, rtol=0, atol=1e-12)
    assert np.all(np.isnan(r.diagnostics['D_hat']))             # a signal it does not have
    assert np.max(np.abs(r.error[-200:])) < 0.05
    if backend == 'numba':
        np.testing.assert_array_equal(r.u, simulate(cfg, duration=1.5, backend='python').u)


@pytest.mark.parametrize('backend', BACKENDS)
def test_a_batch_equals_its_single_runs(plugin, backend):
    configs = [_cfg(**{'gains.kp': [kp, 20.0], 'simulation.q0': [q0, 0.5]})
               for kp, q0 in ((40.0, 0.55), (80.0, 0.3), (120.0, 0.6))]
    batch = simulate_batch(configs, duration=0.5, backend=backend)
    for b, cfg in enumerate(configs):
        single = simulate(cfg, duration=0.5, backend=backend)
        np.testing.assert_allclose(batch.q[:, b], single.q, rtol=0, atol=1e-12)


def test_tdectl_simulate_runs_it(plugin, tmp_path):
    out = _run(['simulate', '--config', RECOMMENDED, '--controller', 'gravity_pd',
                '--set', 'gains.kp=[60.0, 20.0]', '--set', 'gains.kd=[6.0, 1.0]',
                '--duration', '1.0', '--csv', str(tmp_path / 'run.csv')])
    assert out.returncode == 0, out.stderr
    data = np.genfromtxt(tmp_path / 'run.csv', delimiter=',', names=True)
    ref = simulate(_cfg(), duration=1.0)
    np.testing.assert_allclose(data['q_1'], ref.q[:, 0], rtol=0, atol=1e-9)


def test_tdectl_tune_tunes_it_and_writes_a_file_the_law_loads(plugin, tmp_path):
    target = tmp_path / 'tuned.yaml'
    out = _run(['tune', '--config', RECOMMENDED, '--law', 'gravity_pd', '--budget', '6',
                '--robust', '1', '--seed', '3', '--set', 'simulation.duration=1.5',
                '--output', str(target)])
    assert out.returncode == 0, out.stderr + out.stdout
    tuned = load_config(target)
    assert tuned.law == 'gravity_pd'
    assert tuned.gains.kp != Config().gains.kp or tuned.gains.kd != Config().gains.kd
    assert np.all(np.isfinite(simulate(tuned, duration=0.2).q))


def test_the_lockstep_node_pair_runs_it_as_tdectl_simulate_does(plugin):
    rclpy = pytest.importorskip('rclpy')
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    import tempfile
    import time

    duration = 0.5
    steps = int(round(duration / 1e-3))
    args = ['--ros-args', '--params-file', RECOMMENDED, '-p', 'law:=gravity_pd',
            '-p', 'gains.kp:=[60.0, 20.0]', '-p', 'gains.kd:=[6.0, 1.0]',
            '-p', 'loop.lockstep:=true']
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('plugin_probe', context=ctx)
    received = {}
    node.create_subscription(
        JointState, '/joint_states',
        lambda m: received.__setitem__(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                       np.array(m.position)),
        QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                   history=HistoryPolicy.KEEP_LAST))
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    logs = [tempfile.TemporaryFile(), tempfile.TemporaryFile()]
    sim = subprocess.Popen([sys.executable, '-m', 'tdectl_ros.ros.sim_node', *args,
                            '-p', f'sim.duration:={duration}', '-p',
                            'sim.wait_for_subscribers:=2'], stdout=logs[0],
                           stderr=subprocess.STDOUT, env=dict(os.environ))
    ctrl = subprocess.Popen([sys.executable, '-m', 'tdectl_ros.ros.controller_node', *args,
                             '-p', 'use_sim_time:=true'], stdout=logs[1],
                            stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        deadline = time.monotonic() + WAIT
        while sim.poll() is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        deadline = time.monotonic() + 60.0
        while len(received) < steps and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        for p in (sim, ctrl):       # a clean exit (see test/ros/test_closed_loop.py::_kill)
            if p.poll() is None:
                p.terminate()
        for p in (sim, ctrl):
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        ctx.destroy()   # the DDS participant too, not at garbage collection
    text = ''
    for f in logs:
        f.seek(0)
        text += textwrap.shorten(f.read().decode(errors='replace'), 3000)
    assert sim.returncode == 0, text
    ref = simulate(_cfg(), duration=duration + 1e-3)
    got = np.array([received[k] for k in sorted(received)])[:steps]
    assert got.shape == (steps, 2), text
    np.testing.assert_allclose(got, ref.q[:steps], rtol=0, atol=1e-9)
