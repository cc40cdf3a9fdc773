"""
Safety end to end, across processes: what the robot side does when the controller goes away.

* SIGKILL of the controller while ``sim_robot`` runs in real time: the robot
  applies zero torque within ``sim.command_timeout`` (plus a period), instead
  of holding the last command forever.
* SIGSTOP of the controller for 0.5 s: when it resumes, the law restarts from
  fresh samples instead of differencing across the gap.
* A cut network link between the controller's and the robot's network
  namespaces: the ``command_guard`` beside the robot zeroes it within its
  timeout, and the loop recovers when the link is back.  This one needs root
  and ``ip netns``; it is skipped with the reason otherwise.

Times are compared on the steady clock (``time.monotonic_ns``), which every
process and every network namespace of the machine shares.
"""

import contextlib
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tdectl_ros import wire  # noqa: E402
from tdectl_ros.resources import config_path  # noqa: E402
from tdectl_ros.wire import STATE_SIGNALS  # noqa: E402

RECOMMENDED = str(config_path('recommended.yaml'))
PERIOD = 1e-3
COMMAND_TIMEOUT = 0.02           # sim.command_timeout default
# The most simulator steps that can apply one command: the ticks that run within the
# timeout of its arrival (steady clock) are those of the timeout / period + 1 grid points
# in that window, plus one tick due before the arrival but run after it (a late tick:
# rcl timers keep their grid, so a late tick is followed by an on-time one).
MAX_HELD_STEPS = int(round(COMMAND_TIMEOUT / PERIOD)) + 2


def _start(module, *ros_args, prefix=(), env=None):
    cmd = [*prefix, sys.executable, '-m', f'tdectl_ros.ros.{module}', '--ros-args',
           '--params-file', RECOMMENDED, *ros_args]
    log = tempfile.TemporaryFile()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                            env=dict(os.environ if env is None else env))
    proc.log = log
    return proc


def _output(proc):
    proc.log.seek(0)
    return proc.log.read().decode(errors='replace')[-3000:]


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
            p.send_signal(signal.SIGCONT)       # a stopped process cannot exit
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


class Probe:
    """Records the simulator's joint states and the controller's commands and state."""

    def __init__(self, ctx, spin_until, spin_for):
        self._until, self._for = spin_until, spin_for
        self.node = rclpy.create_node('safety_probe', context=ctx)
        self.states = []      # (steady ns, stamp ns, effort, position, velocity)
        self.commands = []    # (steady ns, data)
        self.rows = []        # (steady ns, ~/state matrix)
        # deep enough that a probe lagging behind the 1 kHz streams for seconds (this
        # process is the test runner, on a shared machine) loses nothing
        qos = QoSProfile(depth=20000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, '/joint_states', self._on_state, qos)
        self.node.create_subscription(
            Float64MultiArray, '/effort_controller/commands',
            lambda m: self.commands.append((time.monotonic_ns(), list(m.data),
                                            wire.parse_command_label(m.layout.dim[0].label))),
            qos)
        self.node.create_subscription(
            Float64MultiArray, '/tde_controller/state',
            lambda m: self.rows.append((time.monotonic_ns(), np.array(m.data).reshape(
                len(STATE_SIGNALS), -1))), qos)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def _on_state(self, m):
        self.states.append((time.monotonic_ns(),
                            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                            np.array(m.effort), np.array(m.position), np.array(m.velocity)))

    def spin_for(self, seconds):
        """Spin for ``seconds`` of wall-clock time."""
        self._for(self.ex, seconds, poll=0.005)

    def spin_until(self, predicate, **kw):
        """Spin until ``predicate()`` holds (wall clock, ``timeout=``); return whether it held."""
        return self._until(self.ex, predicate, poll=0.005, **kw)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


def _running(probe, n=300):
    """Tell whether the loop is closed: the last ``n`` states carry non-zero torques."""
    return len(probe.states) > n and all(np.any(s[2] != 0.0) for s in probe.states[-n:])


def _states_after_last_command(probe, periods):
    """Tell whether a state ``periods`` periods after the one the last command answers came."""
    if not probe.states or not probe.commands or probe.commands[-1][2] is None:
        return False
    answered = probe.commands[-1][2][0]
    return probe.states[-1][1] >= answered + int(round(periods * PERIOD * 1e9))


