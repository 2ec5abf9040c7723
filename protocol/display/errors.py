"""`DisplayProtocolError` and its error codes: the only exception the display codec raises."""

from __future__ import annotations


class ErrorCode:
    """The `code` strings an `error` message carries (and `DisplayProtocolError.code` holds)."""

    TOO_LARGE = "too_large"  # the message exceeds MAX_MESSAGE_BYTES
    NOT_BINARY = "not_binary"  # a websocket text frame, or not bytes at all
    BAD_MSGPACK = "bad_msgpack"  # not decodable as one msgpack value (truncated, bad bytes, extra)
    TOO_DEEP = "too_deep"  # nesting deeper than MAX_DEPTH
    NOT_A_MAP = "not_a_map"  # the top-level value is not a map
    MISSING_TYPE = "missing_type"  # no "type" key, or it is not a string
    MISSING_FIELD = "missing_field"  # a required field is absent
    BAD_FIELD = "bad_field"  # a field of the wrong type, range or length
    BAD_ARRAY = "bad_array"  # an array with a bad dtype, shape, size or buffer length
    UNAUTHORIZED = "unauthorized"  # control without a valid token (or from a non-loopback peer)
    UNEXPECTED = "unexpected"  # a valid message that this peer may not send now (e.g. no hello)
    INTERNAL = "internal"  # the receiver failed on a valid message; its log says why
    UNKNOWN_OBJECT = "unknown_object"  # control names an object the server does not have
    OBJECT_REFUSED = "object_refused"  # a file object outside the data folder, not a file, ...
    OBJECT_UNREADABLE = "object_unreadable"  # a file object that is no readable 4D mesh
    RATE_LIMITED = "rate_limited"  # control messages faster than the server takes them

    ALL = frozenset(
        {
            TOO_LARGE,
            NOT_BINARY,
            BAD_MSGPACK,
            TOO_DEEP,
            NOT_A_MAP,
            MISSING_TYPE,
            MISSING_FIELD,
            BAD_FIELD,
            BAD_ARRAY,
            UNAUTHORIZED,
            UNEXPECTED,
            INTERNAL,
            UNKNOWN_OBJECT,
            OBJECT_REFUSED,
            OBJECT_UNREADABLE,
            RATE_LIMITED,
        }
    )


class DisplayProtocolError(ValueError):
    """A display-protocol message that cannot be decoded or encoded; `code` is an ErrorCode."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.detail = message
