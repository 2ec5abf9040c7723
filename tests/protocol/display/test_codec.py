"""Display protocol: round trips, exact wire layout, every malformed input a protocol error."""

from __future__ import annotations

import math
import struct

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from protocol.display import (
    MAX_DEPTH,
    MAX_MESSAGE_BYTES,
    MESSAGE_TYPES,
    Control,
    DecodeStats,
    DisplayProtocolError,
    Error,
    ErrorCode,
    Frame,
    Head,
    Hello,
    Mesh,
    ObjectUpdate,
    Stats,
    Status,
    Swap,
    ViewState,
    Welcome,
    decode,
    encode,
    error_for,
    type_of,
)
from protocol.display.messages import Record

# ----------------------------------------------------------------------------- helpers


def same(a, b) -> bool:
    """Deep equality of decoded values: arrays by dtype, shape and bits."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, Record):
        return type(a) is type(b) and all(same(getattr(a, k), getattr(b, k)) for k in a.FIELDS)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return a == b and type(a) is type(b)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
names = st.text(max_size=20)
short = st.text(min_size=1, max_size=12)


def vec(n: int):
    return hnp.arrays(np.float64, (n,), elements=finite)


def mat(r: int, c: int):
    return hnp.arrays(np.float64, (r, c), elements=finite)


def float_rows(n: int, cols: int = 3):
    return st.sampled_from([np.float16, np.float32, np.float64]).flatmap(
        lambda dt: hnp.arrays(dt, (n, cols), elements=st.floats(-100, 100, width=16))
    )


@st.composite
def meshes(draw):
    n = draw(st.integers(1, 30))
    k = draw(st.integers(1, 4))
    m = draw(st.integers(0, 30))
    dt = draw(st.sampled_from([np.uint16, np.uint32, np.int32, np.int64]))
    cells = draw(hnp.arrays(dt, (m, k), elements=st.integers(0, n - 1)))
    colors = draw(st.none() | hnp.arrays(np.uint8, (n, draw(st.sampled_from([3, 4])))))
    scalars = draw(st.dictionaries(short, hnp.arrays(np.float32, (n,),
                                                       elements=st.floats(-1, 1, width=32)),
                                   max_size=3))
    return Mesh(
        object_id=draw(short), revision=draw(st.integers(0, 2**40)), cells=cells,
        positions=draw(float_rows(n)), normals=draw(st.none() | float_rows(n)), colors=colors,
        scalars=scalars, name=draw(names),
    )


@st.composite
def object_updates(draw):
    n = draw(st.integers(0, 20))
    with_positions = draw(st.booleans())
    return ObjectUpdate(
        object_id=draw(short), revision=draw(st.integers(0, 1000)),
        positions=draw(float_rows(n)) if with_positions else None,
        normals=draw(st.none() | float_rows(n)) if with_positions else None,
        transform=draw(st.none() | mat(4, 4)),
        draw_mode=draw(st.sampled_from(["solid", "wireframe", "points"])),
        coloring=draw(st.sampled_from(["lighting", "scalar"])), visible=draw(st.booleans()),
    )


@st.composite
def frames(draw):
    return Frame(
        frame_id=draw(st.integers(0, 2**62)), sensor_time=draw(finite), sent_time=draw(finite),
        head=Head(draw(vec(3)), draw(vec(4))),
        view=ViewState(draw(st.sampled_from(["projection", "slice"])), draw(mat(4, 4)),
                       draw(vec(4)), draw(finite), draw(mat(3, 3)), draw(st.floats(0, 10))),
        eyes=draw(st.dictionaries(st.sampled_from(["left", "right"]), vec(3))),
        objects=draw(st.lists(object_updates(), max_size=3)),
        tracking=draw(st.sampled_from(["ok", "lost"])),
    )


messages = st.one_of(
    st.builds(Hello, client=names, role=st.sampled_from(["display", "control", "monitor"]),
              wall=st.none() | names, eye=st.sampled_from(["mono", "left", "right", "stereo"]),
              capabilities=st.lists(short, max_size=4), token=st.none() | names),
    st.builds(Welcome, server_version=short, client_id=st.integers(0, 2**32),
              role=st.just("display"), tracker_rate_hz=st.floats(0, 1000), sync=st.booleans(),
              room=st.dictionaries(short, st.integers(-(2**63), 2**63 - 1) | names
                                   | st.lists(finite, max_size=3))),
    meshes(),
    frames(),
    st.builds(Stats, frame_id=st.integers(0, 2**62), presented=st.booleans(),
              latency_ms=st.none() | st.floats(0, 1e3), dropped=st.integers(0, 100)),
    st.builds(Swap, frame_id=st.integers(0, 2**62), members=st.integers(0, 64)),
    st.builds(Control, token=st.none() | names, mode=st.none() | st.sampled_from(["slice"]),
              rotation6=st.none() | vec(6), translation=st.none() | vec(4),
              scale=st.none() | st.floats(0.01, 100), draw_mode=st.none() | short),
    st.builds(Status, time=finite, clients=st.integers(0, 100),
              latency_p99_ms=st.none() | st.floats(0, 1e3)),
    st.builds(Error, code=st.sampled_from(sorted(ErrorCode.ALL)), message=names),
)


def valid_bytes() -> bytes:
    mesh = Mesh("tess", 3, np.array([[0, 1, 2], [1, 2, 3]], np.uint32),
                np.arange(12, dtype=np.float32).reshape(4, 3))
    return encode(mesh)


def expect_error(data, code: str | None = None) -> DisplayProtocolError:
    with pytest.raises(DisplayProtocolError) as exc:
        decode(data)
    assert exc.value.code in ErrorCode.ALL
    if code is not None:
        assert exc.value.code == code, exc.value
    return exc.value


def raw(body: dict) -> bytes:
    return msgpack.packb(body, use_bin_type=True)


# ----------------------------------------------------------------------------- round trips


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages)
def test_every_message_round_trips(message):
    data = encode(message)
    back = decode(data)
    assert same(message, back)
    assert encode(back) == data


def test_array_is_raw_little_endian_with_dtype_and_shape():
    obj = ObjectUpdate("a", 0, positions=np.array([[1.0, -2.0, 0.5]], dtype=np.float32))
    wire = msgpack.unpackb(encode(Frame(0, 0.0, 0.0, Head(np.zeros(3), np.array([1.0, 0, 0, 0])),
                                        ViewState("projection", np.eye(4), np.zeros(4)),
                                        objects=[obj])))
    arr = wire["objects"][0]["positions"]
    assert arr["dtype"] == "float32" and arr["shape"] == [1, 3]
    assert arr["data"] == struct.pack("<3f", 1.0, -2.0, 0.5)
    assert wire["type"] == "frame" and wire["view"]["frame4"][3] == [0.0, 0.0, 0.0, 1.0]


def test_big_endian_input_goes_out_little_endian():
    big = np.array([[1.0, 2.0, 3.0]], dtype=">f8")
    out = decode(encode(Mesh("m", 0, np.zeros((0, 3), np.uint32), big)))
    assert out.positions.dtype == np.dtype("<f8")
    assert out.positions.tolist() == [[1.0, 2.0, 3.0]]


def test_unknown_type_and_fields_are_ignored_and_counted():
    stats = DecodeStats()
    assert decode(raw({"type": "teleport", "x": 1}), stats) is None
    body = {"type": "swap", "frame_id": 7, "colour": "red", "future": {"a": [1, 2]}}
    out = decode(raw(body), stats)
    assert isinstance(out, Swap) and out.frame_id == 7
    assert (stats.unknown_types, stats.unknown_fields, stats.decoded) == (1, 2, 1)


def test_all_message_types_are_listed_in_the_docs():
    import protocol.display as pd

    doc = pd.__doc__
    from pathlib import Path

    md = (Path(__file__).resolve().parents[3] / "docs" / "display-protocol.md").read_text()
    for name, cls in MESSAGE_TYPES.items():
        assert f"\n{name} " in doc
        assert f"`{name}`" in md
        for field_name in cls.FIELDS:
            assert field_name in doc and field_name in md, (name, field_name)


# ----------------------------------------------------------------------------- malformed input


def test_every_truncation_of_a_valid_message_is_a_protocol_error():
    data = valid_bytes()
    for cut in range(len(data)):
        expect_error(data[:cut])


def test_shape_and_buffer_length_must_agree():
    body = msgpack.unpackb(valid_bytes())
    body["positions"]["shape"] = [5, 3]
    assert "expected" in str(expect_error(raw(body), ErrorCode.BAD_ARRAY))
    body["positions"]["shape"] = [4, 3]
    body["positions"]["dtype"] = "float64"  # same bytes, read as half as many values
    expect_error(raw(body), ErrorCode.BAD_ARRAY)


def test_huge_declared_shape_is_refused_without_allocating():
    body = msgpack.unpackb(valid_bytes())
    body["positions"]["shape"] = [2**31, 3]
    expect_error(raw(body), ErrorCode.BAD_ARRAY)
    body["positions"]["shape"] = [2**62, 3]
    expect_error(raw(body), ErrorCode.BAD_ARRAY)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("dtype", "complex128"),
        ("dtype", "object"),
        ("dtype", 3),
        ("shape", "4,3"),
        ("shape", [4, -3]),
        ("shape", [4, 3.0]),
        ("shape", [1, 1, 1, 1, 12]),
        ("data", "not bytes"),
    ],
)
def test_bad_array_descriptions(field, value):
    body = msgpack.unpackb(valid_bytes())
    body["positions"][field] = value
    expect_error(raw(body), ErrorCode.BAD_ARRAY)


def test_wrong_column_count_and_index_out_of_range():
    body = msgpack.unpackb(valid_bytes())
    body["positions"]["shape"] = [3, 4]
    expect_error(raw(body), ErrorCode.BAD_ARRAY)
    body = msgpack.unpackb(valid_bytes())
    body["cells"]["data"] = struct.pack("<6I", 0, 1, 2, 1, 2, 4)
    expect_error(raw(body), ErrorCode.BAD_ARRAY)


def test_attribute_rows_must_match_positions():
    body = msgpack.unpackb(valid_bytes())
    body["normals"] = {"dtype": "float32", "shape": [3, 3], "data": bytes(36)}
    expect_error(raw(body), ErrorCode.BAD_ARRAY)


@pytest.mark.parametrize(
    "body",
    [
        {"type": "swap"},
        {"type": "hello"},
    ],
)
def test_missing_fields(body):
    expect_error(raw(body), ErrorCode.MISSING_FIELD)


@pytest.mark.parametrize(
    "body",
    [
        {"type": "swap", "frame_id": "7"},
        {"type": "swap", "frame_id": None},
        {"type": "swap", "frame_id": True},
        {"type": "swap", "frame_id": -1},
        {"type": "swap", "frame_id": 1.5},
        {"type": "stats", "frame_id": 1, "latency_ms": math.nan},
        {"type": "stats", "frame_id": 1, "latency_ms": math.inf},
        {"type": "stats", "frame_id": 1, "presented": 1},
        {"type": "hello", "client": "a", "role": "admin"},
        {"type": "hello", "client": "a", "eye": "third"},
        {"type": "hello", "client": "x" * 5000},
        {"type": "hello", "client": "a", "capabilities": "all"},
        {"type": "control", "rotation6": [0, 0, 0]},
        {"type": "control", "rotation6": [0, 0, 0, 0, 0, "a"]},
        {"type": "control", "scale": 0},
        {"type": "control", "mode": "sideways"},
        {"type": "welcome", "server_version": "1", "client_id": 1, "role": "display",
         "room": {"a": math.nan}},
        {"type": "frame", "frame_id": 1, "sensor_time": 0, "sent_time": 0, "head": [1, 2],
         "view": {}},
    ],
)
def test_wrong_field_types_and_ranges(body):
    expect_error(raw(body), ErrorCode.BAD_FIELD)


@pytest.mark.parametrize(
    ("data", "code"),
    [
        (b"", ErrorCode.BAD_MSGPACK),
        (b"\xc1", ErrorCode.BAD_MSGPACK),
        (raw({"type": "swap", "frame_id": 1}) + b"\x00", ErrorCode.BAD_MSGPACK),
        (b"\x93\x01\x02\x03", ErrorCode.NOT_A_MAP),
        (raw({"frame_id": 1}), ErrorCode.MISSING_TYPE),
        (raw({"type": 5}), ErrorCode.MISSING_TYPE),
        (b"\xa2\xff\xfe", ErrorCode.BAD_MSGPACK),
        ("a text frame", ErrorCode.NOT_BINARY),
        (b"\x91" * 5000 + b"\xc0", ErrorCode.TOO_DEEP),
        (b"\xdd\xff\xff\xff\xff", ErrorCode.BAD_MSGPACK),  # claims 4 G items, has none
    ],
)
def test_bad_bytes(data, code):
    expect_error(data, code)


def test_nesting_past_the_limit_inside_a_map():
    nested: object = 1
    for _ in range(MAX_DEPTH + 2):
        nested = {"n": nested}
    expect_error(raw({"type": "welcome", "room": nested}), ErrorCode.TOO_DEEP)
    # Depth is checked even inside fields the receiver does not know.
    expect_error(raw({"type": "swap", "frame_id": 1, "future": nested}), ErrorCode.TOO_DEEP)


def test_size_cap_both_ways():
    expect_error(b"\x80" + bytes(MAX_MESSAGE_BYTES), ErrorCode.TOO_LARGE)
    n = MAX_MESSAGE_BYTES // 12 + 1
    with pytest.raises(DisplayProtocolError) as exc:
        encode(Mesh("big", 0, np.zeros((0, 3), np.uint32), np.zeros((n, 3), np.float32)))
    assert exc.value.code == ErrorCode.TOO_LARGE


def test_encode_refuses_values_the_wire_cannot_carry():
    with pytest.raises(DisplayProtocolError):
        encode(Mesh("m", 0, np.zeros((1, 3), np.uint32), np.zeros((2, 3), np.complex64)))
    with pytest.raises(DisplayProtocolError):
        encode(Head(np.zeros(3), np.zeros(4)))  # a part, not a message
    with pytest.raises(DisplayProtocolError):
        encode(Frame(0, 0, 0, Head(np.zeros(2), np.zeros(4)),
                     ViewState("projection", np.eye(4), np.zeros(4))))


def test_error_reply_names_the_code_and_the_offending_type():
    data = raw({"type": "swap", "frame_id": "x"})
    exc = expect_error(data)
    reply = decode(error_for(exc, type_of(data)))
    assert isinstance(reply, Error)
    assert (reply.code, reply.ref_type) == (ErrorCode.BAD_FIELD, "swap")
    assert "frame_id" in reply.message
    assert type_of(b"\xc1") is None


# ----------------------------------------------------------------------------- fuzzing

plain = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=16),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=4),
    max_leaves=20,
)


def decode_or_protocol_error(data) -> None:
    try:
        decode(data)
    except DisplayProtocolError as exc:
        assert exc.code in ErrorCode.ALL and exc.code != ErrorCode.INTERNAL, exc


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_never_raise_anything_else(data):
    decode_or_protocol_error(data)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(MESSAGE_TYPES)), st.dictionaries(st.text(max_size=12), plain,
                                                               max_size=6))
def test_random_maps_of_every_type_never_raise_anything_else(type_name, body):
    body["type"] = type_name
    decode_or_protocol_error(msgpack.packb(body, use_bin_type=True))


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, (*prefix, i))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages, st.data())
def test_one_mutated_field_of_a_valid_message_never_raises_anything_else(message, data):
    body = msgpack.unpackb(encode(message), raw=False)
    paths = [p for p in _paths(body) if p and p != ("type",)]
    if not paths:
        return
    path = data.draw(st.sampled_from(paths))
    target = body
    for step in path[:-1]:
        target = target[step]
    target[path[-1]] = data.draw(plain)
    decode_or_protocol_error(msgpack.packb(body, use_bin_type=True))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages, st.data())
def test_flipped_bytes_of_a_valid_message_never_raise_anything_else(message, data):
    buf = bytearray(encode(message))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(buf) - 1))
        buf[i] = data.draw(st.integers(0, 255))
    decode_or_protocol_error(bytes(buf))
