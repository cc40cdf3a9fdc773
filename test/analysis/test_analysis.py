"""
Tests of tdectl_ros.analysis on bags written from offline simulations.

The synthetic bag holds what the nodes would publish for the closed loop of
``config/recommended.yaml`` (3 s at 1 kHz, joint 1 saturating): its analysis
must give back the simulation's own metrics and series.
"""

import csv
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rosbags')

from tdectl_ros.analysis.bag import BagError, read_bag, recover_bag, STATE_TOPIC  # noqa: E402
from tdectl_ros.analysis.report import aligned_series, bag_metrics  # noqa: E402
from tdectl_ros.analysis.synth import state_matrix, write_sim_bag  # noqa: E402
from tdectl_ros.cli import main as tdectl  # noqa: E402
from tdectl_ros.core import format_table, load_config, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def sim():
    cfg = load_config(ROOT / 'config' / 'recommended.yaml')
    return simulate(cfg, duration=3.0)


@pytest.fixture(scope='module')
def sim_bag(sim, tmp_path_factory):
    return write_sim_bag(sim, tmp_path_factory.mktemp('bags') / 'run_a', t0_ns=5 * 10**9)


def test_metrics_reproduce_the_simulation(sim, sim_bag):
    assert sim.saturated.any()      # the limits matter in this run
    got = bag_metrics(aligned_series(read_bag(sim_bag)))
    want = sim.metrics()
    for name, value in want.as_dict().items():
        np.testing.assert_allclose(getattr(got, name), value, rtol=1e-9, atol=1e-9,
                                   err_msg=name)


def test_series_equal_the_simulation(sim, sim_bag):
    s = aligned_series(read_bag(sim_bag))
    np.testing.assert_allclose(s.t, sim.t + 5.0, rtol=0.0, atol=1e-9)
    for name in ('q', 'qd', 'tau_cmd', 'u', 'saturated'):
        np.testing.assert_array_equal(getattr(s, name), getattr(sim, name), err_msg=name)
    np.testing.assert_array_equal(s.yd, sim.yd)
    np.testing.assert_array_equal(s.extra['D_hat'], sim.diagnostics['D_hat'])


def test_bulk_decode_equals_typestore_decode(sim_bag):
    fast, slow = read_bag(sim_bag), read_bag(sim_bag, vectorised=False)
    np.testing.assert_array_equal(fast.state.data, slow.state.data)
    np.testing.assert_array_equal(fast.joint_states.velocity, slow.joint_states.velocity)
    np.testing.assert_array_equal(fast.joint_states.stamp, slow.joint_states.stamp)
    np.testing.assert_array_equal(fast.commands.data, slow.commands.data)
    np.testing.assert_array_equal(fast.clock[1], slow.clock[1])


