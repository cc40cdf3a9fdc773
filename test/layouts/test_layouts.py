"""
The Foxglove and PlotJuggler layouts: in sync with the state layout, and true to a demo bag.

The shipped files must equal what :mod:`tdectl_ros.layouts` generates from
``STATE_SIGNALS`` (regenerate with ``tdectl layouts --write``).
Then the demo's closed loop runs for 1.2 s with a recorder (as ``tdectl
demo`` does; 1.2 s so that the controller's 1 s diagnostics timer fires
once) and every topic, array index and diagnostic field the two layouts name
must exist in the bag, holding the quantity its label says.
"""

import json
import os
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from tdectl_ros.cli import main as tdectl
from tdectl_ros.layouts import DEMO_JOINTS, DIAGNOSTIC_NAME, FILES, foxglove_layout
from tdectl_ros.layouts import layout_dir, plotjuggler_layout, state_index
from tdectl_ros.wire import STATE_SIGNALS

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 100 + 1))


def _fox_paths(layout):
    """Return ``[(panel id, path value, label)]`` of every Plot panel."""
    return [(pid, p['value'], p.get('label', ''))
            for pid, cfg in layout['configById'].items() if pid.startswith('Plot!')
            for p in cfg['paths']]


def _pj_curves(xml_text):
    """Return ``[(dock area title, series name)]`` of every curve."""
    root = ET.fromstring(xml_text)
    return [(area.get('name'), curve.get('name'))
            for area in root.iter('DockArea') for curve in area.iter('curve')]


def test_shipped_files_are_generated_from_state_signals():
    shipped = layout_dir()
    fox = json.loads((shipped / FILES['foxglove']).read_text(encoding='utf-8'))
    assert fox == foxglove_layout(DEMO_JOINTS), \
        'tdectl.foxglove.json is stale: run tdectl layouts --write'
    assert (shipped / FILES['plotjuggler']).read_text(encoding='utf-8') == \
        plotjuggler_layout(DEMO_JOINTS), \
        'tdectl.plotjuggler.xml is stale: run tdectl layouts --write'


def test_state_index_is_row_major():
    # yd is row 3 of STATE_SIGNALS; joint2 is column 1 of 2: 3 * 2 + 1 = 7.
    assert STATE_SIGNALS[3] == 'yd'
    assert state_index('yd', 1, 2) == 7
    # effort_max is row 17 (of 24); joint 3 of 3 is column 2: 17 * 3 + 2 = 53.
    assert STATE_SIGNALS[17] == 'effort_max'
    assert state_index('effort_max', 2, 3) == 53
    with pytest.raises(ValueError, match='not in STATE_SIGNALS'):
        state_index('nope', 0, 2)
    with pytest.raises(ValueError, match='0 <= joint < 2'):
        state_index('q', 2, 2)


@pytest.mark.parametrize('joints', [DEMO_JOINTS, ('waist', 'shoulder', 'elbow')])
def test_every_index_names_the_labelled_signal_and_joint(joints):
    # Decode each index back with divmod and compare with the label.
    n = len(joints)
    fox = _fox_paths(foxglove_layout(joints))
    state = [(v, lbl) for _, v, lbl in fox if v.startswith('/tde_controller/state.data[')]
    assert len(state) == n * 6          # q, yd; tau_cmd, u, effort_min, effort_max
    for value, label in state:
        row, col = divmod(int(re.search(r'\[(\d+)\]', value).group(1)), n)
        joint, signal = label.split()[:2]
        assert (STATE_SIGNALS[row], joints[col]) == (signal, joint), (value, label)
    pj = _pj_curves(plotjuggler_layout(joints))
    pj_state = [s for _, s in pj if s.startswith('/tde_controller/state/data[')]
    assert sorted(pj_state) == sorted(v.replace('.data[', '/data[') for v, _ in state)
    for title, series in pj:
        if series.startswith('/tde_controller/state/'):
            index = series[series.index('[') + 1:-1]
            assert f'data[{index}]' in title          # the title names each index it draws


def test_torque_plots_have_both_limits_and_both_torques():
    for _, cfg in ((pid, c) for pid, c in foxglove_layout()['configById'].items()
                   if pid.startswith('Plot!tau')):
        labels = [p['label'].split()[1] for p in cfg['paths']]
        assert labels == ['tau_cmd', 'u', 'effort_min', 'effort_max']


def test_tdectl_layouts_writes_layouts_for_other_joints(tmp_path, capsys):
    assert tdectl(['layouts', '--joints', 'a,b,c', '--output', str(tmp_path)]) == 0
    fox = json.loads((tmp_path / FILES['foxglove']).read_text())
    assert fox == foxglove_layout(('a', 'b', 'c'))
    assert tdectl(['layouts', '--joints', 'a,a']) == 2
    assert 'distinct' in capsys.readouterr().err


