"""Random bytes into every decoder: a value or ProtocolError, nothing else."""

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.motionstar import (
    ProtocolError,
    decode_bird_status,
    decode_header,
    decode_records,
    decode_system_status,
    record_values,
)
from protocol.motionstar.header import Header
from protocol.motionstar.stream import validate_body


@settings(deadline=None, max_examples=400)
@given(st.binary(max_size=200))
def test_decoders_raise_only_protocol_error(data):
    for decode in (decode_header, decode_system_status, decode_bird_status):
        try:
            decode(data)
        except ProtocolError:
            pass
    try:
        for rec in decode_records(data):
            try:
                record_values(rec)
            except ProtocolError:
                assert rec.format in (14, 15)
    except ProtocolError:
        pass


@settings(deadline=None, max_examples=200)
@given(st.integers(0, 255), st.integers(0, 120), st.binary(max_size=120))
def test_validate_body_raises_only_protocol_error(code, xtype, body):
    try:
        validate_body(Header(1, code, xtype, len(body)), body)
    except ProtocolError:
        pass
