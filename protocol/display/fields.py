"""Field kinds of the display protocol: each one encodes a value for msgpack and validates it back.

A kind's `decode` raises only `DisplayProtocolError`; it never trusts the sender about types,
lengths, ranges or array sizes.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from protocol.display.errors import DisplayProtocolError, ErrorCode

#: The largest message, in bytes, that either end encodes or accepts (a 10^5-triangle mesh
#: with normals is about 3 MB; the cap leaves room for 10^6 while bounding a hostile sender).
MAX_MESSAGE_BYTES = 32 * 1024 * 1024
#: The largest message a client (hello, stats, control) may send to the server.
MAX_CLIENT_MESSAGE_BYTES = 64 * 1024
#: Deepest nesting of maps and lists accepted anywhere (free-form `room` data included).
MAX_DEPTH = 16
#: Longest string, list and map accepted in a field.
MAX_STR = 4096
MAX_LIST = 4096
#: Most dimensions of an array on the wire.
MAX_NDIM = 4

#: Array dtypes the wire carries, by wire name; data is always little-endian.
DTYPES: dict[str, np.dtype] = {
    name: np.dtype(name).newbyteorder("<")
    for name in (
        "float16",
        "float32",
        "float64",
        "uint8",
        "uint16",
        "uint32",
        "int8",
        "int16",
        "int32",
        "int64",
    )
}
_WIRE_NAME = {np.dtype(name): name for name in DTYPES}

FLOATS = ("float16", "float32", "float64")
INDICES = ("uint16", "uint32", "int32", "int64")


def bad(path: str, why: str, code: str = ErrorCode.BAD_FIELD) -> DisplayProtocolError:
    """The error for field `path`, with a message that names the field and the problem."""
    return DisplayProtocolError(code, f"{path}: {why}")


class Kind:
    """How one field travels: `encode` for msgpack, `decode` to validate what arrived."""

    def encode(self, value: Any) -> Any:
        """The msgpack-ready form of `value`."""
        return value

    def decode(self, value: Any, path: str, ctx: Any) -> Any:  # pragma: no cover - abstract
        """The validated value, or DisplayProtocolError."""
        raise NotImplementedError


class Str(Kind):
    """A UTF-8 string, bounded in length, optionally one of `choices`."""

    def __init__(self, max_len: int = 256, choices: tuple[str, ...] | None = None) -> None:
        self.max_len = max_len
        self.choices = choices

    def encode(self, value: Any) -> Any:
        return str(value)

    def decode(self, value: Any, path: str, ctx: Any) -> str:
        if not isinstance(value, str):
            raise bad(path, f"expected a string, got {type(value).__name__}")
        if len(value) > self.max_len:
            raise bad(path, f"string longer than {self.max_len}")
        if self.choices is not None and value not in self.choices:
            raise bad(path, f"{value[:40]!r} is not one of {', '.join(self.choices)}")
        return value


class Int(Kind):
    """An integer (never a bool) within [lo, hi]."""

    def __init__(self, lo: int = -(2**63), hi: int = 2**63 - 1) -> None:
        self.lo, self.hi = lo, hi

    def encode(self, value: Any) -> Any:
        return int(value)

    def decode(self, value: Any, path: str, ctx: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(path, f"expected an integer, got {type(value).__name__}")
        if not self.lo <= value <= self.hi:
            raise bad(path, f"{value} outside {self.lo}..{self.hi}")
        return value


class Float(Kind):
    """A finite real number within [lo, hi] (integers accepted and widened)."""

    def __init__(self, lo: float = -math.inf, hi: float = math.inf) -> None:
        self.lo, self.hi = lo, hi

    def encode(self, value: Any) -> Any:
        return float(value)

    def decode(self, value: Any, path: str, ctx: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad(path, f"expected a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise bad(path, "not a finite number")
        if not self.lo <= value <= self.hi:
            raise bad(path, f"{value} outside {self.lo}..{self.hi}")
        return value


class Bool(Kind):
    """true or false."""

    def encode(self, value: Any) -> Any:
        return bool(value)

    def decode(self, value: Any, path: str, ctx: Any) -> bool:
        if not isinstance(value, bool):
            raise bad(path, f"expected true or false, got {type(value).__name__}")
        return value


class Matrix(Kind):
    """A small fixed-shape float64 array sent as (nested) lists of finite numbers."""

    def __init__(self, *shape: int) -> None:
        self.shape = shape

    def encode(self, value: Any) -> Any:
        a = np.asarray(value, dtype=np.float64)
        if a.shape != self.shape:
            raise DisplayProtocolError(
                ErrorCode.BAD_FIELD, f"expected shape {self.shape}, got {a.shape}"
            )
        return a.tolist()

    def decode(self, value: Any, path: str, ctx: Any) -> np.ndarray:
        rows = self.shape[0]
        if not isinstance(value, list) or len(value) != rows:
            raise bad(path, f"expected a list of {rows}")
        if len(self.shape) == 2:
            cols = self.shape[1]
            for i, row in enumerate(value):
                if not isinstance(row, list) or len(row) != cols:
                    raise bad(f"{path}[{i}]", f"expected a list of {cols}")
            flat = [x for row in value for x in row]
        else:
            flat = value
        for x in flat:
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise bad(path, f"expected numbers, got {type(x).__name__}")
        a = np.array(flat, dtype=np.float64).reshape(self.shape)
        if not np.all(np.isfinite(a)):
            raise bad(path, "non-finite number")
        return a


class Array(Kind):
    """A numpy array as {dtype, shape, data}: raw little-endian bytes, C order.

    `shape` constrains the wire shape: None entries are free, ints fixed; a tuple of ints in a
    position lists the sizes allowed there. The decoded array is a read-only view on the message.
    """

    def __init__(self, dtypes: tuple[str, ...], shape: tuple[Any, ...]) -> None:
        self.dtypes = dtypes
        self.shape = shape

    def _check_shape(self, shape: tuple[int, ...], path: str) -> None:
        if len(shape) != len(self.shape):
            raise bad(path, f"expected {len(self.shape)} dimensions, got {len(shape)}",
                      ErrorCode.BAD_ARRAY)
        for got, want in zip(shape, self.shape, strict=True):
            if want is None:
                continue
            allowed = want if isinstance(want, tuple) else (want,)
            if got not in allowed:
                raise bad(path, f"shape {shape} does not fit {self.shape}", ErrorCode.BAD_ARRAY)

    def encode(self, value: Any) -> Any:
        a = np.asarray(value)
        name = _WIRE_NAME.get(a.dtype.newbyteorder("="))
        if name is None or name not in self.dtypes:
            raise DisplayProtocolError(
                ErrorCode.BAD_ARRAY, f"dtype {a.dtype} not allowed here (use {self.dtypes})"
            )
        self._check_shape(a.shape, "array")
        a = np.ascontiguousarray(a, dtype=DTYPES[name])
        return {"dtype": name, "shape": list(a.shape), "data": a.tobytes()}

    def decode(self, value: Any, path: str, ctx: Any) -> np.ndarray:
        if not isinstance(value, dict):
            raise bad(path, "expected an array map {dtype, shape, data}", ErrorCode.BAD_ARRAY)
        dtype_name = value.get("dtype")
        shape = value.get("shape")
        data = value.get("data")
        if not isinstance(dtype_name, str) or dtype_name not in DTYPES:
            raise bad(path, f"unknown dtype {str(dtype_name)[:20]!r}", ErrorCode.BAD_ARRAY)
        if dtype_name not in self.dtypes:
            raise bad(path, f"dtype {dtype_name} not allowed here (one of {self.dtypes})",
                      ErrorCode.BAD_ARRAY)
        if not isinstance(shape, list) or len(shape) > MAX_NDIM:
            raise bad(path, "shape must be a list of at most 4 sizes", ErrorCode.BAD_ARRAY)
        for n in shape:
            if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_MESSAGE_BYTES:
                raise bad(path, f"bad size {n!r} in shape", ErrorCode.BAD_ARRAY)
        if not isinstance(data, bytes):
            raise bad(path, "data must be binary", ErrorCode.BAD_ARRAY)
        shape_t = tuple(shape)
        self._check_shape(shape_t, path)
        dtype = DTYPES[dtype_name]
        # Python ints: a hostile shape cannot overflow the product.
        expected = math.prod(shape_t) * dtype.itemsize
        if expected != len(data):
            raise bad(path, f"{len(data)} bytes of data for shape {shape_t} of {dtype_name} "
                      f"({expected} expected)", ErrorCode.BAD_ARRAY)
        if ctx is not None:
            for key in value:
                if key not in ("dtype", "shape", "data"):
                    ctx.unknown_fields += 1
        return np.frombuffer(data, dtype=dtype).reshape(shape_t)


class Optional(Kind):
    """A field that may be absent or nil (and is left out of the wire when None)."""

    def __init__(self, inner: Kind) -> None:
        self.inner = inner

    def encode(self, value: Any) -> Any:
        return None if value is None else self.inner.encode(value)

    def decode(self, value: Any, path: str, ctx: Any) -> Any:
        return None if value is None else self.inner.decode(value, path, ctx)


class ListOf(Kind):
    """A list of items of one kind, bounded in length."""

    def __init__(self, item: Kind, max_len: int = MAX_LIST) -> None:
        self.item = item
        self.max_len = max_len

    def encode(self, value: Any) -> Any:
        return [self.item.encode(v) for v in value]

    def decode(self, value: Any, path: str, ctx: Any) -> list:
        if not isinstance(value, list):
            raise bad(path, f"expected a list, got {type(value).__name__}")
        if len(value) > self.max_len:
            raise bad(path, f"list longer than {self.max_len}")
        return [self.item.decode(v, f"{path}[{i}]", ctx) for i, v in enumerate(value)]


class MapOf(Kind):
    """A map from short strings to values of one kind, bounded in size."""

    def __init__(self, item: Kind, max_len: int = 256) -> None:
        self.item = item
        self.max_len = max_len

    def encode(self, value: Any) -> Any:
        return {str(k): self.item.encode(v) for k, v in value.items()}

    def decode(self, value: Any, path: str, ctx: Any) -> dict:
        if not isinstance(value, dict):
            raise bad(path, f"expected a map, got {type(value).__name__}")
        if len(value) > self.max_len:
            raise bad(path, f"map larger than {self.max_len}")
        out = {}
        for k, v in value.items():
            if not isinstance(k, str) or len(k) > 256:
                raise bad(path, "map keys must be strings of at most 256 characters")
            out[k] = self.item.decode(v, f"{path}.{k}", ctx)
        return out


class Plain(Kind):
    """Free-form plain data (nil, bool, int, float, str, bytes, lists, maps with string keys)."""

    def __init__(self, max_depth: int = 8, top: type | None = dict) -> None:
        self.max_depth = max_depth
        self.top = top

    def encode(self, value: Any) -> Any:
        return value

    def decode(self, value: Any, path: str, ctx: Any) -> Any:
        if self.top is not None and not isinstance(value, self.top):
            raise bad(path, f"expected a {self.top.__name__}, got {type(value).__name__}")
        _check_plain(value, path, 0, self.max_depth)
        return value


def _check_plain(value: Any, path: str, depth: int, max_depth: int) -> None:
    if depth > max_depth:
        raise bad(path, f"nested deeper than {max_depth}", ErrorCode.TOO_DEEP)
    if value is None or isinstance(value, bool | int | str | bytes):
        return
    if isinstance(value, float):
        if not math.isfinite(value):
            raise bad(path, "non-finite number")
        return
    if isinstance(value, list):
        if len(value) > MAX_LIST:
            raise bad(path, f"list longer than {MAX_LIST}")
        for item in value:
            _check_plain(item, path, depth + 1, max_depth)
        return
    if isinstance(value, dict):
        if len(value) > MAX_LIST:
            raise bad(path, f"map larger than {MAX_LIST}")
        for k, item in value.items():
            if not isinstance(k, str):
                raise bad(path, "map keys must be strings")
            _check_plain(item, f"{path}.{k}", depth + 1, max_depth)
        return
    raise bad(path, f"{type(value).__name__} is not plain data")