@contextlib.contextmanager
def _closed_loop(probe, first, *ctrl_args):
    """
    Start the controller, then ``sim_robot``; yield both once the loop is closed; kill both.

    ``first`` bounds each wait for a process just started (imports, cold compile), s.
    """
    ctrl = _start('controller_node', *ctrl_args)
    sim = None
    try:
        # configured (its kernels compiled) once its ~/state publisher exists
        assert probe.spin_until(lambda: probe.node.count_publishers('/tde_controller/state'),
                                timeout=first), _output(ctrl)
        sim = _start('sim_node')
        assert probe.spin_until(lambda: _running(probe), timeout=first), (_output(sim) +
                                                                          _output(ctrl))
        yield ctrl, sim
    finally:
        _kill(*[p for p in (ctrl, sim) if p is not None])


def test_sigkill_of_the_controller_zeroes_the_simulated_robot(ctx, spin_until, spin_for,
                                                              wait_bounds):
    probe = Probe(ctx, spin_until, spin_for)
    try:
        with _closed_loop(probe, wait_bounds.first,
                          '-p', 'safety.joint_state_timeout:=0.2') as (ctrl, sim):
            ctrl.send_signal(signal.SIGKILL)
            ctrl.wait(timeout=10)
            n = len(probe.states)
            # At least 0.3 s of the robot's states after the kill.  A busy probe lags
            # behind the 1 kHz streams, so 300 states more than it had taken at the
            # kill may all be older than the kill: also wait for a state 300 periods
            # after the one the controller's last command answers (sim stamps).
            assert probe.spin_until(lambda: len(probe.states) > n + 300 and
                                    _states_after_last_command(probe, 300))
    finally:
        probe.close()
    # The states carry the torque applied over the period before them.  After the
    # controller died, the last non-zero torque applied is one of its last commands,
    # held for a run of periods, then zero for good.  One of its last, not always the
    # very last the probe saw: over UDP a datagram the killed writer can no longer
    # resend may miss the simulator, and the simulator drops a command that answers a
    # state older than its timeout (seen once in a fresh-clone run: the probe's last
    # command was not applied, an earlier one was held).
    efforts = [s[2] for s in probe.states]
    nonzero = [i for i, e in enumerate(efforts) if np.any(e != 0.0)]
    end = nonzero[-1]
    assert end < len(efforts) - 100, ('the robot did not stay at zero torque',
                                      len(efforts), end, _output(sim))
    last = efforts[end]
    recent = [np.array(c[1]) for c in probe.commands[-5:]]
    assert any(np.array_equal(last, c) for c in recent), (
        'the robot held a torque that is none of the last 5 commands', last.tolist(),
        [c.tolist() for c in recent], _output(sim)[-600:])
    start = end
    while start > 0 and np.array_equal(efforts[start - 1], last):
        start -= 1
    held_steps = end - start + 1
    # In the simulator's own steps: the last command is applied by the ticks that run
    # within the timeout of its arrival (MAX_HELD_STEPS); the first tick after that
    # finds it too old and applies zero.
    print(f'SIGKILL: the last command was applied for {held_steps} sim steps '
          f'(sim.command_timeout {COMMAND_TIMEOUT * 1e3:g} ms at L = {PERIOD * 1e3:g} ms)')
    assert held_steps <= MAX_HELD_STEPS, held_steps


