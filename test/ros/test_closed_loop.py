"""
Closed loops through the nodes: in one process, across processes, and shutdown.

The lock-step runs must reproduce :func:`tdectl_ros.core.simulate` of the same
configuration (same Plant, same controller, same times ``t_k = k L``); the
real-time run is judged by physically argued bounds.
"""

import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros.core import load_config, simulate  # noqa: E402
from tdectl_ros.resources import config_path  # noqa: E402
from tdectl_ros.ros.bringup import run_closed_loop  # noqa: E402
from tdectl_ros.wire import STATE_SIGNALS  # noqa: E402

RECOMMENDED = str(config_path('recommended.yaml'))


def _start(module, *ros_args):
    """Start a node process; its output goes to a temporary file (never a full pipe)."""
    cmd = [sys.executable, '-m', f'tdectl_ros.ros.{module}', '--ros-args',
           '--params-file', RECOMMENDED, *ros_args]
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
    proc.log = log
    return proc


def _output(proc):
    proc.log.seek(0)
    return proc.log.read().decode(errors='replace')


def _kill(*procs):
    """
    Stop the node processes still running: SIGTERM (a clean exit), SIGKILL after 10 s.

    Clean-up never SIGKILLs a healthy node: a killed process leaves its Fast DDS
    shared-memory segments behind, and a later participant that reuses one can
    lose messages (eProsima/Fast-DDS issues 2811, 5053, 5469); the tests that
    are about SIGKILL send it themselves.
    """
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


def _stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


PROBE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'driver_probe.py')


def _commands(path):
    """Return the commands ``driver_probe.py`` wrote so far (complete lines only)."""
    with open(path) as f:
        text = f.read()
    return [[float(v) for v in line.split(',')] for line in text.split('\n')[:-1] if line]


