"""
tdectl_ros.bagio: the bags it writes, read by every reader; flushes and crash loss.

The bags written by :class:`BagWriter` are read back by rosbags, by the
``mcap`` library's validating reader (with ``mcap_ros2`` decoding the CDR),
by :class:`McapScan` and by :class:`BagReader`, and compared with the bag
rosbags' own writer makes of the same messages (the layout of the bags the
project wrote before).  A bag of that older writer, with the chunk CRCs the
recorder used to add, is read like a new one.  A writer process killed with
SIGKILL leaves exactly the messages up to its last flush (and those of the
chunks written since by size), which :func:`recover` turns into a bag.
"""

import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import textwrap
import zlib

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('mcap')
pytest.importorskip('mcap_ros2')

from tdectl_ros.bagio import (BagError, BagReader, BagWriter, McapScan,  # noqa: E402
                              typestore)

ROOT = Path(__file__).resolve().parent.parent
TOPIC = '/effort_controller/commands'
MULTIARRAY = 'std_msgs/msg/Float64MultiArray'
JOINT_STATE = 'sensor_msgs/msg/JointState'


def _command(k: int) -> bytes:
    ts = typestore()
    msg = ts.types[MULTIARRAY](layout=ts.types['std_msgs/msg/MultiArrayLayout'](
        dim=[], data_offset=0), data=np.array([float(k)]))
    return bytes(ts.serialize_cdr(msg, MULTIARRAY))


def _joint_state(k: int) -> bytes:
    ts = typestore()
    Time, Header = ts.types['builtin_interfaces/msg/Time'], ts.types['std_msgs/msg/Header']
    msg = ts.types[JOINT_STATE](header=Header(stamp=Time(sec=k, nanosec=7), frame_id=''),
                                name=['a', 'b'], position=np.array([1.0 * k, -1.0 * k]),
                                velocity=np.array([]), effort=np.array([]))
    return bytes(ts.serialize_cdr(msg, JOINT_STATE))


#: ``(topic, log time ns, data)``: two topics, 400 messages, time-ordered.
MESSAGES = [m for k in range(200)
            for m in (('/joint_states', 1_000 + 10 * k, _joint_state(k)),
                      (TOPIC, 1_005 + 10 * k, _command(k)))]


def _mcap_file(bag: Path) -> Path:
    [file] = bag.glob('*.mcap')
    return file


def _write_new(path: Path, *, chunk_size: int = 4096, flush_every: int = 0) -> Path:
    with BagWriter(path, chunk_size=chunk_size) as writer:
        writer.set_custom_data('tdectl.note', 'written by the test')
        writer.add_topic('/joint_states', JOINT_STATE)
        writer.add_topic(TOPIC, MULTIARRAY)
        for n, (topic, t_ns, data) in enumerate(MESSAGES, 1):
            writer.write(topic, t_ns, data)
            if flush_every and n % flush_every == 0:
                writer.flush()
    return path


def _write_old(path: Path, *, crcs: bool) -> Path:
    """
    Write ``MESSAGES`` with rosbags' writer, as the recorder did before bagio.

    With ``crcs`` each chunk's ``uncompressed_crc`` field (byte 33 of the
    chunk record, records uncompressed from byte 49 on) then gets the CRC-32
    of its records, as the recorder stored them.
    """
    from mcap.reader import make_reader
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data('tdectl.note', 'written by the test')
        conns = {t: writer.add_connection(t, ty, typestore=typestore())
                 for t, ty in (('/joint_states', JOINT_STATE), (TOPIC, MULTIARRAY))}
        for topic, t_ns, data in MESSAGES:
            writer.write(conns[topic], t_ns, data)
    if crcs:
        file = _mcap_file(path)
        data = bytearray(file.read_bytes())
        with file.open('rb') as fh:
            chunks = make_reader(fh).get_summary().chunk_indexes
        for c in chunks:
            assert c.compression == ''
            start = c.chunk_start_offset + 49
            records = data[start:start + c.uncompressed_size]
            struct.pack_into('<I', data, c.chunk_start_offset + 33, zlib.crc32(records))
        file.write_bytes(bytes(data))
    return path