def test_a_stopped_controller_restarts_the_law_instead_of_differencing_across_the_gap(
        ctx, spin_until, spin_for, wait_bounds):
    probe = Probe(ctx, spin_until, spin_for)
    # At zero torque during the stop the simulated arm falls freely (no brakes, no
    # friction to speak of) and its light second link can whip past the default
    # plausibility limit; that rule has its own tests, this one is about the gap.
    args = ('-p', 'safety.joint_state_timeout:=1.0', '-p', 'io.state_decimation:=1',
            '-p', 'safety.max_joint_speed:=[1000.0, 1000.0]')
    try:
        with _closed_loop(probe, wait_bounds.first, *args) as (ctrl, sim):
            ctrl.send_signal(signal.SIGSTOP)
            stopped = time.monotonic_ns()
            probe.spin_for(0.5)
            ctrl.send_signal(signal.SIGCONT)
            resumed = time.monotonic_ns()
            assert probe.spin_until(lambda: any(t > resumed for t, _ in probe.rows))
            probe.spin_for(0.3)
    finally:
        probe.close()
    # While the controller was stopped the robot did not hold its last command: in the
    # simulator's states (in order) the longest run of zero torque is the pause, and
    # the command before it was held for at most MAX_HELD_STEPS simulator steps.
    efforts = [s[2] for s in probe.states]
    stamps = np.array([s[1] for s in probe.states])
    # the probe saw every state the simulator published (else the runs below are
    # not the robot's): consecutive stamps one period apart
    steps = np.diff(stamps)
    assert np.all(steps == steps[0]), ('the probe missed states', np.unique(steps)[:10])
    seen = np.array([s[0] for s in probe.states])
    in_pause = stamps[(seen > stopped) & (seen < resumed)]
    pause = (f'{len(in_pause)} states received during the {(resumed - stopped) * 1e-6:.0f} ms '
             f'stop, sim time {(in_pause[-1] - in_pause[0]) * 1e-6 if len(in_pause) else 0:.0f} '
             'ms')
    zero = np.array([np.all(e == 0.0) for e in efforts])
    first = int(np.argmax(~zero))                       # the loop closes
    runs, i = [], first
    while i < len(zero):
        if zero[i]:
            j = i
            while j < len(zero) and zero[j]:
                j += 1
            runs.append((j - i, i))
            i = j
        else:
            i += 1
    assert runs, (len(efforts), int(zero.sum()), first, _output(sim)[-600:], _output(ctrl)[-600:])
    length, z = max(runs)
    # a 0.5 s pause is hundreds of periods, even for a simulator slowed down by a busy
    # machine (seen: 280 ticks in the 0.5 s with other jobs on the two cores)
    # (what the probe saw of the commands in the stop tells, when this fails, whether a
    # command came from elsewhere or an old one was applied late)
    in_stop = [(t, label) for t, _, label in probe.commands if stopped < t < resumed]
    assert length > 100, (runs[-5:], pause, f'{len(in_stop)} commands seen in the stop',
                          in_stop[:3], in_stop[-3:], stamps[(seen > stopped) & (seen < resumed)][
                              :3].tolist(), _output(sim)[-600:], _output(ctrl)[-600:])
    held = 0
    while np.array_equal(efforts[z - 1 - held], efforts[z - 1]):
        held += 1
    assert held <= MAX_HELD_STEPS, held
    # After the pause the law never differences across a gap: every step either
    # follows the previous one within loop.max_gap_periods (the controller worked
    # through the samples queued while it was stopped; the simulator drops answers to
    # states older than its timeout), or restarts: no acceleration estimate, and a
    # velocity estimate from two fresh samples.
    idx = {n: i for i, n in enumerate(STATE_SIGNALS)}
    rows = [r for _, r in probe.rows]
    t_law = np.array([r[idx['stamp'], 0] for r in rows])
    restarts = 0
    for j in np.flatnonzero(np.diff(t_law) > 0.050 + 1e-9):
        step = rows[j + 1]
        assert np.all(np.abs(step[idx['acc_est']]) < 1e-6), step[idx['acc_est']]
        q = step[idx['q']]
        # the state the law stepped on: every state with its q (several while the
        # simulator holds the arm at q0 until the first command; the first of those
        # has no state before it)
        ks = [i for i, s in enumerate(probe.states) if np.array_equal(s[3], q)]
        if not ks:
            continue        # the probe missed that state (it cannot check this one)
        restarts += 1
        qd_est = step[idx['qd_est']]
        quotients = [(probe.states[k][3] - probe.states[i][3]) /
                     ((probe.states[k][1] - probe.states[i][1]) * 1e-9)
                     for k in ks for i in range(max(0, k - 10), k)]
        k = ks[-1]
        assert any(np.allclose(qd_est, v, rtol=1e-9, atol=1e-12) for v in quotients), (
            qd_est, len(ks),
            [(probe.states[i][1], probe.states[i][3].tolist())
             for i in range(max(0, k - 3), k + 1)],
            step[idx['stamp']], t_law[j], rows[j][idx['q']])
    assert restarts or not len(np.flatnonzero(np.diff(t_law) > 0.050 + 1e-9))


