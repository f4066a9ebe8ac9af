"""The shared-memory ring between the control process and the writer process (both sides).

One mapping holds a small ring header and ``n_slots`` fixed-size *blocks*. The control side
(:class:`~wamctl.record.writer.RecordingWriter`) fills the block at ``write_index % n_slots``,
writes its counts into the block header and then advances ``write_index``; the writer process
consumes blocks up to ``write_index``, writes and flushes them, and only then advances
``read_index`` (so a block the control side sees as released is on disk). One producer, one
consumer, each index written by one side only: aligned 8-byte stores, no lock across
processes. The control side never waits: when ``write_index - read_index == n_slots`` the ring
is full and samples are dropped and counted.

Block layout (every section 8-byte aligned, numpy views built by :meth:`Layout.views`)::

    header     uint64 (16,)         counts, cumulative drops (see the H_* indices)
    ticks      t (B,) q dq tau (B, n) position (B, 3) quaternion (B, 4)    float64
    hand       t (H,) position (H, 4) strain (H, 3)                         float64
    can        t (C,) float64, id (C,) uint32, meta (C,) uint8 (dlc | 0x80 if tx),
               data (C,) uint64 (payload bytes little-endian)
    tracker    rows (O, 9) float64: t, object index, x y z qx qy qz qw
    text       uint8 (X,): JSON lines ``[kind, t, payload]`` for the rare records
               (MP switches, events, tracker object names)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["DROP_KINDS", "Layout"]

# ring header (uint64 words at the start of the mapping)
R_WRITE = 0  # blocks handed off by the control side (monotonic)
R_READ = 1  # blocks written and flushed by the writer process (monotonic)
R_TICKS_FLUSHED = 2  # tick samples written and flushed so far
R_WRITER_PID = 3
RING_HEADER_WORDS = 8

# block header words
H_TICKS = 0
H_HAND = 1
H_CAN = 2
H_TRACKER = 3
H_TEXT = 4
H_DROPS = 5  # cumulative drops per kind follow, in DROP_KINDS order
BLOCK_HEADER_WORDS = 16

#: Kinds of records whose drops are counted (the keys of ``dropped``).
DROP_KINDS = ("tick", "hand", "can", "mp", "event", "tracker")

TX_FLAG = 0x80


def _align(n: int) -> int:
    return (n + 7) & ~7


@dataclass(frozen=True)
class Layout:
    """Sizes of one block and of the ring (the same numbers on both sides).

    Parameters
    ----------
    n_dof : int
        Joints per tick sample.
    n_slots : int
        Blocks in the ring.
    ticks, hand, can, tracker : int
        Rows per block of each kind.
    text : int
        Bytes per block for the rare JSON records.
    """

    n_dof: int = 7
    n_slots: int = 256
    ticks: int = 32
    hand: int = 32
    can: int = 512
    tracker: int = 64
    text: int = 4096

    def to_dict(self) -> dict[str, int]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Layout:
        return cls(**{k: int(v) for k, v in d.items()})

    def _sections(self) -> list[tuple[str, Any, tuple[int, ...]]]:
        n = self.n_dof
        f8, u8, u4, u1 = np.float64, np.uint64, np.uint32, np.uint8
        B, H, C, O = self.ticks, self.hand, self.can, self.tracker
        return [
            ("header", u8, (BLOCK_HEADER_WORDS,)),
            ("tt", f8, (B,)), ("tq", f8, (B, n)), ("tdq", f8, (B, n)), ("ttau", f8, (B, n)),
            ("tpos", f8, (B, 3)), ("tquat", f8, (B, 4)),
            ("ht", f8, (H,)), ("hpos", f8, (H, 4)), ("hstrain", f8, (H, 3)),
            ("ct", f8, (C,)), ("cdata", u8, (C,)), ("cid", u4, (C,)), ("cmeta", u1, (C,)),
            ("orows", f8, (O, 9)),
            ("text", u1, (self.text,)),
        ]

    @property
    def block_bytes(self) -> int:
        total = 0
        for _, dt, shape in self._sections():
            total += _align(int(np.prod(shape)) * np.dtype(dt).itemsize)
        return total

    @property
    def ring_header_bytes(self) -> int:
        return RING_HEADER_WORDS * 8

    @property
    def total_bytes(self) -> int:
        return self.ring_header_bytes + self.n_slots * self.block_bytes

    def ring_header(self, buf) -> np.ndarray:
        """The ring header words, shape (RING_HEADER_WORDS,) uint64, a view of ``buf``."""
        return np.frombuffer(buf, dtype=np.uint64, count=RING_HEADER_WORDS, offset=0)

    def views(self, buf, slot: int) -> dict[str, np.ndarray]:
        """Numpy views of block ``slot`` in ``buf`` (name → array, see the module docstring)."""
        off = self.ring_header_bytes + slot * self.block_bytes
        out = {}
        for name, dt, shape in self._sections():
            count = int(np.prod(shape))
            out[name] = np.frombuffer(buf, dtype=dt, count=count, offset=off).reshape(shape)
            off += _align(count * np.dtype(dt).itemsize)
        return out