def test_independent_mcap_reader_sees_the_same_state(sim, sim_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    rows = []
    with next(sim_bag.glob('*.mcap')).open('rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[STATE_TOPIC]):
            rows.append(list(msg.data))
            labels = [d.label for d in msg.layout.dim]
    np.testing.assert_array_equal(np.array(rows),
                                  state_matrix(sim, 5.0).reshape(len(rows), -1))
    assert labels[1] == 'joint:joint1,joint2'


def test_mixed_layouts_fall_back_per_message(tmp_path):
    # One JointState message lists its joints in the other order: mapped by name.
    from rosbags.rosbag2 import StoragePlugin, Writer
    from tdectl_ros.analysis.bag import typestore
    ts = typestore()
    JS = ts.types['sensor_msgs/msg/JointState']
    H = ts.types['std_msgs/msg/Header']
    T = ts.types['builtin_interfaces/msg/Time']
    with Writer(tmp_path / 'b', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=ts)
        for k, names in enumerate([['a', 'b'], ['b', 'a'], ['a', 'b']]):
            pos = np.array([1.0 * k, 10.0 * k]) if names[0] == 'a' else np.array([10.0, 1.0])
            w.write(c, k, ts.serialize_cdr(JS(header=H(stamp=T(sec=k, nanosec=0), frame_id=''),
                                              name=names, position=pos, velocity=pos,
                                              effort=np.array([])), JS.__msgtype__))
    js = read_bag(tmp_path / 'b', require=()).joint_states
    assert js.names == ('a', 'b')
    np.testing.assert_array_equal(js.position, [[0.0, 0.0], [1.0, 10.0], [2.0, 20.0]])
    assert np.isnan(js.effort).all()          # empty field: NaN, not zeros


def test_analyze_prints_table_writes_figures_and_csv(sim, sim_bag, tmp_path, capsys):
    out = tmp_path / 'figs'
    rc = tdectl(['analyze', str(sim_bag), '--output', str(out), '--csv', str(tmp_path / 'a.csv')])
    text = capsys.readouterr().out
    assert rc == 0
    assert format_table({'run_a': sim.metrics()}, sim.joints) in text
    assert str(out) in text and 'a.csv' in text
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert pngs == ['d_hat.png', 'errors.png', 'positions.png', 'theta_hat.png', 'torques.png']
    for p in out.glob('*.png'):
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE and len(data) > 20_000, (p, len(data))
    with (tmp_path / 'a.csv').open() as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    # the columns of tdectl simulate --csv, then the diagnostics
    assert head[:11] == ['t', 'q_1', 'qd_1', 'yd_1', 'tau_cmd_1', 'u_1',
                         'q_2', 'qd_2', 'yd_2', 'tau_cmd_2', 'u_2']
    assert 'D_hat_1' in head and 'saturated_2' in head
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (sim.t.size, len(head))
    np.testing.assert_array_equal(table[:, head.index('qd_2')], sim.qd[:, 1])
    np.testing.assert_array_equal(table[:, head.index('tau_cmd_1')], sim.tau_cmd[:, 0])


def test_compare_overlays_runs(sim_bag, tmp_path, capsys):
    rc = tdectl(['analyze', str(sim_bag), '--compare', str(sim_bag), '--output', str(tmp_path),
                 '--mape-guard', '0.1'])
    text = capsys.readouterr().out
    assert rc == 0
    assert "run_a'" in text and '|yd| < 0.1 rad' in text
    assert (tmp_path / 'torques.png').stat().st_size > 20_000


def _truncated(sim_bag, tmp_path):
    import shutil
    dst = tmp_path / 'trunc'
    shutil.copytree(sim_bag, dst)
    f = next(dst.glob('*.mcap'))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    return dst


def _missing_topic(sim, tmp_path):
    return write_sim_bag(sim, tmp_path / 'nostate', topics=['/joint_states', '/clock'])


def _unknown_type(sim, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg('float64[] values', 'acme_msgs/msg/State'))
    Msg = ts.types['acme_msgs/msg/State']
    with Writer(tmp_path / 'unknown', version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(STATE_TOPIC, 'acme_msgs/msg/State', typestore=ts)
        for k in range(3):
            w.write(c, k, ts.serialize_cdr(Msg(values=np.zeros(2)), 'acme_msgs/msg/State'))
    return tmp_path / 'unknown'


def _not_a_bag(sim, tmp_path):
    d = tmp_path / 'plain'
    d.mkdir()
    (d / 'notes.txt').write_text('hello')
    return d


@pytest.mark.parametrize('make, match', [
    (lambda sim, bag, tmp: tmp / 'does_not_exist', 'does not exist'),
    (lambda sim, bag, tmp: _not_a_bag(sim, tmp), 'no metadata.yaml'),
    (lambda sim, bag, tmp: _truncated(bag, tmp), 'truncated or corrupt'),
    (lambda sim, bag, tmp: _missing_topic(sim, tmp), 'missing required topic '
                                                     '/tde_controller/state'),
    (lambda sim, bag, tmp: _unknown_type(sim, tmp), "unknown message type 'acme_msgs"),
], ids=['missing', 'not-a-bag', 'truncated', 'missing-topic', 'unknown-type'])
def test_unreadable_input_is_a_clear_error(sim, sim_bag, tmp_path, capsys, make, match):
    path = make(sim, sim_bag, tmp_path)
    with pytest.raises(BagError, match=match):
        read_bag(path)
    capsys.readouterr()
    assert tdectl(['analyze', str(path), '--no-plots']) == 2
    err = capsys.readouterr().err
    assert err.startswith('tdectl analyze: error: ') and match.split()[0] in err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err


def test_bad_argument_is_exit_2(capsys):
    assert tdectl(['analyze', 'x', '--mape-guard', 'abc']) == 2
    assert 'expected a finite number >= 0' in capsys.readouterr().err


def test_recover_truncated_bag(sim, sim_bag, tmp_path):
    bag = _truncated(sim_bag, tmp_path)
    (bag / 'metadata.yaml').unlink()
    new, count = recover_bag(bag)
    # rosbags closes chunks at 1 MiB: the first half of the file holds whole chunks.
    assert 0 < count < 4 * sim.t.size
    data = read_bag(new, require=())
    k = data.state.data.shape[0]
    np.testing.assert_array_equal(data.state['q'], sim.q[:k])      # a prefix, intact
    with pytest.raises(BagError, match='exists already'):
        recover_bag(bag)


def test_analysis_imports_without_rclpy():
    code = ('import sys; sys.modules["rclpy"] = None; '
            'import tdectl_ros.analysis.report, tdectl_ros.analysis.bag, '
            'tdectl_ros.analysis.plots, tdectl_ros.analysis.synth; print("ok")')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert out.stdout.strip() == 'ok', out.stderr