# ------------------------------------------------------------------ network namespaces

# per process, so two runs of the suite on one machine never share a namespace
_TAG = f'{os.getpid() % 100000}'
NS_ROBOT, NS_CTRL = f'tdectl_robot_{_TAG}', f'tdectl_ctrl_{_TAG}'
VETH_R, VETH_C = f'tdr{_TAG}r', f'tdr{_TAG}c'          # interface names: at most 15 chars
GUARD_TIMEOUT = 0.05


def _ip(*args):
    return subprocess.run(['ip', *args], capture_output=True, text=True)


@pytest.fixture
def namespaces():
    """Two network namespaces joined by a veth pair; skipped where that is not possible."""
    if shutil.which('ip') is None:
        pytest.skip('needs iproute2 (`ip`) to create network namespaces')
    for ns in (NS_ROBOT, NS_CTRL):
        _ip('netns', 'del', ns)
    r = _ip('netns', 'add', NS_ROBOT)
    if r.returncode != 0:
        pytest.skip(f'cannot create a network namespace here: {r.stderr.strip()}')
    try:
        cmds = [
            ('netns', 'add', NS_CTRL),
            ('link', 'add', VETH_R, 'type', 'veth', 'peer', 'name', VETH_C),
            ('link', 'set', VETH_R, 'netns', NS_ROBOT),
            ('link', 'set', VETH_C, 'netns', NS_CTRL),
            ('-n', NS_ROBOT, 'addr', 'add', '10.77.0.1/24', 'dev', VETH_R),
            ('-n', NS_CTRL, 'addr', 'add', '10.77.0.2/24', 'dev', VETH_C),
            ('-n', NS_ROBOT, 'link', 'set', VETH_R, 'up'),
            ('-n', NS_CTRL, 'link', 'set', VETH_C, 'up'),
            ('-n', NS_ROBOT, 'link', 'set', 'lo', 'up'),
            ('-n', NS_CTRL, 'link', 'set', 'lo', 'up'),
        ]
        for c in cmds:
            r = _ip(*c)
            if r.returncode != 0:
                pytest.skip(f'cannot set up the namespaces (ip {" ".join(c)}): '
                            f'{r.stderr.strip()}')
        yield
    finally:
        for ns in (NS_ROBOT, NS_CTRL):
            _ip('netns', 'del', ns)


