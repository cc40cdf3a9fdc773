"""Every node answers ``--help`` / ``-h`` with its usage and parameters and starts nothing."""

import subprocess
import sys

import pytest

pytest.importorskip('rclpy')

NODES = {
    'controller_node': ('controller', 'safety.joint_state_timeout'),
    'sim_node': ('sim_robot', 'sim.command_timeout'),
    'recorder_node': ('recorder', 'recorder.output_dir'),
    'player_node': ('player', 'player.bag'),
    'guard_node': ('command_guard', 'guard.timeout'),
}


@pytest.mark.parametrize('flag', ['--help', '-h'])
@pytest.mark.parametrize('module', sorted(NODES))
def test_node_help_prints_usage_and_parameters_and_starts_nothing(module, flag, tmp_path):
    program, parameter = NODES[module]
    out = subprocess.run([sys.executable, '-m', f'tdectl_ros.ros.{module}', flag],
                         capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f'usage: {program} ')
    assert parameter in out.stdout and 'parameters' in out.stdout
    assert list(tmp_path.iterdir()) == []        # no ./runs, no bag, nothing
    assert out.stderr == ''                       # no node was created (it would log)


def test_help_after_ros_args_is_a_ros_argument_not_ours(tmp_path):
    # `--ros-args ... --help` belongs to rcl; our parser only looks before --ros-args.
    from tdectl_ros.ros.params import wants_help
    assert wants_help(['prog', '--help'])
    assert not wants_help(['prog', '--ros-args', '-p', 'a:=1', '--help'])