def _wait(predicate, timeout):
    """Poll ``predicate`` every 10 ms until it holds or ``timeout`` wall-clock seconds pass."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() >= deadline:
            return bool(predicate())
        time.sleep(0.01)
    return True


def test_lockstep_in_one_process_matches_offline_simulation():
    cfg = load_config(RECOMMENDED)
    summary = run_closed_loop(cfg, duration=0.3, lockstep=True)
    assert summary.completed and summary.steps == 300
    assert summary.controller_counters['steps'] == 300
    assert summary.controller_counters['rejected'] == 0
    # After K plant steps the sim holds state K, i.e. row K of a (K + 1)-step simulation.
    ref = simulate(cfg, duration=0.301)
    np.testing.assert_allclose(summary.q_final, ref.q[-1], rtol=0.0, atol=1e-9)


def test_the_one_process_bringup_leaves_nothing_on_the_domain(ctx, spin_until, spin_for,
                                                              tmp_path, wait_bounds):
    # What run_closed_loop (tdectl demo) leaves in a process that goes on.  Two things
    # were left: rclpy's LifecycleNode keeps its state machine, and with it the node,
    # after destroy_node (tde_controller stayed visible); and a context that is shut
    # down keeps its DDS participant until it is destroyed.  With either, a driver and
    # a controller started afterwards in two other processes exchanged nothing for
    # 15 s to over 150 s although they had matched.
    run_closed_loop(RECOMMENDED, duration=0.2, lockstep=True)
    node = rclpy.create_node('graph_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        def names():
            return {name for name, _ in node.get_node_names_and_namespaces()}

        assert spin_until(executor, lambda: 'graph_probe' in names())
        spin_for(executor, 3.0)         # discovery of any other participant of the domain
        assert not names() & {'tde_controller', 'sim_robot'}, names()
    finally:
        executor.shutdown()
        node.destroy_node()
    out = tmp_path / 'commands.csv'
    probe = subprocess.Popen([sys.executable, PROBE, str(out)], env=dict(os.environ),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctrl = _start('controller_node')
    try:
        assert _wait(lambda: out.exists() and len(_commands(out)) >= 20
                     and any(_commands(out)[-1]), wait_bounds.first), (
            f'{len(_commands(out)) if out.exists() else 0} commands reached the driver; '
            f'the controller said:\n{_output(ctrl)}')
    finally:
        _kill(ctrl, probe)


def test_lockstep_across_two_processes_matches_offline_simulation(ctx, spin_until, wait_bounds):
    duration, L = 2.0, 0.001
    steps = int(round(duration / L))
    node = rclpy.create_node('recorder_probe', context=ctx)
    received = {}

    def on_state(msg):
        received[_stamp(msg)] = np.array(msg.position)

    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST)
    node.create_subscription(JointState, '/joint_states', on_state, qos)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    lock = ['-p', 'loop.lockstep:=true']
    # The sim starts once both the controller and this probe are subscribed.
    sim = _start('sim_node', *lock, '-p', f'sim.duration:={duration}',
                 '-p', 'sim.wait_for_subscribers:=2')
    ctrl = _start('controller_node', *lock, '-p', 'use_sim_time:=true')
    try:
        # Both processes start cold (imports, the controller's compile at configure)
        # before the first state, then the 2000 lock-step round trips run.
        spin_until(executor, lambda: sim.poll() is not None,
                   timeout=wait_bounds.first + wait_bounds.wait, poll=0.05)
        assert sim.returncode == 0, _output(sim) + _output(ctrl)
        # the states still queued here (the sim published them all before it exited)
        spin_until(executor, lambda: len(received) >= steps)
    finally:
        _kill(sim, ctrl)
        executor.shutdown()
        node.destroy_node()
    stamps = sorted(received)
    assert len(stamps) == steps
    # t_k = k L exactly (as ns), k = 0 .. K-1.
    assert stamps == [int(round(k * L * 1e9)) for k in range(steps)]
    q_ros = np.array([received[s] for s in stamps])
    ref = simulate(load_config(RECOMMENDED), duration=duration)
    err = np.max(np.abs(q_ros - ref.q))
    print(f'lock-step two-process max |q_ros - q_offline| = {err:.3e} rad')
    assert err < 1e-9


def test_realtime_closed_loop_across_processes_tracks(ctx, spin_until, wait_bounds):
    node = rclpy.create_node('state_probe', context=ctx)
    rows = []
    node.create_subscription(Float64MultiArray, '/tde_controller/state',
                             lambda m: rows.append(np.array(m.data).reshape(
                                 len(STATE_SIGNALS), -1)), 100)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    # On the sim's clock: a simulator that cannot keep 1 kHz on a loaded
    # machine slows the controller's reference down with it.  The controller
    # starts first: the simulator's time runs from its start (braked until the
    # first command), so a controller still importing would miss the run.
    ctrl = _start('controller_node', '-p', 'io.state_decimation:=10',
                  '-p', 'use_sim_time:=true')
    sim = None
    try:
        # the controller is configured (compiled) once its ~/state publisher exists
        spin_until(executor, lambda: (node.count_publishers('/tde_controller/state') > 0
                                      or ctrl.poll() is not None),
                   timeout=wait_bounds.first, poll=0.05)
        assert node.count_publishers('/tde_controller/state') == 1, _output(ctrl)
        sim = _start('sim_node', '-p', 'sim.duration:=3.0')
        # the first ~/state answers the (cold-started) simulator's first states ...
        spin_until(executor, lambda: rows or sim.poll() is not None,
                   timeout=wait_bounds.first, poll=0.05)
        # ... then the 3 s of simulated time run
        spin_until(executor, lambda: sim.poll() is not None, poll=0.05)
        assert sim.returncode == 0, _output(sim)
        assert rows, 'no ~/state received from the controller:\n' + _output(ctrl)
    finally:
        _kill(*[p for p in (sim, ctrl) if p is not None])
        executor.shutdown()
        node.destroy_node()
    data = np.array(rows)                      # (samples, signals, joints)
    idx = {n: i for i, n in enumerate(STATE_SIGNALS)}
    t, err, u = data[:, idx['stamp'], 0], data[:, idx['error']], data[:, idx['u']]
    assert t.max() > 2.0, 'the loop did not run for long enough'
    late = t > 1.0
    worst = np.max(np.abs(err[late]), axis=0)
    print(_output(sim)[-400:])
    print(f'real-time closed loop: max |error| after 1 s = {worst} rad over '
          f'{late.sum()} samples, t in [{t.min():.3f}, {t.max():.3f}] s, {len(t)} samples')
    # Offline (lock-step) the joint-2 error after 1 s stays below 0.022 rad.  In real
    # time, on two busy cores, commands reach the robot late and some samples are
    # never stepped (the command is held).  The offline model of that loop
    # (test/core/test_delayed_loop.py: Plant + controller with a command delay line
    # and skipped samples, u_prev from the reported effort) gives 0.021 rad with
    # commands 12 periods late and 0.17 rad with half of the samples skipped too.  0.3 rad
    # (half the 0.6 rad amplitude) is met by a loop in those conditions and not by a
    # diverging one (with u_prev = applied the same loop reached several rad).
    assert worst[1] < 0.3
    # Joint 1 saturates in this task (offline: |error| < 0.45 rad): bounded.
    assert worst[0] < 1.0
    lo, hi = np.array([-16.0, -16.0]), np.array([15.0, 15.0])
    assert np.all(u >= lo) and np.all(u <= hi)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_shutdown_publishes_zero_effort(tmp_path, wait_bounds, sig):
    # The driver is a process of its own (driver_probe.py): what it records is what a
    # robot on the wire gets, apart from this test process and its history.
    out = tmp_path / 'commands.csv'
    probe = subprocess.Popen([sys.executable, PROBE, str(out)], env=dict(os.environ),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctrl = _start('controller_node', '-p', 'safety.joint_state_timeout:=1.0')
    try:
        assert _wait(out.exists, wait_bounds.wait), 'the driver probe did not start'

        def stepping():
            got = _commands(out)
            return len(got) >= 20 and any(got[-1])

        # the first commands of a freshly started controller process (cold compile)
        assert _wait(stepping, wait_bounds.first), (
            f'{len(_commands(out))} commands received (last ones {_commands(out)[-3:]}); '
            f'the controller said:\n{_output(ctrl)}')
        ctrl.send_signal(sig)
        assert _wait(lambda: ctrl.poll() is not None, wait_bounds.wait), _output(ctrl)
        assert ctrl.returncode == 0, _output(ctrl)
        # Its last command (the node waits for its acknowledgement before it exits) is
        # on its way here: take it, then whatever may come behind it (a 0.5 s window).
        _wait(lambda: _commands(out)[-1] == [0.0, 0.0], wait_bounds.wait)
        window = time.monotonic() + 0.5
        _wait(lambda: time.monotonic() >= window, 1.0)
    finally:
        _kill(ctrl, probe)
    commands = _commands(out)
    assert any(any(c) for c in commands)
    assert commands[-1] == [0.0, 0.0]
