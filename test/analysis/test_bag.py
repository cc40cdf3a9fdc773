"""
Damaged bags: a one-line error and exit 2, or an analysis with finite numbers; never a traceback.

The bags are offline simulations written by :mod:`tdectl_ros.analysis.synth`
(1.5 s of ``config/recommended.yaml`` at 1 kHz: 6000 messages in two MCAP
chunks), once with chunk CRCs (as the recorder writes them) and once
without (as rosbags writes them by default, and as bags recorded before the
CRCs were added are).  Each fuzz case damages a copy with a seeded
generator: byte flips anywhere in the ``.mcap`` file, a truncation, or byte
flips in ``metadata.yaml``.
"""

import contextlib
import io
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from tdectl_ros.analysis import bag as bag_module  # noqa: E402
from tdectl_ros.analysis.bag import BagDamagedError, BagError, read_bag  # noqa: E402
from tdectl_ros.analysis.bag import JOINT_STATE_TOPIC, recover, STATE_TOPIC  # noqa: E402
from tdectl_ros.analysis.report import aligned_series, analyze_main, bag_metrics  # noqa: E402
from tdectl_ros.analysis.synth import write_sim_bag  # noqa: E402
from tdectl_ros.core import load_config, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FLIPS = (1, 2, 4, 8, 32)     # bytes flipped, cycled over the seeds
FLIP_SEEDS = range(50)
CUT_SEEDS = range(5)
META_SEEDS = range(5)
CASES = ([('flip', s) for s in FLIP_SEEDS] + [('cut', s) for s in CUT_SEEDS]
         + [('meta', s) for s in META_SEEDS])


@pytest.fixture(scope='module')
def sim():
    return simulate(load_config(ROOT / 'config' / 'recommended.yaml'), duration=1.5)


@pytest.fixture(scope='module')
def bags(sim, tmp_path_factory):
    base = tmp_path_factory.mktemp('clean')
    return {'crc': write_sim_bag(sim, base / 'crc'),
            'nocrc': write_sim_bag(sim, base / 'nocrc', chunk_crcs=False)}


def damage(src: Path, dst: Path, kind: str, seed: int) -> Path:
    """Copy the bag ``src`` to ``dst`` and damage the copy (seeded, deterministic)."""
    rng = np.random.default_rng(seed)
    shutil.copytree(src, dst)
    target = dst / 'metadata.yaml' if kind == 'meta' else next(dst.glob('*.mcap'))
    data = bytearray(target.read_bytes())
    if kind == 'cut':
        data = data[:int(rng.integers(9, len(data)))]
    else:
        n = FLIPS[seed % len(FLIPS)] if kind == 'flip' else int(rng.integers(1, 8))
        for pos in rng.choice(len(data), size=n, replace=False):
            data[pos] ^= int(rng.integers(1, 256))
    target.write_bytes(bytes(data))
    return dst