def _metadata(bag: Path) -> dict:
    import yaml
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _records(bag: Path):
    """Return the schemas, channels and messages of the bag's file, by the mcap library."""
    from mcap.reader import make_reader
    with _mcap_file(bag).open('rb') as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        messages = [(ch.topic, m.log_time, m.publish_time, m.data)
                    for _, ch, m in reader.iter_messages(log_time_order=False)]
    schemas = sorted((s.name, s.encoding, s.data) for s in summary.schemas.values())
    channels = sorted((c.topic, c.message_encoding, summary.schemas[c.schema_id].name,
                       tuple(sorted(c.metadata.items()))) for c in summary.channels.values())
    return schemas, channels, messages


def test_written_bag_matches_what_rosbags_writes_and_reads_everywhere(tmp_path):
    new = _write_new(tmp_path / 'new', flush_every=150)
    old = _write_old(tmp_path / 'old', crcs=False)
    assert sorted(p.name for p in new.iterdir()) == ['metadata.yaml', 'new.mcap']

    # metadata.yaml: the same information as rosbags' writer gives (but the distro)
    meta_new, meta_old = _metadata(new), _metadata(old)
    assert meta_new.pop('ros_distro') == 'jazzy'
    meta_old.pop('ros_distro')
    for meta, name in ((meta_new, 'new.mcap'), (meta_old, 'old.mcap')):
        assert meta['relative_file_paths'] == [name] and meta['files'][0].pop('path') == name
        meta.pop('relative_file_paths')
    assert meta_new == meta_old
    assert meta_new['message_count'] == 400 and meta_new['duration']['nanoseconds'] == 1995

    # the MCAP file: the same schemas, channels and messages, valid CRCs
    assert _records(new) == _records(old)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with _mcap_file(new).open('rb') as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        decoded = [(ch.topic, msg) for _, ch, _, msg in reader.iter_decoded_messages()]
        [meta] = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert 'message_count: 400' in meta.metadata['serialized_metadata']
    assert [list(m.data) for t, m in decoded if t == TOPIC] == [[float(k)] for k in range(200)]
    assert [list(m.position) for t, m in decoded if t == '/joint_states'] == \
        [[1.0 * k, -1.0 * k] for k in range(200)]
    scan = McapScan(_mcap_file(new))
    assert [(t, log, data) for t, _, _, log, data in scan] == MESSAGES
    assert scan.report.complete and not scan.report.damage
    assert scan.report.chunks > 3 and scan.report.chunks_with_crc == scan.report.chunks

    # rosbags' reader and BagReader
    from rosbags.rosbag2 import Reader
    with Reader(new) as reader:
        counts = {t: i.msgcount for t, i in reader.topics.items()}
        assert counts == {'/joint_states': 200, TOPIC: 200}
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == MESSAGES
    with BagReader(new) as bag:
        assert bag.custom_data == {'tdectl.note': 'written by the test'}
        assert bag.topics['/joint_states'].msgtype == JOINT_STATE
        assert (bag.start_ns, bag.duration_ns) == (1_000, 1_996)   # rosbags' span: end + 1
        assert [(t, ns, bytes(d)) for t, ns, d in bag.messages()] == MESSAGES
        assert [m[1] for m in bag.messages([TOPIC])] == [m[1] for m in MESSAGES if m[0] == TOPIC]
        assert list(bag.messages([])) == []


