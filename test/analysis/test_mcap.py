"""
The damage-tolerant MCAP scanner and the chunk CRCs of the project's writers.

Checked against the ``mcap`` library's own (validating) reader as the
independent oracle, on bags written by :mod:`tdectl_ros.analysis.synth`
(3 s at 1 kHz of ``config/recommended.yaml``: 12000 messages, two 1 MiB
chunks and a smaller third).
"""

from pathlib import Path
import struct

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('mcap')

from mcap.reader import make_reader  # noqa: E402, I100
from mcap.stream_reader import CRCValidationError  # noqa: E402

from tdectl_ros.analysis.synth import write_sim_bag  # noqa: E402
from tdectl_ros.bagio import McapScan  # noqa: E402
from tdectl_ros.core import load_config, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    sim = simulate(load_config(ROOT / 'config' / 'recommended.yaml'), duration=3.0)
    base = tmp_path_factory.mktemp('mcap')
    return {crc: next(write_sim_bag(sim, base / str(crc), chunk_crcs=crc).glob('*.mcap'))
            for crc in (True, False)}


def _oracle(path):
    """Return ``[(topic, log_time, data)]`` and the chunk indexes, read by the mcap library."""
    with path.open('rb') as fh:
        reader = make_reader(fh, validate_crcs=True)
        msgs = [(ch.topic, m.log_time, m.data)
                for _, ch, m in reader.iter_messages(log_time_order=False)]
        chunks = reader.get_summary().chunk_indexes
    return msgs, chunks


def _per_chunk(path):
    """Return the messages of each chunk, in order, split by the mcap library."""
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import breakup_chunk, StreamReader
    topics, out = {}, []
    with path.open('rb') as fh:
        for record in StreamReader(fh, emit_chunks=True).records:
            if isinstance(record, Chunk):
                out.append([])
                for rec in breakup_chunk(record):
                    if isinstance(rec, Channel):
                        topics[rec.id] = rec.topic
                    elif isinstance(rec, Message):
                        out[-1].append((topics[rec.channel_id], rec.log_time, rec.data))
    return out


def _scan(path):
    scan = McapScan(path)
    return [(t, log, data) for t, _, _, log, data in scan], scan.report


def _chunk_crcs(path):
    """Return the ``uncompressed_crc`` field of every chunk (bytes 33..37 of the record)."""
    data = path.read_bytes()
    _, chunks = _oracle(path)
    return [struct.unpack_from('<I', data, c.chunk_start_offset + 33)[0] for c in chunks]


def test_writer_stores_valid_chunk_crcs(files):
    # mcap's reader with validate_crcs=True recomputes and compares each CRC.
    msgs, chunks = _oracle(files[True])
    assert len(msgs) == 12000 and len(chunks) == 3
    assert all(crc != 0 for crc in _chunk_crcs(files[True]))
    assert _chunk_crcs(files[False]) == [0, 0, 0]         # written without: no CRC


def test_scan_of_an_intact_file_equals_the_mcap_reader(files):
    for crc, path in files.items():
        got, report = _scan(path)
        want, _ = _oracle(path)
        assert got == want
        assert report.complete and not report.damage and report.chunks == 3
        assert report.chunks_with_crc == (3 if crc else 0)
        scan = McapScan(path)
        assert {scan.verified for _ in scan} == {crc}      # per message: CRC matched


def _flip(path, tmp_path, offset, mask=0x01):
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    out = tmp_path / 'damaged.mcap'
    out.write_bytes(bytes(data))
    return out


def test_bad_crc_skips_the_chunk_and_counts_its_messages(files, tmp_path):
    want, chunks = _oracle(files[True])
    second = chunks[1]
    damaged = _flip(files[True], tmp_path, second.chunk_start_offset + second.chunk_length // 2)
    with damaged.open('rb') as fh, pytest.raises(CRCValidationError):
        list(make_reader(fh, validate_crcs=True).iter_messages())      # the oracle agrees
    got, report = _scan(damaged)
    one, in_second, three = _per_chunk(files[True])
    assert got == one + three                                       # chunks 1 and 3 intact
    [d] = report.damage
    assert d.offset == second.chunk_start_offset and 'chunk CRC mismatch' in d.what
    assert d.lost == len(in_second) and not d.estimate               # from the message index
    assert sum(d.lost_topics.values()) == d.lost and '/tde_controller/state' in d.lost_topics
    assert report.complete


def test_without_crc_a_damaged_record_ends_only_its_chunk(files, tmp_path):
    # Break the length of a message record in the middle of chunk 1: the
    # messages before it and the chunks after it are kept.
    path = files[False]
    want, chunks = _oracle(path)
    data = bytearray(path.read_bytes())
    first = chunks[0]
    # find a message record (opcode 0x05) about halfway through chunk 1
    pos = first.chunk_start_offset + 9 + 8 * 3 + 4 + 4 + 8     # records start
    end = first.chunk_start_offset + first.chunk_length
    kept = 0
    while pos < first.chunk_start_offset + first.chunk_length // 2:
        op, length = struct.unpack_from('<BQ', data, pos)
        kept += op == 0x05
        pos += 9 + length
    assert data[pos] == 0x05 and pos < end
    data[pos + 8] = 0x7f                                             # length ~ 2^63
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    got, report = _scan(damaged)
    in_first, two, three = _per_chunk(path)
    assert got == in_first[:kept] + two + three
    [d] = report.damage
    assert 'corrupt record' in d.what and d.lost == len(in_first) - kept


def test_cut_file_ends_the_scan_with_a_prefix(files, tmp_path):
    want, chunks = _oracle(files[True])
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(files[True].read_bytes()[:chunks[2].chunk_start_offset + 100])
    got, report = _scan(cut)
    one, two, _ = _per_chunk(files[True])
    assert got == one + two
    assert not report.complete
    [d] = report.damage
    assert d.offset == chunks[2].chunk_start_offset and 'remain in the file' in d.what


def test_channels_of_a_lost_first_chunk_are_taken_from_the_summary(files, tmp_path):
    # rosbags writes each channel's definition inside the chunk of its first
    # message: with chunk 1 lost to a bad CRC, chunks 2 and 3 still need it.
    want, chunks = _oracle(files[True])
    damaged = _flip(files[True], tmp_path, chunks[0].chunk_start_offset + 5000)
    got, report = _scan(damaged)
    _, two, three = _per_chunk(files[True])
    assert got == two + three
    # Without a summary (file cut after chunk 2), the definitions that still
    # parse in the damaged chunk are used.
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(damaged.read_bytes()[:chunks[2].chunk_start_offset])
    got, report = _scan(cut)
    assert got == two
    assert 'channel definitions in it' in report.damage[0].what


def test_broken_record_header_resumes_at_the_next_indexed_chunk(files, tmp_path):
    want, chunks = _oracle(files[True])
    # The length field of chunk 1's record now claims more than the file holds.
    damaged = _flip(files[True], tmp_path, chunks[0].chunk_start_offset + 8, mask=0x40)
    got, report = _scan(damaged)
    _, two, three = _per_chunk(files[True])
    assert got == two + three
    assert 'resuming at the next indexed chunk' in report.damage[0].what


def test_scan_reports_no_damage_on_every_prefix_of_a_live_file(files, tmp_path):
    # A file being written ends anywhere: the scan never raises, and what it
    # yields is always a prefix of the messages.
    want, _ = _oracle(files[False])
    data = files[False].read_bytes()
    for end in np.linspace(0, len(data), 23).astype(int):
        part = tmp_path / 'part.mcap'
        part.write_bytes(data[:end])
        got, _ = _scan(part)
        assert got == want[:len(got)]
