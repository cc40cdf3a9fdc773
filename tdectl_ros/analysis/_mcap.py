"""
Scan an MCAP file record by record, surviving damage; write chunk CRCs.

:class:`McapScan` reads a file front to back without its summary (a recorder
killed with SIGKILL writes none; a damaged file may have a broken one) and
yields every message it can attribute to a channel.  It frames the records
itself, so that one damaged record costs only that record:

* the schemas and channels of the summary are taken first when the summary
  is readable (a writer defines a channel inside the chunk of its first
  message, so a lost chunk would otherwise orphan the channel's later
  messages; without a summary the definitions that parse in a damaged chunk
  are used instead);
* the file's outer records are framed by their ``(opcode, length)``
  header; a length that runs past the end of the file ends the scan (the file
  was cut there, or the header is corrupt), unless the summary's chunk index
  is readable, in which case the scan resumes at the next indexed chunk;
* each chunk is decompressed and, when it carries a CRC (a non-zero
  ``uncompressed_crc``), checked: a chunk whose CRC does not match is skipped
  whole and reported;
* inside a chunk without a CRC, a record whose framing or body does not parse
  ends that chunk (its earlier messages are kept);
* the messages lost at a damaged chunk are counted from the chunk's message
  index records (written after it, outside the chunk) when present, else
  estimated by framing the chunk's records.

Record bodies are parsed by the ``mcap`` library's record classes.

:func:`enable_chunk_crcs` makes a rosbags MCAP writer store the CRC-32 of
every chunk it writes (rosbags writes zero, "no CRC"), so that damage to a
bag the project writes is detected instead of decoded as wrong numbers.
"""

from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
import struct
from typing import Any, BinaryIO, Dict, Iterator, List, Optional, Tuple, Type
import zlib

__all__ = ['Damage', 'McapScan', 'ScanReport', 'enable_chunk_crcs', 'record_errors']

MAGIC = b'\x89MCAP0\r\n'
_HEADER = struct.Struct('<BQ')        # opcode, length
# Byte offset of uncompressed_crc in a chunk record: opcode (1), length (8),
# message_start_time, message_end_time, uncompressed_size (8 each).
_CHUNK_CRC_OFFSET = 1 + 8 + 24
_OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = \
    0x02, 0x03, 0x04, 0x05, 0x06, 0x07
_KNOWN_OPCODES = frozenset(range(0x01, 0x11))


def record_errors() -> Tuple[Type[BaseException], ...]:
    """
    Return the exceptions that parsing a damaged record body can raise.

    ``mcap``'s readers raise ``EndOfFile`` (an ``McapError``) when a field
    runs past the record, ``struct.error`` on a short fixed-size field,
    ``UnicodeDecodeError`` on a damaged string and ``CRCValidationError`` (a
    ``ValueError``) on a CRC mismatch; the decompressors raise their own
    errors on damaged compressed data (``zstandard.ZstdError``, and
    ``RuntimeError`` from ``lz4.frame``).
    """
    from mcap.exceptions import McapError
    from mcap.stream_reader import CRCValidationError
    errors: List[type] = [McapError, CRCValidationError, struct.error, UnicodeDecodeError,
                          EOFError]
    try:
        import zstandard
        errors.append(zstandard.ZstdError)
    except ImportError:
        pass
    return tuple(errors)


@dataclass
class Damage:
    """
    One damaged place of an MCAP file.

    ``offset`` is the byte offset of the damaged record in the file; ``lost``
    the number of messages lost there (``None`` when it cannot be known),
    ``lost_topics`` the same per topic where the channel is known; ``estimate``
    marks a count framed from damaged data rather than read from an index.
    """

    offset: int
    what: str
    lost: Optional[int] = None
    lost_topics: Dict[str, int] = field(default_factory=dict)
    estimate: bool = False
    time_range: Optional[Tuple[int, int]] = None   # log times of the chunk, ns

    def describe(self) -> str:
        """Return a one-line description, e.g. ``byte 1049 (chunk): CRC mismatch; 12 lost``."""
        text = f'byte {self.offset}: {self.what}'
        if self.lost is not None:
            about = 'about ' if self.estimate else ''
            per = ', '.join(f'{t} {n}' for t, n in sorted(self.lost_topics.items()) if n)
            text += (f' ({about}{_plural(self.lost, "message")} lost'
                     + (f': {per}' if per else '') + ')')
        return text


