"""
A ``--params-file`` that does not configure the node is an error at start, for every node.

rclpy applies a file only through the node keys that match the node and
ignores the rest; before this check a binary file, an unrelated text file
or a file keyed ``controller:`` (not ``/**`` or ``tde_controller``) left the
controller on its defaults (15 N m where the file said 1 N m).  Each node
runs as its own process here (``python -m tdectl_ros.ros.<module>``), as an
executable would; the key rule itself is checked against rclpy's in process.
"""

import subprocess
import sys

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.context import Context  # noqa: E402, I100
from rclpy.node import Node  # noqa: E402

from tdectl_ros.core.paramfile import node_key_matches  # noqa: E402
from tdectl_ros.ros.rosargs import check_params_files, parse_ros_args  # noqa: E402

MODULES = {'controller': ('controller_node', 'tde_controller'),
           'sim_robot': ('sim_node', 'sim_robot'),
           'recorder': ('recorder_node', 'recorder'),
           'player': ('player_node', 'player'),
           'command_guard': ('guard_node', 'command_guard')}
LIMITS = ('    limits:\n      effort_min: [-1.0, -1.0]\n      effort_max: [1.0, 1.0]\n')


def _files(tmp_path):
    (tmp_path / 'binary.dat').write_bytes(bytes(range(256)) * 8)
    (tmp_path / 'notes.txt').write_text('remember: limits 1 N m on the real arm\n')
    (tmp_path / 'other.yaml').write_text('controller:\n  ros__parameters:\n' + LIMITS)
    return tmp_path


def _start(executable, args, cwd, timeout=60):
    module = MODULES[executable][0]
    return subprocess.run([sys.executable, '-m', f'tdectl_ros.ros.{module}', '--ros-args',
                           *args], capture_output=True, text=True, timeout=timeout, cwd=cwd)


@pytest.mark.parametrize('name, says', [
    ('binary.dat', 'expected a parameter file in UTF-8 text'),
    ('notes.txt', 'expected a ROS 2 parameter file'),
    ('other.yaml', 'configures no node named /tde_controller, so this node would run on its '
                   "defaults: its node keys are 'controller' (the node /controller); a file "
                   "for this node is keyed '/**' or '/tde_controller' or 'tde_controller'"),
])
def test_the_controller_refuses_a_file_that_does_not_configure_it(tmp_path, name, says):
    _files(tmp_path)
    out = _start('controller', ['--params-file', name], tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    line = out.stderr.strip()
    assert line.startswith(f'controller: invalid configuration: {name}: ') and says in line
    assert '\n' not in line and 'Traceback' not in out.stderr


@pytest.mark.parametrize('executable', ['sim_robot', 'recorder', 'player', 'command_guard'])
def test_every_node_refuses_a_file_keyed_for_another_node(tmp_path, executable):
    _files(tmp_path)
    node = MODULES[executable][1]
    out = _start(executable, ['--params-file', 'other.yaml'], tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    assert out.stderr.strip() == (
        f'{executable}: invalid configuration: other.yaml: configures no node named /{node}, '
        "so this node would run on its defaults: its node keys are 'controller' (the node "
        f"/controller); a file for this node is keyed '/**' or '/{node}' or '{node}' or '/*'")


def test_a_namespace_remap_is_part_of_the_name_the_file_must_match(tmp_path):
    (tmp_path / 'plain.yaml').write_text('tde_controller:\n  ros__parameters:\n' + LIMITS)
    out = _start('controller', ['-r', '__ns:=/left', '--params-file', 'plain.yaml'], tmp_path)
    assert out.returncode == 2
    assert 'configures no node named /left/tde_controller' in out.stderr


KEYS = ['/**', '**', '/*', '*', 'tde_controller', '/tde_controller', 'left/tde_controller',
        '/left/tde_controller', '/left/*', '/*/tde_controller', '/**/tde_controller',
        'controller', '/right/*', '/tde_controller/x']


@pytest.mark.parametrize('namespace', ['/', '/left'])
@pytest.mark.parametrize('key', KEYS)
def test_the_key_rule_is_the_one_rclpy_applies(tmp_path, key, namespace):
    path = tmp_path / 'p.yaml'
    path.write_text(f"'{key}':\n  ros__parameters:\n    marker: 7\n")
    argv = ['--ros-args', '--params-file', str(path)]
    context = Context()
    rclpy.init(args=argv, context=context)
    try:
        node = Node('tde_controller', namespace=namespace, context=context)
        applied = 'marker' in node._parameter_overrides
        fqn = node.get_fully_qualified_name()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()   # the DDS participant too, not at garbage collection
    assert node_key_matches(key, fqn) is applied, (key, fqn, applied)
    args = parse_ros_args(argv + ['-r', f'__ns:={namespace}'], 'tde_controller')
    assert args.fqn('tde_controller') == fqn
    if applied:
        check_params_files(argv + ['-r', f'__ns:={namespace}'], 'tde_controller')


def test_a_matching_file_configures_the_controller(tmp_path):
    from tdectl_ros.ros.controller_node import ControllerNode
    path = tmp_path / 'limits.yaml'
    path.write_text('tde_controller:\n  ros__parameters:\n' + LIMITS)
    argv = ['--ros-args', '--params-file', str(path)]
    check_params_files(argv, 'tde_controller')          # accepted
    context = Context()
    rclpy.init(args=argv, context=context)
    try:
        node = ControllerNode(context=context)
        assert node.config.limits.effort_max == (1.0, 1.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        context.destroy()   # the DDS participant too, not at garbage collection


@pytest.mark.parametrize('executable, args, says', [
    ('controller', ['-p', 'control_period:=0.0'],
     'control_period: expected values >= 1e-05 and <= 0.1, got 0.0'),
    ('sim_robot', ['-p', 'sim.command_timeout:=-1.0'],
     'sim.command_timeout: expected values >= 0.0001 and <= 10.0, got -1.0'),
    ('command_guard', ['-p', 'guard.timeout:=0.0'], 'guard.timeout: expected values >= 0.0001'),
    ('player', ['-p', 'player.rate:=0.0'], 'player.rate: expected values >= 0.01 and <= 100.0'),
    ('player', ['-p', 'player.rate:=-1.0'], 'player.rate: expected values >= 0.01'),
    ('player', ['-p', 'player.rate:=1e6'], 'got 1000000.0'),
    ('player', ['-p', 'player.rate:=nan'], 'player.rate: expected a finite number, got nan'),
    ('player', ['-p', 'player.start_offset:=-1.0'], 'player.start_offset: expected values >= 0.0'),
    ('recorder', ['-p', 'recorder.output_dir:=/dev/null/x'],
     "recorder.output_dir: cannot create '/dev/null/x' (Not a directory)"),
    ('controller', ['-p', 'foo'], "invalid arguments: Couldn't parse parameter override rule"),
    ('controller', ['--params-file'], 'invalid arguments: Couldn'),
])
def test_values_outside_their_range_are_one_line_and_exit_2(tmp_path, executable, args, says):
    out = _start(executable, args, tmp_path)
    assert out.returncode == 2, out.stderr[-2000:]
    line = out.stderr.strip()
    assert line.startswith(f'{executable}: ') and says in line, line
    assert '\n' not in line and 'Traceback' not in out.stderr
