import random

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gripdrive.protocol import (
    BadCrc,
    Decoder,
    Encoder,
    Kind,
    OutOfRange,
    ProtocolError,
    RepeatedCounter,
    UnknownId,
    WrongDlc,
    WrongSequence,
    crc8_j1850,
    pack,
)
from gripdrive.protocol.dbc import SHIPPED, dbc_text
from gripdrive.protocol.fuzz import random_values
from gripdrive.protocol.schema import FROM_HOST


def role_for(kind):
    return "device" if kind in FROM_HOST else "host"


valid_values = random_values


def test_crc_check_value():
    assert crc8_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize("kind", list(Kind))
def test_every_kind_round_trips(kind):
    rng = random.Random(kind.value)
    enc, dec = Encoder(3), Decoder(3, role_for(kind))
    for _ in range(200):
        values = valid_values(kind, rng)
        can_id, data = enc.encode(kind, **values)
        frame = dec.decode(can_id, data)
        assert frame is not None and frame.kind is kind and dict(frame.values) == values
    assert dec.accepted == 200 and not dec.rejects


def test_the_shipped_dbc_is_the_generated_one():
    assert SHIPPED.read_text() == dbc_text(1)


def test_cantools_decodes_every_codec_frame_to_the_same_values():
    db = cantools.database.load_string(dbc_text(1), "dbc")
    rng = random.Random(1)
    for kind in Kind:
        enc = Encoder(1)
        for _ in range(100):
            values = valid_values(kind, rng)
            can_id, data = enc.encode(kind, **values)
            decoded = db.decode_message(can_id, data, decode_choices=False)
            assert {k: decoded[k] for k in values} == values
            assert decoded["crc"] == data[7] and decoded["counter"] == data[0] & 0xF


def test_each_reject_reason_is_typed_and_counted():
    enc, dec = Encoder(1), Decoder(1, "device")
    can_id, data = enc.encode(Kind.COMMAND, seq=1, opcode=2, arg=1)
    dec.decode(can_id, data)
    cases = [
        (WrongDlc, lambda: dec.decode(can_id, data[:7])),
        (UnknownId, lambda: dec.decode(0x555, data)),
        (BadCrc, lambda: dec.decode(can_id, data[:7] + bytes([data[7] ^ 1]))),
        (RepeatedCounter, lambda: dec.decode(can_id, data)),
    ]
    for exc, call in cases:
        with pytest.raises(exc):
            call()
    _, skip = pack(Kind.COMMAND, 1, 9, {"seq": 2, "opcode": 2, "arg": 1})
    with pytest.raises(WrongSequence):
        dec.decode(can_id, skip)
    _, bad = pack(Kind.COMMAND, 1, 10, {"seq": 3, "opcode": 1, "arg": 0})
    bad_body = bytearray(bad)
    bad_body[2] = 99  # unknown opcode
    from gripdrive.protocol.codec import frame_crc

    bad_body[7] = frame_crc(can_id, bytes(bad_body))
    with pytest.raises(OutOfRange):
        dec.decode(can_id, bytes(bad_body))
    assert dict(dec.rejects) == {"dlc": 1, "unknown_id": 1, "crc": 1, "repeated": 1, "wrong_sequence": 1,
                                 "out_of_range": 1}


def test_frames_for_other_nodes_or_directions_are_ignored_not_rejected():
    dec = Decoder(1, "host")
    can_id, data = Encoder(2).encode(Kind.STATUS, position=1)
    assert dec.decode(can_id, data) is None
    can_id, data = Encoder(1).encode(Kind.COMMAND, seq=1, opcode=5)
    assert dec.decode(can_id, data) is None
    assert not dec.rejects


def test_out_of_range_positions_and_grips_are_refused_against_the_hands_limits():
    from gripdrive.protocol import Limits

    dec = Decoder(1, "host", Limits(n_grips=4, positions=5))
    can_id, data = Encoder(1).encode(Kind.STATUS, position=6)
    with pytest.raises(OutOfRange):
        dec.decode(can_id, data)
    can_id, data = Encoder(1).encode(Kind.STATUS, grip=4, state=1)
    with pytest.raises(OutOfRange):
        dec.decode(can_id, data)


def test_counter_resynchronises_after_a_jump():
    enc, dec = Encoder(1), Decoder(1, "host")
    frames = [enc.encode(Kind.HEARTBEAT, state=2) for _ in range(12)]
    dec.decode(*frames[0])
    with pytest.raises(WrongSequence):
        dec.decode(*frames[8])
    assert dec.decode(*frames[9]) is not None


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), mutation_rate=st.floats(0.0, 1.0))
def test_fuzz_no_uncaught_exception_and_every_reject_counted(seed, mutation_rate):
    """100 examples × 1,000 frames = 100,000 frames (valid, mutated and random) through both ends."""
    from gripdrive.protocol.fuzz import frames

    decoders = [Decoder(1, "host"), Decoder(1, "device")]
    stream = list(frames(seed, 1000, mutation_rate))
    for dec in decoders:
        ignored = 0
        for can_id, data in stream:
            try:
                if dec.decode(can_id, data) is None:
                    ignored += 1
            except ProtocolError:
                pass
        assert dec.accepted + sum(dec.rejects.values()) + ignored == len(stream)
        assert set(dec.rejects) <= {"dlc", "unknown_id", "crc", "repeated", "wrong_sequence", "out_of_range",
                                    "frame_type"}