@dataclass
class ScanReport:
    """What a :class:`McapScan` found; filled while its messages are consumed."""

    path: Path
    size: int = 0
    messages: int = 0
    chunks: int = 0
    chunks_with_crc: int = 0
    complete: bool = False          # reached the footer
    damage: List[Damage] = field(default_factory=list)

    @property
    def lost(self) -> int:
        """Messages known (or estimated) to be lost."""
        return sum(d.lost or 0 for d in self.damage)

    def summary(self) -> str:
        """Return one line: messages read, chunks, CRCs checked, each damaged place."""
        text = (f'{self.path.name}: {_plural(self.messages, "message")} in '
                f'{_plural(self.chunks, "chunk")} ({self.chunks_with_crc} with a CRC, checked)')
        if not self.complete:
            text += ', no footer (the file ends early)'
        if self.damage:
            text += '; damaged: ' + '; '.join(d.describe() for d in self.damage)
        return text


class _Chunk:
    """Bookkeeping of one chunk while its message index records follow it."""

    def __init__(self, damage: Optional[Damage], yielded: Dict[int, int]):
        self.damage = damage
        self.yielded = yielded
        self.indexed: Dict[int, int] = {}


class McapScan:
    """
    Read the messages of an MCAP file record by record (see the module docstring).

    Iterating yields ``(topic, msgtype, msgdef, log_time_ns, data)``;
    :attr:`report` describes what was read and what was damaged.  Works on
    a file that is still being written (the scan ends at its last complete
    record).
    """

    def __init__(self, path, *, check_crc: bool = True):
        self.path = Path(path)
        self.check_crc = check_crc
        self.report = ScanReport(self.path)
        self._schemas: Dict[int, Any] = {}
        self._channels: Dict[int, Any] = {}
        self._chunk: Optional[_Chunk] = None
        self._chunk_offsets: List[int] = []
        self._errors = record_errors()
        self._summary_errors: Tuple[Type[BaseException], ...] = (
            *self._errors, ValueError, OSError)
        self._chunk_errors: Tuple[Type[BaseException], ...] = (*self._errors, RuntimeError)
        #: Whether the message just yielded comes from a chunk whose CRC matched.
        self.verified = False

    # -------------------------------------------------------------- helpers
    def _damage(self, offset: int, what: str, **kwargs) -> Damage:
        d = Damage(offset, what, **kwargs)
        self.report.damage.append(d)
        return d

    def _topic(self, channel_id: int) -> str:
        ch = self._channels.get(channel_id)
        return ch.topic if ch is not None else f'(unknown channel {channel_id})'

    def _read_summary(self, stream: BinaryIO) -> None:
        """
        Take the schemas, channels and chunk offsets of the summary, when it is readable.

        A file cut short has no summary; a damaged one may have a broken one:
        then the scan relies on the records in the data section alone.
        """
        from mcap.reader import SeekingReader
        try:
            summary = SeekingReader(stream).get_summary()
        except self._summary_errors:
            # ValueError, OSError: a damaged footer's offsets outside the file.
            summary = None
        finally:
            stream.seek(0)
        if summary is None:
            return
        self._schemas.update(summary.schemas)
        self._channels.update(summary.channels)
        self._chunk_offsets = sorted(ci.chunk_start_offset for ci in summary.chunk_indexes)

    def _close_chunk(self) -> None:
        """Settle the lost-message count of the damaged chunk before the next record."""
        chunk, self._chunk = self._chunk, None
        if chunk is None or chunk.damage is None or not chunk.indexed:
            return
        d = chunk.damage
        lost = {c: n - chunk.yielded.get(c, 0) for c, n in chunk.indexed.items()}
        d.lost = sum(max(n, 0) for n in lost.values())
        d.lost_topics = {self._topic(c): max(n, 0) for c, n in lost.items()}
        d.estimate = False

    def _register(self, opcode: int, body_stream) -> None:
        from mcap.records import Channel, Schema
        # An id means one definition throughout a file (MCAP specification):
        # the first one seen (the summary's, when readable) stays.
        if opcode == _OP_SCHEMA:
            schema = Schema.read(body_stream)
            self._schemas.setdefault(schema.id, schema)
        else:
            channel = Channel.read(body_stream)
            self._channels.setdefault(channel.id, channel)

    def _message(self, msg) -> Optional[Tuple[str, str, str, int, bytes]]:
        channel = self._channels.get(msg.channel_id)
        schema = None if channel is None else self._schemas.get(channel.schema_id)
        if channel is None or schema is None or msg.log_time >= 2**63:
            return None
        try:
            msgdef = schema.data.decode()
        except UnicodeDecodeError:
            return None
        return channel.topic, schema.name, msgdef, msg.log_time, msg.data

    def _harvest(self, records: bytes) -> bool:
        """
        Register the schemas and channels of a damaged chunk that are not known otherwise.

        A writer puts the definition of a channel in the chunk of its first
        message, so losing that chunk would orphan every later message of the
        channel.  Only records that frame and parse are taken, and only for
        ids no intact record defined; returns whether any was taken.
        """
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Schema
        taken = False
        pos, size = 0, len(records)
        while pos + _HEADER.size <= size:
            op, length = _HEADER.unpack_from(records, pos)
            body = records[pos + _HEADER.size:pos + _HEADER.size + length]
            pos += _HEADER.size + length
            if len(body) < length:
                break
            if op not in (_OP_SCHEMA, _OP_CHANNEL):
                continue
            try:
                rec = (Schema if op == _OP_SCHEMA else Channel).read(
                    ReadDataStream(BytesIO(body)))
            except self._errors:
                continue
            known = self._schemas if op == _OP_SCHEMA else self._channels
            if rec.id not in known:
                known[rec.id] = rec
                taken = True
        return taken

    # --------------------------------------------------------------- chunks
    def _chunk_messages(self, offset: int, body: bytes
                        ) -> Iterator[Tuple[str, str, str, int, bytes]]:
        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk, Message
        from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

        self.report.chunks += 1
        yielded: Dict[int, int] = {}
        self.verified = False
        try:
            chunk = Chunk.read(ReadDataStream(BytesIO(body)))
            span = (chunk.message_start_time, chunk.message_end_time)
            if chunk.uncompressed_crc:
                self.report.chunks_with_crc += 1
            stream, size = get_chunk_data_stream(chunk, validate_crc=self.check_crc)
            self.verified = bool(chunk.uncompressed_crc) and self.check_crc
        except CRCValidationError as err:
            d = self._damage(offset, f'chunk CRC mismatch (stored {err.expected:#010x}, '
                             f'computed {err.actual:#010x}): chunk skipped',
                             time_range=span, estimate=True)
            raw, _ = get_chunk_data_stream(chunk, validate_crc=False)
            records = _remaining(raw, 0, chunk.uncompressed_size)
            d.lost = _count_records(records, _OP_MESSAGE)
            if self._harvest(records):
                d.what += ' (the channel definitions in it, which parse, are used)'
            self._chunk = _Chunk(d, yielded)
            return
        except self._chunk_errors as err:
            # RuntimeError: lz4.frame's error on damaged compressed data.
            self._chunk = _Chunk(self._damage(offset, f'corrupt chunk header or data '
                                              f'({_why(err)})',
                                              estimate=True), yielded)
            return
        damage = None
        while stream.count < size:
            at = stream.count
            try:
                opcode, length = stream.read1(), stream.read8()
                if length > size - stream.count:
                    raise EOFError(f'record claims {length} bytes, the chunk has '
                                   f'{size - stream.count} left')
                if opcode == _OP_MESSAGE:
                    if length < 22:
                        raise EOFError(f'message record of {length} bytes (at least 22)')
                    msg = Message.read(stream, length)
                    item = self._message(msg)
                    if item is None:
                        damage = damage or self._damage(
                            offset, 'messages of unknown channels or out-of-range times '
                            'in the chunk', time_range=span)
                        damage.lost = (damage.lost or 0) + 1
                        continue
                    yielded[msg.channel_id] = yielded.get(msg.channel_id, 0) + 1
                    self.report.messages += 1
                    yield item
                elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
                    self._register(opcode, ReadDataStream(BytesIO(stream.read(length))))
                else:
                    stream.read(length)
            except self._errors as err:
                rest = _count_records(_remaining(stream, at, size), _OP_MESSAGE)
                d = self._damage(offset, f'corrupt record at byte {at} of the chunk '
                                 f'({_why(err)}); rest of the chunk skipped',
                                 time_range=span, estimate=True)
                d.lost = rest
                damage = damage or d
                break
        self._chunk = _Chunk(damage, yielded)

    # ----------------------------------------------------------------- scan
    def __iter__(self) -> Iterator[Tuple[str, str, str, int, bytes]]:
        """Yield the readable messages in file order."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Message, MessageIndex

        rep = self.report
        with self.path.open('rb') as fh:
            fh.seek(0, 2)
            rep.size = size = fh.tell()
            fh.seek(0)
            self._read_summary(fh)
            if fh.read(len(MAGIC)) != MAGIC:
                self._damage(0, 'not an MCAP file start (magic bytes differ)')
            pos = fh.tell()
            while pos < size:
                head = fh.read(_HEADER.size)
                if len(head) < _HEADER.size:
                    self._damage(pos, f'file ends inside a record header ({len(head)} of '
                                 f'{_HEADER.size} bytes)')
                    break
                opcode, length = _HEADER.unpack(head)
                if opcode not in _KNOWN_OPCODES or length > size - pos - _HEADER.size:
                    what = (f'record of opcode {opcode:#04x} claims {length} bytes, '
                            f'{size - pos - _HEADER.size} remain in the file')
                    later = [o for o in self._chunk_offsets if o > pos]
                    if later:
                        self._damage(pos, what + f'; resuming at the next indexed chunk '
                                     f'(byte {later[0]})')
                        pos = later[0]
                        fh.seek(pos)
                        continue
                    self._damage(pos, what + ': the file is cut or corrupt here; '
                                 f'the last {size - pos} bytes are not read')
                    break
                body = fh.read(length)
                start, pos = pos, pos + _HEADER.size + length
                if opcode == _OP_MESSAGE_INDEX and self._chunk is not None:
                    try:
                        index = MessageIndex.read(ReadDataStream(BytesIO(body)))
                        self._chunk.indexed[index.channel_id] = len(index.records)
                    except self._errors:
                        pass    # the count stays an estimate
                    continue
                self._close_chunk()
                if opcode == _OP_CHUNK:
                    yield from self._chunk_messages(start, body)
                elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
                    try:
                        self._register(opcode, ReadDataStream(BytesIO(body)))
                    except self._errors as err:
                        self._damage(start, f'corrupt schema/channel record ({_why(err)})')
                elif opcode == _OP_MESSAGE:
                    self.verified = False
                    try:
                        item = self._message(Message.read(ReadDataStream(BytesIO(body)),
                                                          length))
                    except self._errors as err:
                        item = None
                        self._damage(start, f'corrupt message record ({_why(err)})', lost=1)
                    if item is not None:
                        rep.messages += 1
                        yield item
                elif opcode == _OP_FOOTER:
                    rep.complete = True
                    break
            self._close_chunk()


def _why(err: BaseException) -> str:
    """Return the message of ``err``, or its class name when it has none (``EndOfFile()``)."""
    return str(err) or type(err).__name__


def _plural(n: int, word: str) -> str:
    return f'{n} {word}' + ('' if n == 1 else 's')


def _remaining(stream, at: int, size: int) -> bytes:
    """Return the bytes of a chunk stream from ``at`` on (``b''`` when unknown)."""
    raw = getattr(stream, '_stream', None)
    if not isinstance(raw, BytesIO):
        return b''
    return raw.getvalue()[at:size]


def _count_records(data: bytes, opcode: int) -> int:
    """Count the records of ``opcode`` that frame cleanly in ``data`` (an estimate)."""
    pos, n, size = 0, 0, len(data)
    while pos + _HEADER.size <= size:
        op, length = _HEADER.unpack_from(data, pos)
        if length > size - pos - _HEADER.size:
            break
        n += op == opcode
        pos += _HEADER.size + length
    return n


def enable_chunk_crcs(storage) -> bool:
    """
    Make a rosbags MCAP storage write the CRC-32 of each chunk's records.

    ``storage`` is the ``McapWriter`` of an open rosbags ``Writer``
    (``writer.storage``).  Its ``close_chunk`` writes the chunk record with a
    zero CRC ("not computed"); the wrapper computes the CRC of the chunk's
    uncompressed records first and writes it into the record's
    ``uncompressed_crc`` field once the record is in the file.  Returns
    whether the storage has the attributes this needs (else nothing changes).
    """
    if not all(hasattr(storage, a) for a in ('close_chunk', 'chunk', 'bio')):
        return False
    close = storage.close_chunk

    def close_chunk() -> None:
        with storage.chunk.bio.getbuffer() as records:
            crc = zlib.crc32(records)
        start = storage.bio.tell()
        close()
        end = storage.bio.tell()
        storage.bio.seek(start + _CHUNK_CRC_OFFSET)
        storage.bio.write(struct.pack('<I', crc))
        storage.bio.seek(end)

    storage.close_chunk = close_chunk
    return True
