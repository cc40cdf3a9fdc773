"""
Foxglove and PlotJuggler layouts of the recorded topics, generated from the state layout.

The shipped files (this folder, and ``share/tdectl_ros/layouts`` of an
install) are for the demo's joints ``joint1, joint2``:

* ``tdectl.foxglove.json``: a Foxglove layout (Layouts, Import from file);
* ``tdectl.plotjuggler.xml``: a PlotJuggler 3 layout (File, Load layout; or
  ``ros2 run plotjuggler plotjuggler -l tdectl.plotjuggler.xml``).

Each has three tabs: the position ``q`` and the reference ``yd`` of every
joint; the commanded ``tau_cmd`` and applied ``u`` torque of every joint with
both limits ``effort_min``/``effort_max``; the controller's diagnostics.  All
joint signals come from the controller's ``~/state`` topic, a
``std_msgs/Float64MultiArray`` matrix whose rows are
:data:`tdectl_ros.wire.STATE_SIGNALS` and columns the joints,
row-major: signal ``i`` of joint ``j`` of ``n`` is ``data[i * n + j]``.  The
indices are computed here from ``STATE_SIGNALS``, never written by hand; a
test checks that the shipped files equal what this module generates.

For other joints (a robot with three joints has other indices):
``python -m tdectl_ros.layouts --joints waist,shoulder,elbow --output DIR``,
or ``--config FILE`` to take them from a parameter file.  Regenerate the
shipped files after a change to ``STATE_SIGNALS`` with
``python -m tdectl_ros.layouts --write``.
"""

import argparse
import json
from pathlib import Path
import sys
from typing import Any, Dict, List, Optional, Sequence, Tuple
from xml.sax.saxutils import quoteattr

from ..wire import STATE_SIGNALS

__all__ = ['CONTROLLER_NODE', 'DEMO_JOINTS', 'DIAGNOSTICS_TOPIC', 'FILES', 'JOINT_STATE_TOPIC',
           'STATE_TOPIC', 'foxglove_layout', 'layout_dir', 'main', 'plotjuggler_layout',
           'state_index', 'write_layouts']

#: Topics and names of the closed loop (as the nodes publish them).
STATE_TOPIC = '/tde_controller/state'
JOINT_STATE_TOPIC = '/joint_states'
DIAGNOSTICS_TOPIC = '/diagnostics'
CONTROLLER_NODE = 'tde_controller'
#: The controller's diagnostic status: name and hardware id (its joints).
DIAGNOSTIC_NAME = f'{CONTROLLER_NODE}: control loop'
#: Numeric diagnostic values worth a curve (the others are text).
DIAGNOSTIC_VALUES = ('saturated_fraction', 'rejected_messages', 'timeouts')
#: Joints of the demo (``config/recommended.yaml``), the shipped files' joints.
DEMO_JOINTS = ('joint1', 'joint2')
FILES = {'foxglove': 'tdectl.foxglove.json', 'plotjuggler': 'tdectl.plotjuggler.xml'}
_COLOURS = ('#1f77b4', '#d62728', '#2ca02c', '#ff7f0e', '#9467bd', '#8c564b')

# What each tab draws per joint: (title, unit, [(signal, label, colour index)]).
_POSITIONS = ('position', 'rad', [('q', 'q (measured)', 0), ('yd', 'yd (reference)', 1)])
_TORQUES = ('torque', 'N m', [('tau_cmd', 'tau_cmd (commanded)', 0), ('u', 'u (applied)', 2),
                              ('effort_min', 'effort_min (limit)', 1),
                              ('effort_max', 'effort_max (limit)', 1)])


def layout_dir() -> Path:
    """Return the folder of the shipped layout files (inside the installed package)."""
    return Path(__file__).resolve().parent


def state_index(signal: str, joint: int, n_joints: int) -> int:
    """
    Return the index in ``~/state``'s ``data`` of ``signal`` of joint number ``joint``.

    Row-major ``len(STATE_SIGNALS) x n_joints``: ``STATE_SIGNALS.index(signal)
    * n_joints + joint``.  For the demo's 2 joints, ``yd`` (row 3) of
    ``joint2`` (column 1) is ``3 * 2 + 1 = 7``.
    """
    if not 0 <= joint < n_joints:
        raise ValueError(f'joint: expected 0 <= joint < {n_joints}, got {joint}')
    try:
        row = STATE_SIGNALS.index(signal)
    except ValueError:
        raise ValueError(f'signal {signal!r} is not in STATE_SIGNALS '
                         f'({", ".join(STATE_SIGNALS)})') from None
    return row * n_joints + joint


