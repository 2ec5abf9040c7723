"""Encode messages to websocket binary payloads and decode them back, validating everything."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import msgpack

from protocol.display.errors import DisplayProtocolError, ErrorCode
from protocol.display.fields import MAX_DEPTH, MAX_LIST, MAX_MESSAGE_BYTES
from protocol.display.messages import MESSAGE_TYPES, Error, Message, Record


@dataclass
class DecodeStats:
    """What a decoder saw: messages decoded, ignored (unknown) and rejected, by error code."""

    decoded: int = 0
    unknown_types: int = 0
    unknown_fields: int = 0
    errors: dict[str, int] = field(default_factory=dict)

    @property
    def rejected(self) -> int:
        """Messages that raised DisplayProtocolError."""
        return sum(self.errors.values())


def encode(message: Record, max_bytes: int = MAX_MESSAGE_BYTES) -> bytes:
    """The websocket binary payload of `message`; DisplayProtocolError if invalid or too large."""
    type_name = getattr(type(message), "TYPE", None)
    if type_name not in MESSAGE_TYPES:
        raise DisplayProtocolError(ErrorCode.BAD_FIELD, f"{type(message).__name__} is no message")
    body = {"type": type_name}
    body.update(message.to_wire())
    try:
        data = msgpack.packb(body, use_bin_type=True)
    except (TypeError, ValueError, OverflowError) as exc:
        raise DisplayProtocolError(
            ErrorCode.BAD_FIELD, f"cannot encode {type_name}: {exc}"
        ) from exc
    if len(data) > max_bytes:
        raise DisplayProtocolError(
            ErrorCode.TOO_LARGE, f"{type_name} is {len(data)} bytes, over the {max_bytes} cap"
        )
    return data


def _depth_ok(value: Any, limit: int) -> bool:
    # Iterative so that a deep message cannot exhaust the Python stack while being checked.
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            if depth >= limit:
                return False
            stack.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            if depth >= limit:
                return False
            stack.extend((v, depth + 1) for v in item)
    return True


def unpack(data: Any, max_bytes: int = MAX_MESSAGE_BYTES) -> dict[str, Any]:
    """The top-level map of a payload, checked for size, msgpack syntax, depth and a "type"."""
    if isinstance(data, bytearray | memoryview):
        data = bytes(data)
    if not isinstance(data, bytes):
        raise DisplayProtocolError(
            ErrorCode.NOT_BINARY, f"expected a binary message, got {type(data).__name__}"
        )
    if len(data) > max_bytes:
        raise DisplayProtocolError(
            ErrorCode.TOO_LARGE, f"{len(data)} bytes, over the {max_bytes} cap"
        )
    try:
        value = msgpack.unpackb(
            data,
            raw=False,
            strict_map_key=False,
            use_list=True,
            max_str_len=max_bytes,
            max_bin_len=max_bytes,
            max_array_len=min(len(data), MAX_LIST * 16),
            max_map_len=min(len(data), MAX_LIST),
            max_ext_len=1024,
        )
    except msgpack.StackError as exc:
        raise DisplayProtocolError(ErrorCode.TOO_DEEP, "nesting too deep for msgpack") from exc
    except Exception as exc:  # noqa: BLE001 - msgpack raises many types; all mean "bad bytes"
        raise DisplayProtocolError(
            ErrorCode.BAD_MSGPACK, f"not one msgpack value: {type(exc).__name__}: {exc}"[:200]
        ) from exc
    if not isinstance(value, dict):
        raise DisplayProtocolError(
            ErrorCode.NOT_A_MAP, f"expected a map with a 'type', got {type(value).__name__}"
        )
    if not _depth_ok(value, MAX_DEPTH):
        raise DisplayProtocolError(ErrorCode.TOO_DEEP, f"nested deeper than {MAX_DEPTH}")
    type_name = value.get("type")
    if not isinstance(type_name, str):
        raise DisplayProtocolError(ErrorCode.MISSING_TYPE, "no string 'type' key")
    return value


def decode(
    data: Any, stats: DecodeStats | None = None, max_bytes: int = MAX_MESSAGE_BYTES
) -> Message | None:
    """The message in a payload, or None for an unknown type (ignored and counted in `stats`).

    Raises DisplayProtocolError, and nothing else, for anything malformed; `stats` counts it.
    """
    ctx = stats if stats is not None else DecodeStats()
    try:
        value = unpack(data, max_bytes)
        cls = MESSAGE_TYPES.get(value["type"])
        if cls is None:
            ctx.unknown_types += 1
            return None
        message = cls.from_wire(value, cls.TYPE, ctx)
    except DisplayProtocolError as exc:
        ctx.errors[exc.code] = ctx.errors.get(exc.code, 0) + 1
        raise
    except Exception as exc:  # noqa: BLE001 - a validator bug must still look like bad input
        ctx.errors[ErrorCode.INTERNAL] = ctx.errors.get(ErrorCode.INTERNAL, 0) + 1
        raise DisplayProtocolError(
            ErrorCode.INTERNAL, f"{type(exc).__name__} while decoding: {exc}"[:200]
        ) from exc
    ctx.decoded += 1
    return message  # type: ignore[return-value]


def type_of(data: Any) -> str | None:
    """The "type" of a payload if it has a readable one (for error replies), else None."""
    try:
        return str(unpack(data)["type"])[:64]
    except DisplayProtocolError:
        return None


def error_for(exc: DisplayProtocolError, ref_type: str | None = None) -> bytes:
    """The encoded `error` message answering `exc`."""
    return encode(Error(code=exc.code, message=exc.detail[:1024], ref_type=ref_type))