PROBE_SCRIPT = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('netns_probe')
    out = []
    node.create_subscription(
        Float64MultiArray, '/effort_controller/commands',
        lambda m: out.append((time.monotonic_ns(), [float(v) for v in m.data])),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + float(sys.argv[2])
    ready = False
    try:
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
            if not ready and sum(1 for _, u in out[-300:] if any(u)) >= 300:
                ready = True
                print('flowing', flush=True)     # the loop is closed through the guard
    except (KeyboardInterrupt, ExternalShutdownException):
        pass        # SIGINT: in Python code, or in spin_once (rclpy's own handler)
    finally:
        with open(sys.argv[1], 'w') as f:
            json.dump(out, f)
""")


def _lines(stream):
    """Return a queue of the lines of ``stream`` (read in a thread; ``None`` at its end)."""
    lines = queue.Queue()

    def read():
        for line in stream:
            lines.put(line.strip())
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    return lines


def _next_line(lines, timeout):
    """Return the next line of ``lines``, or ``None`` at the end or after ``timeout`` s."""
    try:
        return lines.get(timeout=timeout)
    except queue.Empty:
        return None


def test_cut_link_the_guard_zeroes_the_robot_and_the_loop_recovers(namespaces, tmp_path,
                                                                   wait_bounds):
    env = dict(os.environ)
    # the suite's loopback-only profile (test/conftest.py) cannot reach the other
    # namespace: the executables' own discovery profile instead
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    env.update({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                # shared memory would cross the namespaces: UDP only, so a cut is a cut
                'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'})
    in_robot = ('ip', 'netns', 'exec', NS_ROBOT)
    in_ctrl = ('ip', 'netns', 'exec', NS_CTRL)
    guarded = '/tdectl/guarded_commands'
    probe_file = tmp_path / 'probe.json'
    script = tmp_path / 'probe.py'
    script.write_text(PROBE_SCRIPT)
    procs = []
    try:
        # The robot side: the simulator (its own command timeout out of the way, so
        # only the guard protects it) and the guard in front of it.
        procs.append(_start('sim_node', '-p', 'sim.command_timeout:=10.0', prefix=in_robot,
                            env=env))
        procs.append(_start('guard_node', '-p', f'guard.input_topic:={guarded}',
                            '-p', f'guard.timeout:={GUARD_TIMEOUT}', prefix=in_robot, env=env))
        # The controller on the other host, publishing to the guard.
        # (max_joint_speed: the simulated arm falls freely at zero torque during the
        # cut; the plausibility rule has its own tests)
        procs.append(_start('controller_node', '-p', f'io.command_topic:={guarded}',
                            '-p', 'safety.joint_state_timeout:=0.1',
                            '-p', 'safety.max_joint_speed:=[1000.0, 1000.0]',
                            prefix=in_ctrl, env=env))
        # (the probe's own limit only backs up the waits below; SIGINT ends it)
        probe = subprocess.Popen([*in_robot, sys.executable, str(script), str(probe_file),
                                  str(wait_bounds.first + wait_bounds.wait)],
                                 env=env, stdout=subprocess.PIPE, text=True)
        procs.append(probe)
        # bring-up of three Python nodes (the controller's cold compile) and DDS
        # discovery over UDP: wait until the probe sees the guard forward the
        # controller's commands
        assert _next_line(_lines(probe.stdout), wait_bounds.first) == 'flowing', '\n'.join(
            _output(p) for p in procs[:3])
        assert all(p.poll() is None for p in procs[:3]), '\n'.join(
            _output(p) for p in procs[:3])
        cut_start = time.monotonic_ns()
        assert _ip('-n', NS_CTRL, 'link', 'set', VETH_C, 'down').returncode == 0
        cut = time.monotonic_ns()          # the link is down for sure from here
        time.sleep(1.0)                    # the cut: 1 s (a window, the probe records it)
        restored = time.monotonic_ns()
        assert _ip('-n', NS_CTRL, 'link', 'set', VETH_C, 'up').returncode == 0
        # the window the assertions judge: the loop closed again from 2 s after the
        # link is back until 4 s after (the probe records it; nothing to wait for here)
        time.sleep(4.0)
        probe.send_signal(signal.SIGINT)
        probe.wait(timeout=30)
        states = json.loads(probe_file.read_text())
    finally:
        _ip('-n', NS_CTRL, 'link', 'set', VETH_C, 'up')
        logs = [_output(p) for p in procs if hasattr(p, 'log')]
        _kill(*procs)
    # What the guard sent to the robot (the probe is beside it, in the robot's namespace)
    t = np.array([s[0] for s in states])
    u = np.array([s[1] for s in states])
    before = u[(t > cut - 1_000_000_000) & (t < cut)]
    assert len(before) > 100 and np.mean(np.any(before != 0.0, axis=1)) > 0.9, logs
    during = (t > cut) & (t < restored)
    zero = np.all(u == 0.0, axis=1)
    first_zero = t[during & zero].min()
    last_fresh = t[during & ~zero & (t < first_zero)].max(initial=cut)
    latency = (first_zero - cut) * 1e-9
    print(f'link cut: `ip link set down` took {(cut - cut_start) * 1e-6:.1f} ms; the guard '
          f'sent zero {latency * 1e3:.1f} ms after it returned, '
          f'{(first_zero - last_fresh) * 1e-6:.1f} ms after the last command it forwarded '
          f'(guard.timeout {GUARD_TIMEOUT * 1e3:g} ms)')
    # the guard's timeout from the last command that got through, plus its 1 ms check
    # period and the probe's callback latency
    assert (first_zero - last_fresh) * 1e-9 <= GUARD_TIMEOUT + 0.01
    assert latency <= GUARD_TIMEOUT + 0.02
    # ... and zero for the rest of the cut
    assert np.all(zero[during & (t >= first_zero)])
    # After the link is back the loop closes again: the guard forwards the
    # controller's (non-zero) commands as before the cut.
    after = u[t > restored + 2_000_000_000]
    assert len(after) > 100 and np.mean(np.any(after != 0.0, axis=1)) > 0.9, logs