def _check_joints(joints: Sequence[str]) -> Tuple[str, ...]:
    joints = tuple(joints)
    if not joints or any(not j or ',' in j or '/' in j for j in joints) or \
            len(set(joints)) != len(joints):
        raise ValueError(f'joints: expected distinct non-empty names without "," or "/", '
                         f'got {list(joints)}')
    return joints


# ----------------------------------------------------------------- Foxglove
def _fox_plot(title: str, paths: List[Dict[str, Any]]) -> Dict[str, Any]:
    return {'title': title, 'paths': paths, 'showXAxisLabels': True, 'showYAxisLabels': True,
            'showLegend': True, 'legendDisplay': 'floating', 'showPlotValuesInLegend': False,
            'isSynced': True, 'xAxisVal': 'timestamp', 'sidebarDimension': 240}


def _fox_path(value: str, label: str, colour: str) -> Dict[str, Any]:
    # The state and diagnostics messages have no header: receive time.
    return {'value': value, 'enabled': True, 'timestampMethod': 'receiveTime', 'label': label,
            'color': colour}


def _fox_stack(ids: Sequence[str], direction: str = 'column') -> Any:
    """Mosaic tree of ``ids`` stacked with equal shares."""
    if len(ids) == 1:
        return ids[0]
    return {'first': ids[0], 'second': _fox_stack(ids[1:], direction), 'direction': direction,
            'splitPercentage': 100.0 / len(ids)}


def foxglove_layout(joints: Sequence[str] = DEMO_JOINTS) -> Dict[str, Any]:
    """Return the Foxglove layout (a JSON-serialisable dict) for ``joints``."""
    joints = _check_joints(joints)
    n = len(joints)
    config: Dict[str, Any] = {}
    tabs = []
    for key, (quantity, unit, curves) in (('pos', _POSITIONS), ('tau', _TORQUES)):
        ids = []
        for j, joint in enumerate(joints):
            pid = f'Plot!{key}{j}'
            config[pid] = _fox_plot(f'{joint} {quantity} [{unit}]', [
                _fox_path(f'{STATE_TOPIC}.data[{state_index(sig, j, n)}]', f'{joint} {label}',
                          _COLOURS[c]) for sig, label, c in curves])
            ids.append(pid)
        tabs.append({'title': 'positions' if key == 'pos' else 'torques',
                     'layout': _fox_stack(ids)})
    status = f'{DIAGNOSTICS_TOPIC}.status[:]{{name=="{DIAGNOSTIC_NAME}"}}'
    config['Plot!diaglevel'] = _fox_plot('controller diagnostic level (0 OK, 1 WARN, 2 ERROR)',
                                         [_fox_path(f'{status}.level', 'level', _COLOURS[1])])
    config['DiagnosticSummary!diag'] = {'topicToRender': DIAGNOSTICS_TOPIC, 'minLevel': 0,
                                        'pinnedIds': [], 'hardwareIdFilter': '',
                                        'sortByLevel': True}
    config['DiagnosticStatusPanel!diag'] = {'topicToRender': DIAGNOSTICS_TOPIC,
                                            'selectedHardwareId': ','.join(joints),
                                            'selectedName': DIAGNOSTIC_NAME,
                                            'collapsedSections': []}
    tabs.append({'title': 'diagnostics', 'layout': {
        'first': _fox_stack(['DiagnosticSummary!diag', 'Plot!diaglevel']),
        'second': 'DiagnosticStatusPanel!diag', 'direction': 'row', 'splitPercentage': 50.0}})
    config['Tab!tdectl'] = {'activeTabIdx': 0, 'tabs': tabs}
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1.0}, 'layout': 'Tab!tdectl'}


# -------------------------------------------------------------- PlotJuggler
def _pj_area(name: str, curves: Sequence[Tuple[str, str]], indent: str) -> List[str]:
    lines = [f'{indent}<DockArea name={quoteattr(name)}>',
             f'{indent} <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">',
             f'{indent}  <range left="0.000000" right="1.000000" bottom="0.000000" '
             f'top="1.000000"/>',
             f'{indent}  <limitY/>']
    lines += [f'{indent}  <curve name={quoteattr(series)} color="{colour}"/>'
              for series, colour in curves]
    return lines + [f'{indent} </plot>', f'{indent}</DockArea>']


