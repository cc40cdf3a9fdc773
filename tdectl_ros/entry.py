"""
Console-script entry points of the nodes: check the extras, then import and run the node.

``setup.py`` points ``controller``, ``sim_robot``, ``recorder``, ``player`` and
``command_guard``
here rather than at the node modules, whose first lines import rclpy and the
message packages: a missing extra then ends in one line naming the install
command and exit code 2, not a ``ModuleNotFoundError`` traceback.
"""

import importlib
import sys
from typing import Optional, Sequence

from .extras import MissingExtraError, require

__all__ = ['command_guard', 'controller', 'player', 'recorder', 'sim_robot']


def _run(prog: str, extras: Sequence[str], what: str, module: str) -> Optional[int]:
    try:
        require(extras, what)
    except MissingExtraError as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        return 2
    return importlib.import_module(module).main()


def controller() -> Optional[int]:
    """Run the ``controller`` node (needs the ``ros`` extra)."""
    return _run('controller', ('ros',), 'the controller node', 'tdectl_ros.ros.controller_node')


def sim_robot() -> Optional[int]:
    """Run the ``sim_robot`` node (needs the ``ros`` extra)."""
    return _run('sim_robot', ('ros',), 'the simulated robot node', 'tdectl_ros.ros.sim_node')


def recorder() -> Optional[int]:
    """Run the ``recorder`` node (needs the ``ros`` and ``bag`` extras)."""
    return _run('recorder', ('ros', 'bag'), 'the recorder node',
                'tdectl_ros.ros.recorder_node')


def player() -> Optional[int]:
    """Run the ``player`` node (needs the ``ros`` and ``bag`` extras)."""
    return _run('player', ('ros', 'bag'), 'the player node', 'tdectl_ros.ros.player_node')


def command_guard() -> Optional[int]:
    """Run the ``command_guard`` node (needs the ``ros`` extra)."""
    return _run('command_guard', ('ros',), 'the command guard node', 'tdectl_ros.ros.guard_node')