@pytest.mark.parametrize('crcs', [True, False], ids=['crc', 'nocrc'])
def test_bags_of_the_former_writer_still_read(tmp_path, crcs):
    from tdectl_ros.analysis.bag import read_bag, recover
    old = _write_old(tmp_path / 'old', crcs=crcs)
    with BagReader(old) as bag:
        assert [(t, ns, bytes(d)) for t, ns, d in bag.messages()] == MESSAGES
        assert bag.custom_data == {'tdectl.note': 'written by the test'}
    scan = McapScan(_mcap_file(old))
    assert [(t, log, data) for t, _, _, log, data in scan] == MESSAGES
    assert scan.report.chunks_with_crc == (scan.report.chunks if crcs else 0)
    assert not scan.report.damage
    js = read_bag(old, require=()).joint_states
    np.testing.assert_array_equal(js.position[:, 0], np.arange(200.0))
    (old / 'metadata.yaml').unlink()       # as a killed recorder leaves it (summary or not)
    rec = recover(old)
    assert rec.count == 400 and rec.lost == 0
    with BagReader(rec.path) as bag:
        assert [(t, ns, bytes(d)) for t, ns, d in bag.messages()] == MESSAGES


@pytest.mark.parametrize('compression', ['LZ4', 'ZSTD'])
def test_scan_reads_compressed_chunks(tmp_path, compression):
    # The project writes uncompressed chunks; other writers compress them.
    from mcap.exceptions import UnsupportedCompressionError
    from mcap.writer import CompressionType, Writer
    path = tmp_path / 'c.mcap'
    with path.open('wb') as fh:
        try:
            writer = Writer(fh, chunk_size=2048, compression=CompressionType[compression])
        except UnsupportedCompressionError:
            pytest.skip(f'{compression} is not installed')
        writer.start(profile='ros2')
        schema = writer.register_schema(MULTIARRAY, 'ros2msg',
                                        typestore().generate_msgdef(MULTIARRAY)[0].encode())
        channel = writer.register_channel(TOPIC, 'cdr', schema)
        for k in range(300):
            writer.add_message(channel, k, _command(k), k)
        writer.finish()
    scan = McapScan(path)
    expected = [(k, _command(k)) for k in range(300)]
    assert [(log, data) for _, _, _, log, data in scan] == expected
    assert scan.report.chunks > 2 and scan.report.chunks_with_crc == scan.report.chunks
    assert not scan.report.damage
    # a flipped byte of the compressed data: a CRC mismatch or damaged data, never numbers
    data = bytearray(path.read_bytes())
    data[200] ^= 0x20
    path.write_bytes(bytes(data))
    scan = McapScan(path)
    got = [(log, data) for _, _, _, log, data in scan]
    assert len(scan.report.damage) == 1 and 'chunk' in scan.report.damage[0].what
    assert set(got) < set(expected)


def test_flush_writes_the_open_chunk_at_once(tmp_path):
    writer = BagWriter(tmp_path / 'live', chunk_size=1 << 20)
    assert writer.flushes_chunks
    writer.add_topic(TOPIC, MULTIARRAY)
    live = _mcap_file(tmp_path / 'live')

    def on_disk():
        return [log for _, _, _, log, _ in McapScan(live)]

    for k in range(50):
        writer.write(TOPIC, k, _command(k))
    assert on_disk() == []                 # the chunk is open, in memory
    writer.flush()
    assert on_disk() == list(range(50))    # in the file, before close()
    writer.flush()                         # nothing open: writes nothing
    for k in range(50, 60):
        writer.write(TOPIC, k, _command(k))
    assert on_disk() == list(range(50))
    writer.close()
    assert on_disk() == list(range(60)) and writer.close() == tmp_path / 'live'
    writer.write(TOPIC, 99, _command(99))  # after close: ignored
    assert writer.counts == {TOPIC: 60}


CHILD = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    from tdectl_ros.bagio import BagWriter, typestore
    TOPIC, MULTIARRAY = {topic!r}, {msgtype!r}
    ts = typestore()

    def _command(k):
        layout = ts.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
        msg = ts.types[MULTIARRAY](layout=layout, data=np.array([float(k)]))
        return bytes(ts.serialize_cdr(msg, MULTIARRAY))

    path, chunk_size = sys.argv[1], int(sys.argv[2])
    writer = BagWriter(path, chunk_size=chunk_size)
    writer.add_topic(TOPIC, MULTIARRAY)
    mcap = writer.mcap_path
    k = durable = 0
    size = os.path.getsize(mcap)

    def write(n):
        global k, durable, size
        for _ in range(n):
            writer.write(TOPIC, 1000 * k, _command(k))
            k += 1
            if os.path.getsize(mcap) != size:     # a chunk was written, by size
                size, durable = os.path.getsize(mcap), k

    for _ in range(3):
        write(200)
        writer.flush()
        size, durable = os.path.getsize(mcap), k
        print('flushed', k, flush=True)
    write(300)                                    # never flushed
    print('written', k, 'durable', durable, flush=True)
    time.sleep(120)
