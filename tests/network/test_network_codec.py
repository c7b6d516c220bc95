"""Wire codec of the tracker network: messages, framing, streaming decoder."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from olearm.errors import FormatError, OlearmError
from olearm.network.codec import (
    LOCATIONS,
    MAX_FRAME_BYTES,
    NODE_OF_LOCATION,
    FrameDecoder,
    Reply,
    Request,
    RequestDecoder,
    crc16_ccitt,
    decode_reply,
    decode_request,
    encode_frame,
    parse_reply_payload,
    seq_newer,
)

ACCEL = st.integers(-2048, 2047)
SEQ = st.integers(0, 65535)


@st.composite
def replies(draw: st.DrawFn) -> Reply:
    location = draw(st.sampled_from(LOCATIONS))
    return Reply(
        "D",
        location,
        NODE_OF_LOCATION[location],
        draw(st.integers(-(2**31), 2**31 - 1)),
        draw(ACCEL),
        draw(ACCEL),
        draw(ACCEL),
        draw(SEQ),
    )


@st.composite
def requests(draw: st.DrawFn) -> Request:
    location = draw(st.sampled_from(LOCATIONS))
    return Request("D", location, NODE_OF_LOCATION[location], draw(SEQ))


GARBAGE = st.one_of(
    st.binary(max_size=200),
    st.text(alphabet="$*\r\n -0123456789ABCDEFDshoulderelbowwrist", max_size=200).map(
        lambda s: s.encode("ascii")
    ),
)


def test_crc_is_ccitt_false() -> None:
    assert crc16_ccitt(b"123456789") == 0x29B1


def test_known_frames() -> None:
    reply = Reply("D", "elbow", 2, -1234, 10, -20, 1024, 7)
    body = b"D elbow 2 -1234 10 -20 1024 7"
    assert encode_frame(reply) == b"$" + body + b"*" + b"%04X" % crc16_ccitt(body) + b"\r\n"
    assert encode_frame(Request("D", "wrist", 3, 65535)).startswith(b"$D wrist 3 65535*")


def test_plain_ascii_accepts_a_corrupted_digit_but_the_frame_does_not() -> None:
    """Why the frame has a CRC: one flipped bit in a digit is still a valid plain reply."""
    good = Reply("D", "shoulder", 1, 120, 15, -20, 1010, 4)
    plain = bytearray(good.payload().encode())
    plain[plain.index(b"120")] ^= 0x08  # '1' (0x31) -> '9' (0x39)
    wrong = parse_reply_payload(plain.decode())
    assert wrong.encoder == 920
    assert wrong == Reply("D", "shoulder", 1, 920, 15, -20, 1010, 4)

    framed = bytearray(encode_frame(good))
    framed[framed.index(b"120")] ^= 0x08
    dec = FrameDecoder()
    assert dec.feed(bytes(framed)) == []
    assert dec.rejected["crc_mismatch"] == 1
    with pytest.raises(FormatError, match="CRC mismatch") as err:
        decode_reply(bytes(framed))
    assert err.value.field == "crc"


@settings(max_examples=300, deadline=None)
@given(replies())
def test_reply_round_trip(reply: Reply) -> None:
    frame = encode_frame(reply)
    assert decode_reply(frame) == reply
    assert encode_frame(parse_reply_payload(reply.payload())) == frame
    assert len(frame) <= MAX_FRAME_BYTES
    dec = FrameDecoder()
    assert [m for b in frame for m in dec.feed(bytes([b]))] == [reply]
    assert dec.rejected_total == 0 and dec.garbage_bytes == 0


@settings(max_examples=300, deadline=None)
@given(requests())
def test_request_round_trip(request: Request) -> None:
    frame = encode_frame(request)
    assert decode_request(frame) == request
    assert RequestDecoder().feed(frame) == [request]
    assert Request.for_node(request.node, request.seq) == request


@pytest.mark.parametrize(
    ("kwargs", "field", "match"),
    [
        ({"location": "elbow", "node": 1}, "node", "does not match location 'elbow'"),
        ({"location": "knee"}, "location", "unknown location 'knee'"),
        ({"type": "X"}, "type", "unknown message type"),
        ({"node": 4}, "node", "outside 1..3"),
        ({"x": 2048}, "x", "2048 outside -2048..2047"),
        ({"z": -2049}, "z", "outside"),
        ({"y": 1.0}, "y", "must be an int, got float"),
        ({"x": True}, "x", "must be an int, got bool"),
        ({"encoder": 2**31}, "encoder", "outside"),
        ({"seq": 65536}, "seq", "outside 0..65535"),
    ],
)
def test_reply_validation_names_the_field(kwargs: dict, field: str, match: str) -> None:
    fields = {"type": "D", "location": "shoulder", "node": 1, "encoder": 0, "x": 0, "y": 0}
    fields |= {"z": 0, "seq": 0} | kwargs
    with pytest.raises(FormatError, match=match) as err:
        Reply(**fields)
    assert err.value.field == field
    assert isinstance(err.value, OlearmError)


@pytest.mark.parametrize(
    "payload",
    [
        "D shoulder 1 007 0 0 0 0",
        "D shoulder 1 -0 0 0 0 0",
        "D shoulder 1 +5 0 0 0 0",
        "D shoulder 1 5 0 0 0",
        "D  shoulder 1 5 0 0 0 0",
        "D shoulder 1 5 0 0 0 0 ",
        "D shoulder 1 5 0 0 0 -1",
        "d shoulder 1 5 0 0 0 0",
        "D wrist 1 5 0 0 0 0",
    ],
)
def test_non_canonical_or_invalid_payloads_are_rejected(payload: str) -> None:
    with pytest.raises(FormatError):
        parse_reply_payload(payload)
    body = payload.encode()
    frame = b"$" + body + b"*%04X\r\n" % crc16_ccitt(body)
    dec = FrameDecoder()
    assert dec.feed(frame) == []
    assert dec.rejected["bad_payload"] == 1


def test_rejection_reasons_and_resync() -> None:
    good = encode_frame(Reply("D", "wrist", 3, 1, 2, 3, 4, 5))
    body = b"D wrist 3 1 2 3 4 5"
    cases = {
        "crc_mismatch": b"$" + body + b"*0000\r\n",
        "bad_crc_syntax": b"$" + body + b"*00g0\r\n",
        "no_crc": b"$" + body + b"\r\n",
        "bad_terminator": b"$" + body + b"*%04X\n" % crc16_ccitt(body),
        "truncated": b"$" + body[:5],
        "overlong": b"$" + b"1" * (MAX_FRAME_BYTES + 10) + b"\r\n",
    }
    for reason, bad in cases.items():
        dec = FrameDecoder()
        assert dec.feed(b"noise" + bad + good) == [decode_reply(good)], reason
        assert dec.rejected[reason] == 1, reason
        assert dec.rejected_total == 1, reason
        assert dec.garbage_bytes >= 5


def test_reset_counts_a_partial_frame() -> None:
    dec = FrameDecoder()
    assert dec.feed(encode_frame(Reply("D", "wrist", 3, 1, 2, 3, 4, 5))[:10]) == []
    dec.reset("link_lost")
    assert dec.rejected["link_lost"] == 1
    dec.reset("link_lost")
    assert dec.rejected["link_lost"] == 1


def test_seq_newer_wraps() -> None:
    assert seq_newer(1, 0) and seq_newer(0, 65535) and seq_newer(100, 65500)
    assert not seq_newer(0, 0) and not seq_newer(0, 1) and not seq_newer(65535, 0)


@settings(max_examples=200, deadline=None)
@given(GARBAGE)
def test_garbage_never_raises_nor_yields(garbage: bytes) -> None:
    dec = FrameDecoder()
    assert dec.feed(garbage) == []
    assert dec.frames_ok == 0


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(GARBAGE, replies()), max_size=8), GARBAGE, st.data())
def test_every_frame_after_garbage_is_recovered(
    chunks: list[tuple[bytes, Reply]], tail: bytes, data: st.DataObject
) -> None:
    stream = b"".join(g + encode_frame(r) for g, r in chunks) + tail
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=6)))
    dec = FrameDecoder()
    out = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        out += dec.feed(stream[a:b])
    assert out == [r for _, r in chunks]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(replies(), st.none() | st.integers(0, 10**6)), min_size=1, max_size=8))
def test_single_bit_flips_lose_only_the_flipped_frame(
    frames: list[tuple[Reply, int | None]],
) -> None:
    stream = bytearray()
    for reply, flip in frames:
        frame = bytearray(encode_frame(reply))
        if flip is not None:
            bit = flip % (8 * len(frame))
            frame[bit // 8] ^= 1 << (bit % 8)
        stream += frame
    out = FrameDecoder().feed(bytes(stream))
    assert out == [r for r, flip in frames if flip is None]


@settings(max_examples=150, deadline=None)
@given(
    st.lists(
        st.tuples(replies(), st.lists(st.integers(0, 10**6), max_size=3, unique=True)),
        min_size=1,
        max_size=8,
    )
)
def test_multi_bit_flips_never_yield_an_unsent_reply(
    frames: list[tuple[Reply, list[int]]],
) -> None:
    stream = bytearray()
    for reply, flips in frames:
        frame = bytearray(encode_frame(reply))
        for bit in {f % (8 * len(frame)) for f in flips}:
            frame[bit // 8] ^= 1 << (bit % 8)
        stream += frame
    out = FrameDecoder().feed(bytes(stream))
    sent = [r for r, _ in frames]
    it = iter(sent)
    assert all(any(r == s for s in it) for r in out), "output is not a subsequence of sent"
    intact = [r for r, flips in frames if not flips]
    assert all(r in out for r in intact)
