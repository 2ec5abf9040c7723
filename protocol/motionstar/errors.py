"""`ProtocolError`: bytes that cannot be a MotionStar packet, naming where and which field."""

from __future__ import annotations


class ProtocolError(ValueError):
    """Malformed MotionStar bytes; `offset` is the stream (or body) offset, `field` the field."""

    def __init__(self, message: str, *, offset: int = 0, field: str = "") -> None:
        super().__init__(f"{message} (offset {offset}, field {field!r})" if field else message)
        self.offset = offset
        self.field = field