""").format(topic=TOPIC, msgtype=MULTIARRAY)


@pytest.mark.parametrize('chunk_size', [1 << 20, 4096], ids=['flushes-only', 'size-chunks'])
def test_killed_writer_keeps_every_message_up_to_its_last_flush(tmp_path, chunk_size):
    from tdectl_ros.analysis.bag import read_bag, recover
    bag = tmp_path / 'run'
    proc = subprocess.Popen([sys.executable, '-c', CHILD, str(bag), str(chunk_size)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line.split())
            if lines[-1][0] == 'written':
                break
        proc.send_signal(signal.SIGKILL)   # mid-recording: 300 messages since the last flush
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL, err
    assert [w[0] for w in lines] == ['flushed'] * 3 + ['written'], (lines, err)
    last_flush, written, durable = int(lines[2][1]), int(lines[3][1]), int(lines[3][3])
    assert (last_flush, written) == (600, 900)
    if chunk_size == 1 << 20:
        assert durable == last_flush       # nothing written since the last flush
    else:
        assert last_flush < durable < written
    assert not (bag / 'metadata.yaml').exists()

    scan = McapScan(_mcap_file(bag))
    got = [(log, data) for _, _, _, log, data in scan]
    # everything up to the last flush, plus the chunks written by size since, nothing else
    assert got == [(1000 * k, _command(k)) for k in range(durable)]
    assert not scan.report.complete and not scan.report.damage
    assert scan.report.chunks_with_crc == scan.report.chunks

    rec = recover(bag)
    assert rec.count == durable and rec.lost == 0
    values = read_bag(rec.path, require=(TOPIC,)).commands.data[:, 0]
    np.testing.assert_array_equal(values, np.arange(float(durable)))


def test_without_chunk_flushing_the_writer_still_writes_complete_bags(tmp_path, monkeypatch):
    # An mcap older than 1.6 has no Writer.flush: chunks are written by size only.
    import mcap.writer
    monkeypatch.delattr(mcap.writer.Writer, 'flush')
    writer = BagWriter(tmp_path / 'b')
    assert not writer.flushes_chunks
    writer.add_topic(TOPIC, MULTIARRAY)
    writer.write(TOPIC, 5, _command(5))
    writer.flush()
    assert list(McapScan(_mcap_file(tmp_path / 'b'))) == []
    writer.close()
    with BagReader(tmp_path / 'b') as bag:
        assert [(t, ns, bytes(d)) for t, ns, d in bag.messages()] == [(TOPIC, 5, _command(5))]


def test_writer_refuses_what_it_cannot_write(tmp_path):
    (tmp_path / 'taken').mkdir()
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'taken')
    with BagWriter(tmp_path / 'b') as writer:
        writer.add_topic(TOPIC, MULTIARRAY)
        with pytest.raises(ValueError, match='added already'):
            writer.add_topic(TOPIC, MULTIARRAY)
        with pytest.raises(TypeError, match='expected a string'):
            writer.set_custom_data('n', 1)
    assert _metadata(tmp_path / 'b')['message_count'] == 0
    with BagReader(tmp_path / 'b') as bag:
        assert bag.topics == {} or bag.topics[TOPIC].count == 0


def test_bagio_imports_without_ros():
    code = ('import sys; sys.modules["rclpy"] = None; import tdectl_ros.bagio; '
            'print(sorted(m for m, mod in sys.modules.items() if mod is not None '
            'and m.split(".")[0] in ("rosbags", "mcap", "rclpy")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60, env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert out.stdout.strip() == '[]', out.stderr     # the libraries are imported on use
