"""Hypothesis strategies for MotionStar values."""

from hypothesis import strategies as st

from protocol.motionstar import FORMAT_WORDS, Format, Header, Msg, Record
from protocol.motionstar.codes import BARE_CODES

u8 = st.integers(0, 255)
u16 = st.integers(0, 0xFFFF)
s16 = st.integers(-32768, 32767)


@st.composite
def headers(draw, body_len=None):
    code = draw(st.sampled_from(list(Msg)))
    n = 0 if int(code) in BARE_CODES else (body_len if body_len is not None
                                             else draw(st.integers(0, 4096)))
    return Header(sequence=draw(u16), type=int(code), xtype=draw(st.integers(0, 120)),
                  number_bytes=n, time=draw(st.integers(0, 2**32 - 1)),
                  milliseconds=draw(st.integers(0, 999)), error_code=draw(u8),
                  error_code_extension=draw(u16))


@st.composite
def records(draw, address=None, fmt=None):
    fmt = draw(st.sampled_from([*FORMAT_WORDS, Format.FEEDTHROUGH, Format.BAD_DATA])) \
        if fmt is None else fmt
    n = FORMAT_WORDS.get(fmt) if fmt in FORMAT_WORDS else draw(st.integers(0, 15))
    words = tuple(draw(st.lists(s16, min_size=n, max_size=n)))
    buttons = draw(st.one_of(st.none(), u16))
    addr = draw(st.integers(1, 120)) if address is None else address
    return Record(addr, int(fmt), words, buttons)


@st.composite
def record_lists(draw, min_size=1, max_size=6):
    addrs = sorted(draw(st.sets(st.integers(1, 120), min_size=min_size, max_size=max_size)))
    return [draw(records(address=a)) for a in addrs]
