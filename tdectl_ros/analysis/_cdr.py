"""
Vectorised decoding of the two high-rate message types of a tdectl bag.

ROS 2 serialises messages as classic (XCDR1) CDR: a 4-byte encapsulation
header, then the fields with each primitive aligned to its size relative to
the end of that header.  A stream of ``sensor_msgs/JointState`` or
``std_msgs/Float64MultiArray`` messages from one publisher usually has the
same byte length and the same bytes everywhere except the stamp and the
float64 payload.  :func:`decode_joint_states` and :func:`decode_multiarrays`
parse the first message of such a group once, check in one numpy comparison
that every other message matches it outside the varying regions, and read the
payload of all of them as one ``(K, n)`` view.  Messages that do not match
are returned by index so the caller can decode them one by one.
"""

from dataclasses import dataclass
import struct
from typing import List, Sequence, Tuple

import numpy as np

__all__ = ['CdrError', 'JointStateTemplate', 'MultiArrayTemplate', 'decode_joint_states',
           'decode_multiarrays', 'parse_joint_state', 'parse_multiarray']


class CdrError(ValueError):
    """A byte string is not a little-endian CDR message of the expected type."""


class _Cursor:
    """Read CDR primitives from ``buf``, aligning relative to byte 4."""

    def __init__(self, buf: bytes):
        if len(buf) < 4 or buf[0] != 0 or buf[1] != 1:
            raise CdrError('expected a little-endian CDR encapsulation header (00 01)')
        self.buf = buf
        self.pos = 4

    def align(self, size: int) -> None:
        rel = self.pos - 4
        self.pos += (-rel) % size

    def need(self, size: int) -> None:
        if self.pos + size > len(self.buf):
            raise CdrError(f'message truncated at byte {self.pos} (needs {size} more)')

    def uint32(self) -> int:
        self.align(4)
        self.need(4)
        (value,) = struct.unpack_from('<I', self.buf, self.pos)
        self.pos += 4
        return int(value)

    def string(self) -> str:
        size = self.uint32()
        self.need(size)
        raw = self.buf[self.pos:self.pos + size]
        self.pos += size
        return bytes(raw).rstrip(b'\0').decode('utf-8', 'replace')

    def float64_seq(self) -> Tuple[int, int]:
        """Skip a float64 sequence; return its (byte offset, count)."""
        count = self.uint32()
        if count == 0:           # no padding after an empty trailing sequence
            return self.pos, 0
        self.align(8)
        self.need(8 * count)
        start = self.pos
        self.pos += 8 * count
        return start, count


@dataclass(frozen=True)
class JointStateTemplate:
    """Where the fields of one serialised JointState lie (byte offsets)."""

    length: int
    names: Tuple[str, ...]
    position: Tuple[int, int]   # (offset, count)
    velocity: Tuple[int, int]
    effort: Tuple[int, int]


@dataclass(frozen=True)
class MultiArrayTemplate:
    """Where the fields of one serialised Float64MultiArray lie."""

    length: int
    labels: Tuple[str, ...]
    sizes: Tuple[int, ...]
    data: Tuple[int, int]       # (offset, count)


def parse_joint_state(buf: bytes) -> JointStateTemplate:
    """Locate the fields of a serialised ``sensor_msgs/JointState``."""
    cur = _Cursor(buf)
    cur.uint32()                # stamp.sec (int32, same width)
    cur.uint32()                # stamp.nanosec
    cur.string()                # frame_id
    names = tuple(cur.string() for _ in range(cur.uint32()))
    position = cur.float64_seq()
    velocity = cur.float64_seq()
    effort = cur.float64_seq()
    return JointStateTemplate(len(buf), names, position, velocity, effort)


def parse_multiarray(buf: bytes) -> MultiArrayTemplate:
    """Locate the fields of a serialised ``std_msgs/Float64MultiArray``."""
    cur = _Cursor(buf)
    labels: List[str] = []
    sizes: List[int] = []
    for _ in range(cur.uint32()):
        labels.append(cur.string())
        sizes.append(cur.uint32())
        cur.uint32()            # stride
    cur.uint32()                # data_offset
    data = cur.float64_seq()
    return MultiArrayTemplate(len(buf), tuple(labels), tuple(sizes), data)


def _group(raws: Sequence[bytes], length: int, fixed: np.ndarray, template: bytes):
    """Return ``(indices, (K, length) uint8 matrix)`` of messages matching ``template``."""
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    idx = np.nonzero(lengths == length)[0]
    if idx.size == len(raws):
        mat = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), length)
    else:
        picked = b''.join(raws[i] for i in idx.tolist())
        mat = np.frombuffer(picked, dtype=np.uint8).reshape(-1, length)
    ref = np.frombuffer(template, dtype=np.uint8)[fixed]
    ok = np.all(mat[:, fixed] == ref, axis=1)
    return idx[ok], mat[ok]


def _floats(mat: np.ndarray, span: Tuple[int, int]) -> np.ndarray:
    off, count = span
    block = np.ascontiguousarray(mat[:, off:off + 8 * count])
    return block.view('<f8').astype(np.float64).reshape(mat.shape[0], count)


def decode_joint_states(raws: Sequence[bytes]):
    """
    Decode serialised JointState messages that share the first one's layout.

    Returns
    -------
    template : JointStateTemplate
        The layout of ``raws[0]``.
    idx : ndarray of int
        Indices into ``raws`` of the messages decoded here.
    stamp : ndarray ``(K,)``
        ``header.stamp`` in s.
    position, velocity, effort : ndarray ``(K, count)``
        The sequences (count 0 when a field is empty).

    """
    tpl = parse_joint_state(bytes(raws[0]))
    fixed = np.ones(tpl.length, dtype=bool)
    fixed[4:12] = False
    for off, count in (tpl.position, tpl.velocity, tpl.effort):
        fixed[off:off + 8 * count] = False
    idx, mat = _group(raws, tpl.length, fixed, bytes(raws[0]))
    sec = np.ascontiguousarray(mat[:, 4:8]).view('<i4').reshape(-1).astype(np.float64)
    nsec = np.ascontiguousarray(mat[:, 8:12]).view('<u4').reshape(-1).astype(np.float64)
    return (tpl, idx, sec + 1e-9 * nsec, _floats(mat, tpl.position),
            _floats(mat, tpl.velocity), _floats(mat, tpl.effort))


def decode_multiarrays(raws: Sequence[bytes]):
    """
    Decode serialised Float64MultiArray messages sharing the first one's layout.

    Returns ``(template, idx, data)`` with ``data`` of shape ``(K, count)``.
    """
    tpl = parse_multiarray(bytes(raws[0]))
    fixed = np.ones(tpl.length, dtype=bool)
    off, count = tpl.data
    fixed[off:off + 8 * count] = False
    idx, mat = _group(raws, tpl.length, fixed, bytes(raws[0]))
    return tpl, idx, _floats(mat, tpl.data)
