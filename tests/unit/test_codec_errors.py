"""Malformed frames are rejected with ProtocolError, never anything else."""

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from wamctl.bus.events import decode_error_frame
from wamctl.errors import ProtocolError, WamError
from wamctl.puck import codec, ids


@pytest.mark.parametrize(
    ("data", "why"),
    [
        ("85 00 02", "DLC"),
        ("85 00 02 00 00", "DLC"),
        ("85 00 02 00 00 00 00", "DLC"),
        ("05 00 02 00", "bit 7"),
        ("86 00 02 00", "property 6"),
        ("85 01 02 00", "byte 1"),
        ("", "DLC"),
    ],
)
def test_malformed_reply_rejected(data, why):
    with pytest.raises(ProtocolError, match=why):
        codec.decode_reply(bytes.fromhex(data), 5)


@pytest.mark.parametrize("n", [0, 1, 2, 4, 5, 7, 8])
def test_position_bad_dlc(n):
    with pytest.raises(ProtocolError, match="DLC"):
        codec.decode_position(bytes(n))


def test_torque_bad_header_and_length():
    with pytest.raises(ProtocolError, match="0xAA"):
        codec.unpack_torques(
            bytes.fromhex("FB 00 00 00 00 00 00 00")
        )  # libbarrett's hand bug, spec §6.7
    with pytest.raises(ProtocolError, match="DLC"):
        codec.unpack_torques(bytes.fromhex("AA 00"))
    with pytest.raises(ProtocolError, match="at most 4"):
        codec.pack_torques([0] * 5)


def test_encode_range_checks():
    with pytest.raises(ProtocolError):
        codec.encode_get(128)
    with pytest.raises(ProtocolError):
        codec.encode_set(5, 1 << 32)
    with pytest.raises(ProtocolError):
        codec.encode_set(5, 70000, width=16)
    with pytest.raises(ProtocolError):
        codec.encode_set(5, 1, width=8)
    with pytest.raises(ProtocolError):
        codec.encode_position(1 << 21)
    with pytest.raises(ProtocolError):
        codec.encode_set(5, 1.5)  # type: ignore[arg-type]
    with pytest.raises(ProtocolError):
        ids.can_id(0, 32)
    with pytest.raises(ProtocolError):
        ids.can_id(0, 0)  # node 0 is the host: nothing listens there
    with pytest.raises(ProtocolError):
        ids.split_id(0x800)


def test_protocol_error_is_a_value_error_and_wam_error():
    with pytest.raises(ValueError):
        codec.decode_reply(b"", 1)
    assert issubclass(ProtocolError, WamError)


DECODERS = [
    lambda d: codec.decode_reply(d, d[0] & 0x7F if d else 0),
    lambda d: codec.decode_reply(d, 5),
    codec.decode_set,
    codec.decode_get,
    codec.decode_position,
    codec.unpack_torques,
    codec.decode_ft_force,
    codec.decode_ft_torque,
    codec.decode_ft_accel,
    codec.decode_tactile_frame,
]


def test_random_frames_only_raise_typed_errors():
    """10⁵ random frames through every decode path: a value or ProtocolError, nothing else."""
    rng = np.random.default_rng(1234)
    lengths = rng.integers(0, 9, size=100_000)
    payload = rng.integers(0, 256, size=(100_000, 8), dtype=np.uint8)
    ok = errors = 0
    for n, row in zip(lengths, payload, strict=True):
        data = bytes(row[:n])
        for decode in DECODERS:
            try:
                decode(data)
                ok += 1
            except ProtocolError:
                errors += 1
        ids.split_id(int(rng.integers(0, 0x800)))
    assert ok > 0 and errors > 0


@given(st.binary(max_size=8), st.integers(0, 0x7FF), st.booleans())
def test_error_frames_and_random_ids_decode_without_exceptions(data, aid, err):
    msg = can.Message(arbitration_id=aid, data=data, is_error_frame=err, is_extended_id=False)
    events = decode_error_frame(msg)
    assert (len(events) > 0) == err