def run_analyze(argv):
    """Run ``tdectl analyze`` in-process; return ``(exit code, stdout, stderr)``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = analyze_main(argv)
    return rc, out.getvalue(), err.getvalue()


def assert_one_line_error(rc, err, path):
    assert rc == 2
    assert err.startswith('tdectl analyze: error: ') and err.endswith('\n'), err
    assert err.count('\n') == 1, err
    assert str(path) in err and 'Traceback' not in err


def assert_finite_or_explained(path, crc: bool, settle_time: float = 1.0):
    """
    Check the metrics of an analysis that succeeded.

    With CRCs every damaged chunk is refused, so what was analysed is intact:
    every metric is finite (``rmse_settled`` is NaN by definition when the
    run is shorter than ``settle_time``).  Without CRCs a flipped byte inside
    a float64 is undetectable; a metric may then be non-finite only where the
    decoded input is non-finite or so large that its square overflows.
    """
    # the topics `tdectl analyze` reads (a damaged command message does not concern it)
    series = aligned_series(read_bag(path, topics=(STATE_TOPIC, JOINT_STATE_TOPIC)))
    metrics = bag_metrics(series, settle_time=settle_time)
    short = series.t[-1] - series.t[0] < settle_time
    for name, values in metrics.as_dict().items():
        for j in np.nonzero(~np.isfinite(np.asarray(values, dtype=float)))[0]:
            if name == 'rmse_settled' and short:
                continue
            assert not crc, (path, name, j, values)
            inputs = np.concatenate([series.q[:, j], series.yd[:, j], series.u[:, j],
                                     series.tau_cmd[:, j]])
            assert np.any(~np.isfinite(inputs) | (np.abs(inputs) > 1e150)), (name, j)


@pytest.mark.parametrize('crc', [True, False], ids=['crc', 'nocrc'])
@pytest.mark.parametrize('kind, seed', CASES, ids=[f'{k}{s}' for k, s in CASES])
def test_damaged_bag_is_a_one_line_error_or_a_finite_analysis(bags, tmp_path, crc, kind,
                                                              seed):
    bag = damage(bags['crc' if crc else 'nocrc'], tmp_path / 'run', kind, seed)
    rc, out, err = run_analyze([str(bag), '--no-plots'])
    if rc == 0:
        assert err == '' and 'rmse [rad]' in out
        assert_finite_or_explained(bag, crc)
    else:
        assert_one_line_error(rc, err, bag)
    if seed % 5 == 0:       # a fifth of the cases again with --recover
        rc, out, err = run_analyze([str(bag), '--no-plots', '--recover'])
        if rc == 0:
            analysed = bag.with_name(bag.name + '_recovered')
            assert_finite_or_explained(analysed if analysed.exists() else bag, crc)
        else:
            assert_one_line_error(rc, err, bag)


def test_with_crcs_every_flip_inside_a_chunk_is_refused(bags, tmp_path):
    # 20 single-byte flips at seeded positions inside the chunk records
    # (found with the chunk index of the clean file): every one is caught by
    # the CRC, i.e. none gives numbers.
    from mcap.reader import make_reader
    src = bags['crc']
    with next(src.glob('*.mcap')).open('rb') as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    spans = [(c.chunk_start_offset + 60, c.chunk_start_offset + c.chunk_length) for c in chunks]
    rng = np.random.default_rng(7)
    for k in range(20):
        lo, hi = spans[k % len(spans)]
        bag = tmp_path / f'b{k}'
        shutil.copytree(src, bag)
        f = next(bag.glob('*.mcap'))
        data = bytearray(f.read_bytes())
        data[int(rng.integers(lo, hi))] ^= int(rng.integers(1, 256))
        f.write_bytes(bytes(data))
        rc, _, err = run_analyze([str(bag), '--no-plots'])
        assert_one_line_error(rc, err, bag)
        assert 'chunk CRC mismatch' in err, err


def test_process_exit_code_and_stderr(bags, tmp_path):
    # As a separate process: exit status 2, one line on stderr, no traceback.
    # Flip seed 4 (32 bytes) makes the typestore decoder fail on the bag
    # without CRCs (it ended in a SerdeError traceback before).
    bag = damage(bags['nocrc'], tmp_path / 'run', 'flip', 4)
    proc = subprocess.run([sys.executable, '-m', 'tdectl_ros.analysis.report', str(bag),
                           '--no-plots'], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert_one_line_error(proc.returncode, proc.stderr, bag)


def _flip_in_first_chunk(src: Path, dst: Path) -> Path:
    from mcap.reader import make_reader
    shutil.copytree(src, dst)
    f = next(dst.glob('*.mcap'))
    with f.open('rb') as fh:
        first = make_reader(fh).get_summary().chunk_indexes[0]
    data = bytearray(f.read_bytes())
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0x40
    f.write_bytes(bytes(data))
    return dst


def test_crc_mismatch_is_reported_and_skipped_with_recover(sim, bags, tmp_path):
    bag = _flip_in_first_chunk(bags['crc'], tmp_path / 'run')
    with pytest.raises(BagDamagedError, match=r'chunk CRC mismatch \(stored 0x[0-9a-f]{8}, '
                                              r'computed 0x[0-9a-f]{8}\)'):
        read_bag(bag)
    rc, out, err = run_analyze([str(bag), '--no-plots', '--recover'])
    assert rc == 0, err
    rec = read_bag(bag.with_name('run_recovered'))
    kept = rec.state.data.shape[0]
    # The first chunk (1 MiB) held the first ~5500 of the 6000 messages; the
    # note counts them from the chunk's message index, per topic.
    lost_state = sim.t.size - kept
    assert 0 < kept < sim.t.size
    assert f'/tde_controller/state {lost_state}' in out and 'chunk CRC mismatch' in out
    assert 'messages lost' in out
    # what is left is the end of the run, intact
    np.testing.assert_array_equal(rec.state['q'], sim.q[-kept:])
    np.testing.assert_array_equal(rec.state.t, sim.t[-kept:])


def test_recover_truncated_bag_with_metadata_present(sim, bags, tmp_path):
    bag = tmp_path / 'run'
    shutil.copytree(bags['crc'], bag)
    f = next(bag.glob('*.mcap'))
    f.write_bytes(f.read_bytes()[:int(f.stat().st_size * 0.9)])     # first chunk survives
    assert (bag / 'metadata.yaml').is_file()
    rc, _, err = run_analyze([str(bag), '--no-plots'])
    assert_one_line_error(rc, err, bag)
    assert '--recover' in err
    rc, out, err = run_analyze([str(bag), '--no-plots', '--recover'])
    assert rc == 0, err
    assert 'recovered' in out and 'run_recovered' in out
    rec = read_bag(bag.with_name('run_recovered'))
    kept = rec.state.data.shape[0]
    assert 0 < kept < sim.t.size
    np.testing.assert_array_equal(rec.state['q'], sim.q[:kept])         # a prefix, intact
    assert rec.limits() is not None     # custom data carried over from metadata.yaml
    np.testing.assert_array_equal(rec.limits()[1], sim.limits.upper)


def test_recover_when_metadata_is_garbage(sim, bags, tmp_path):
    bag = tmp_path / 'run'
    shutil.copytree(bags['crc'], bag)
    (bag / 'metadata.yaml').write_bytes(b'\xff\xfe not yaml: [')
    rc, _, err = run_analyze([str(bag), '--no-plots'])
    assert_one_line_error(rc, err, bag / 'metadata.yaml')
    rc, out, err = run_analyze([str(bag), '--no-plots', '--recover'])
    assert rc == 0, err
    assert 'nothing damaged was found' in out          # the MCAP file itself is intact
    np.testing.assert_array_equal(read_bag(bag.with_name('run_recovered')).state['q'], sim.q)


def test_intact_bag_is_not_copied_by_recover(bags, tmp_path):
    bag = tmp_path / 'run'
    shutil.copytree(bags['crc'], bag)
    rc, out, _ = run_analyze([str(bag), '--no-plots', '--recover'])
    assert rc == 0 and 'recovered' not in out
    assert not bag.with_name('run_recovered').exists()


def _metadata(bag: Path, old: str, new: str) -> Path:
    path = bag / 'metadata.yaml'
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return bag


@pytest.mark.parametrize('old, new, match', [
    # rosbags lets these through as TypeError (found by fuzzing metadata.yaml)
    ('nanoseconds: 1499000000', 'nanoseconds: 14990a0000',
     'expected duration.nanoseconds to be int'),
    ('\n  message_count: 6000', '\n  message_count: 6o00', 'expected message_count to be int'),
    ('- message_count: 1500', '- message_count: [1500]',
     r'expected topics_with_message_count\[0\].message_count to be int'),
    ('type: sensor_msgs/msg/JointState', 'type: 17',
     r'topic_metadata.type to be str, got 17'),
    ('version: 9', 'version: [9', 'expected YAML text'),
], ids=['duration', 'message-count', 'topic-count', 'topic-type', 'yaml'])
def test_damaged_metadata_names_the_field(bags, tmp_path, old, new, match):
    bag = tmp_path / 'run'
    shutil.copytree(bags['crc'], bag)
    _metadata(bag, old, new)
    with pytest.raises(BagDamagedError, match=match):
        read_bag(bag)


class _Store:
    """A typestore whose decoder raises ``exc``."""

    def __init__(self, exc, types):
        self.exc = exc
        self.types = types

    def deserialize_cdr(self, raw, msgtype):
        raise self.exc


def test_decoder_errors_of_damaged_input_are_converted(bags, monkeypatch):
    from rosbags.serde import SerdeError
    store = _Store(SerdeError('bad length'), bag_module.typestore().types)
    monkeypatch.setattr(bag_module, 'typestore', lambda: store)
    with pytest.raises(BagDamagedError, match=r'/tde_controller/state: message 0 \(log time '
                                              r'0 ns\): expected a CDR-encoded '
                                              r'std_msgs/msg/Float64MultiArray.*bad length'):
        read_bag(bags['crc'], topics=(), vectorised=False)


@pytest.mark.parametrize('exc', [TypeError('a bug'), AttributeError('a bug'),
                                 KeyError('a bug')], ids=lambda e: type(e).__name__)
def test_programming_errors_are_not_converted(bags, monkeypatch, exc):
    # Only the exceptions that damaged bytes raise become BagError; a bug
    # (here: an exception no decoder raises on bad input) keeps its traceback.
    assert not isinstance(exc, bag_module.damage_errors())
    store = _Store(exc, bag_module.typestore().types)
    monkeypatch.setattr(bag_module, 'typestore', lambda: store)
    with pytest.raises(type(exc), match='a bug'):
        read_bag(bags['crc'], topics=(), vectorised=False)


def test_state_stamp_row_must_be_one_time_per_message(sim, tmp_path):
    # The controller repeats the step time for every joint; a message whose
    # stamp entries differ has a damaged float (undetectable without a CRC).
    from tdectl_ros.analysis import synth
    result = simulate(load_config(ROOT / 'config' / 'recommended.yaml'), duration=0.01)
    original = synth.state_matrix

    def damaged(res, t0=0.0):
        out = original(res, t0)
        out[3, 0, 1] += 1e-3     # message 3, row stamp, joint 2
        return out

    bag = tmp_path / 'b'
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(synth, 'state_matrix', damaged)
        write_sim_bag(result, bag)
    with pytest.raises(BagDamagedError, match=r'/tde_controller/state: message 3 .*expected '
                                              r'one finite stamp repeated for every joint'):
        read_bag(bag)


def test_recovery_counts_and_skips_undecodable_messages(sim, bags, tmp_path):
    # A message whose CDR does not decode (here: a sequence length pointing
    # past the end) is dropped by the recovery and counted; the rest is kept.
    bag = tmp_path / 'run'
    shutil.copytree(bags['nocrc'], bag)
    f = next(bag.glob('*.mcap'))
    data = bytearray(f.read_bytes())
    first = data.index(b'signal:stamp', data.index(b'signal:stamp') + 1)   # in a message
    data[first - 4:first] = (2**31).to_bytes(4, 'little')                   # label length
    f.write_bytes(bytes(data))
    with pytest.raises(BagDamagedError, match=r'/tde_controller/state: message 1 \(log time '
                                              r'1000000 ns\).* do not decode'):
        read_bag(bag)
    rec = recover(bag)
    assert rec.undecodable == {STATE_TOPIC: 1}
    state = read_bag(rec.path).state
    assert state.data.shape[0] == sim.t.size - 1
    assert 'undecodable messages dropped: /tde_controller/state 1' in rec.summary()


def test_unknown_schema_encoding_is_damage(bags, tmp_path):
    # rosbags raises KeyError for it (found by fuzzing): converted because it
    # comes from rosbags' own storage code.
    bag = tmp_path / 'run'
    shutil.copytree(bags['crc'], bag)
    f = next(bag.glob('*.mcap'))
    f.write_bytes(f.read_bytes().replace(b'ros2msg', b'ros2msX'))
    with pytest.raises(BagDamagedError, match="unknown encoding 'ros2msX'"):
        read_bag(bag)


def test_bag_error_text_is_one_line():
    assert str(BagError('a\nb   c\n')) == 'a b c'