def _pj_splitter(areas: List[List[str]], indent: str) -> List[str]:
    sizes = ';'.join([f'{1.0 / len(areas):.6f}'] * len(areas))
    lines = [f'{indent}<DockSplitter orientation="-" sizes="{sizes}" count="{len(areas)}">']
    for area in areas:
        lines += area
    return lines + [f'{indent}</DockSplitter>']


def plotjuggler_layout(joints: Sequence[str] = DEMO_JOINTS) -> str:
    """
    Return the PlotJuggler 3 layout (XML text) for ``joints``.

    Series names follow PlotJuggler's ROS 2 parser: ``<topic>/data[<i>]`` for
    a ``Float64MultiArray``, and ``<topic>/<hardware_id>/<status name>/<key>``
    for the values of a ``DiagnosticArray`` status.
    """
    joints = _check_joints(joints)
    n = len(joints)
    tabs = []
    for tab, (quantity, unit, curves) in (('positions', _POSITIONS), ('torques', _TORQUES)):
        areas = []
        for j, joint in enumerate(joints):
            idx = [state_index(sig, j, n) for sig, _, _ in curves]
            title = f'{joint} {quantity} [{unit}]: ' + ', '.join(
                f'{label.split()[0]} = data[{i}]' for (_, label, _), i in zip(curves, idx))
            areas.append(_pj_area(title, [(f'{STATE_TOPIC}/data[{i}]', _COLOURS[c])
                                          for i, (_, _, c) in zip(idx, curves)], '     '))
        tabs.append((tab, areas))
    prefix = f'{DIAGNOSTICS_TOPIC}/{",".join(joints)}/{DIAGNOSTIC_NAME}'
    tabs.append(('diagnostics', [
        _pj_area('controller diagnostic level (0 OK, 1 WARN, 2 ERROR)',
                 [(f'{prefix}/level', _COLOURS[1])], '     '),
        _pj_area('saturated fraction of the steps', [(f'{prefix}/saturated_fraction',
                                                      _COLOURS[0])], '     '),
        _pj_area('rejected joint states, timeouts',
                 [(f'{prefix}/rejected_messages', _COLOURS[3]),
                  (f'{prefix}/timeouts', _COLOURS[4])], '     ')]))
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", '<root>',
             ' <tabbed_widget name="Main Window" parent="main_window">']
    for tab, areas in tabs:
        lines += [f'  <Tab tab_name="{tab}" containers="1">', '   <Container>']
        lines += _pj_splitter(areas, '    ')
        lines += ['   </Container>', '  </Tab>']
    lines += ['  <currentTabIndex index="0"/>', ' </tabbed_widget>',
              ' <use_relative_time_offset enabled="1"/>', ' <customMathEquations/>',
              ' <snippets/>', '</root>']
    return '\n'.join(lines) + '\n'


def _texts(joints: Sequence[str]) -> Dict[str, str]:
    return {FILES['foxglove']: json.dumps(foxglove_layout(joints), indent=2) + '\n',
            FILES['plotjuggler']: plotjuggler_layout(joints)}


def write_layouts(output_dir, joints: Sequence[str] = DEMO_JOINTS) -> List[Path]:
    """Write both layout files for ``joints`` into ``output_dir``; return their paths."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in _texts(joints).items():
        path = out / name
        path.write_text(text, encoding='utf-8')
        written.append(path)
    return written


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Write the layouts (``python -m tdectl_ros.layouts``); return the exit code."""
    p = argparse.ArgumentParser(prog='python -m tdectl_ros.layouts',
                                description='Write the Foxglove and PlotJuggler layouts of the '
                                            'recorded topics for a set of joints.')
    p.add_argument('--joints', help='comma-separated joint names, in the order of the controller '
                                    f'(default {",".join(DEMO_JOINTS)})')
    p.add_argument('--config', help='take the joints from this parameter file')
    p.add_argument('--output', default='.', help='folder to write to (default: here)')
    p.add_argument('--write', action='store_true',
                   help='regenerate the shipped files (for the demo joints) in the package')
    args = p.parse_args(argv)
    try:
        joints: Sequence[str] = DEMO_JOINTS
        if args.config:
            from ..core import load_config
            joints = load_config(args.config).joints
        if args.joints:
            joints = [j.strip() for j in args.joints.split(',')]
        out = layout_dir() if args.write else Path(args.output)
        files = write_layouts(out, DEMO_JOINTS if args.write else joints)
    except (ValueError, OSError) as err:
        print(f'{p.prog}: error: {err}', file=sys.stderr)
        return 2
    for path in files:
        print(path)
    return 0