# ------------------------------------------------------- against a demo bag
@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory):
    pytest.importorskip('rclpy')
    pytest.importorskip('rosbags')
    from rclpy.parameter import Parameter

    from tdectl_ros.core import load_config
    from tdectl_ros.resources import config_path
    from tdectl_ros.ros.bringup import run_closed_loop
    from tdectl_ros.ros.recorder_node import RecorderNode

    out = tmp_path_factory.mktemp('demo')
    holder = {}

    def make_recorder(context):
        holder['recorder'] = RecorderNode(context=context, parameter_overrides=[
            Parameter('recorder.output_dir', value=str(out)),
            Parameter('recorder.discovery_period', value=0.05)])
        return holder['recorder']

    cfg = load_config(config_path('recommended'))
    assert tuple(cfg.joints) == DEMO_JOINTS
    # The lock-step run lasts 0.4-0.8 s of wall time (less with the compiled law): a
    # diagnostics period well below that puts /diagnostics in the bag whatever the speed.
    cfg = cfg.with_params({'diagnostics.period': 0.1})
    summary = run_closed_loop(cfg, duration=1.2, extra_nodes=(make_recorder,))
    recorder = holder['recorder']
    path = recorder.close()
    recorder.destroy_node()
    assert summary.completed
    return path, cfg


def _messages(path):
    """Return ``{topic: [decoded messages]}`` of the bag, decoded by the rosbags typestore."""
    from rosbags.rosbag2 import Reader

    from tdectl_ros.analysis.bag import typestore
    out = {}
    store = typestore()
    with Reader(path) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(store.deserialize_cdr(raw, conn.msgtype))
    return out


def test_every_topic_and_field_of_the_layouts_is_in_the_demo_bag(demo_bag):
    from tdectl_ros.analysis.bag import read_bag
    path, cfg = demo_bag
    msgs = _messages(path)
    # the analysis reader addresses the rows by the labels each message carries
    by_label = read_bag(path).state
    state = np.array([m.data for m in msgs['/tde_controller/state']])
    n = len(cfg.joints)
    assert state.shape[1] == len(STATE_SIGNALS) * n
    statuses = [s for m in msgs.get('/diagnostics', []) for s in m.status]
    ours = [s for s in statuses if s.name == DIAGNOSTIC_NAME]
    assert ours, f'no diagnostic status {DIAGNOSTIC_NAME!r} in the bag'

    def check_state_index(index, label):
        assert index < state.shape[1]
        row, col = divmod(index, n)
        column = state[:, index]
        signal = STATE_SIGNALS[row]
        assert signal in label
        if signal in ('effort_min', 'effort_max'):        # the configured limits
            limits = getattr(cfg.limits, signal)
            np.testing.assert_array_equal(column, limits[col])
        else:
            assert np.isfinite(column).all(), (signal, label)
            np.testing.assert_array_equal(column, by_label[signal][:, col])

    # Foxglove message paths
    fox = foxglove_layout(cfg.joints)
    for _, value, label in _fox_paths(fox):
        topic = value.split('.', 1)[0]
        assert topic in msgs and msgs[topic], value
        if topic == '/tde_controller/state':
            check_state_index(int(re.fullmatch(r'.*\.data\[(\d+)\]', value).group(1)), label)
        else:
            name = re.search(r'\{name=="([^"]+)"\}\.(\w+)$', value)
            assert name and name.group(1) == DIAGNOSTIC_NAME and name.group(2) == 'level'
    for pid in ('DiagnosticSummary!diag', 'DiagnosticStatusPanel!diag'):
        assert fox['configById'][pid]['topicToRender'] in msgs
    panel = fox['configById']['DiagnosticStatusPanel!diag']
    assert any(s.hardware_id == panel['selectedHardwareId'] for s in ours)

    # PlotJuggler series: <topic>/data[i] and <topic>/<hardware_id>/<name>/<key>
    for title, series in _pj_curves(plotjuggler_layout(cfg.joints)):
        if series.startswith('/tde_controller/state/data['):
            check_state_index(int(series[len('/tde_controller/state/data['):-1]), title)
            continue
        topic, hardware_id, name, key = series.split('/', 1)[1].split('/')
        assert f'/{topic}' in msgs, series
        match = [s for s in statuses if s.hardware_id == hardware_id and s.name == name]
        assert match, series
        if key != 'level':
            values = {kv.key: kv.value for kv in match[0].values}
            float(values[key])        # a number, so PlotJuggler makes a numeric series
