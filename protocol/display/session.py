"""One end of a display-protocol connection, sans-I/O: bytes in, messages out; messages in,
bytes out; and which side may send what when.

The server, the Python viewer and the test client each hold one `Session` per websocket and
pass it every binary message they receive and every message they send; it decodes and encodes
(`codec`) and refuses, with a `DisplayProtocolError`, what the protocol does not allow at that
point. No sockets, no clocks, no threads: the rules can be tested alone.

The handshake::

    state     client sends        server sends
    "new"     hello  -> "greeted" error
    "greeted" (nothing more)      welcome -> "open", or error
    "open"    stats, control,     mesh, frame, swap, status, error
              pose, error

Before the client's `hello` the client may send nothing else (`unexpected`: "send hello
before stats"), and `hello` comes once. The server answers it with one `welcome` and sends
scene data only after it; an `error` may go either way once the client has said hello, and from
the server at any time (a refused connection). Each side refuses messages of the other's
direction (a client sending `frame`). Text websocket frames are refused (`not_binary`); types
this version does not know are counted by the decoder and skipped (None), so a newer peer can
add some.
"""

from __future__ import annotations

from typing import Any, Literal

from protocol.display.codec import DecodeStats, decode, encode
from protocol.display.errors import DisplayProtocolError, ErrorCode
from protocol.display.fields import MAX_MESSAGE_BYTES
from protocol.display.messages import CLIENT_TYPES, SERVER_TYPES, Hello, Welcome

Side = Literal["client", "server"]
STATES = ("new", "greeted", "open")
#: What each side may send in each state (besides "error" from the server, always allowed).
MAY_SEND: dict[Side, dict[str, frozenset[str]]] = {
    "client": {"new": frozenset({"hello"}),
               "greeted": frozenset({"stats", "control", "pose", "error"}),
               "open": frozenset({"stats", "control", "pose", "error"})},
    "server": {"new": frozenset({"error"}), "greeted": frozenset({"welcome", "error"}),
               "open": frozenset({"mesh", "frame", "swap", "status", "error"})},
}
_TYPES: dict[Side, frozenset[str]] = {"client": CLIENT_TYPES, "server": SERVER_TYPES}


class Session:
    """The protocol state of one connection as seen from `side` ("client" or "server")."""

    def __init__(self, side: Side, *, stats: DecodeStats | None = None,
                 max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        if side not in MAY_SEND:
            raise ValueError(f"side must be 'client' or 'server', got {side!r}")
        self.side: Side = side
        self.peer: Side = "server" if side == "client" else "client"
        self.stats = stats if stats is not None else DecodeStats()
        self.max_bytes = max_bytes
        self.state = "new"
        self.hello: Hello | None = None  # the client's hello, sent or received
        self.welcome: Welcome | None = None  # the server's answer, sent or received

    @property
    def is_open(self) -> bool:
        """Whether the handshake is done: scene data may flow."""
        return self.state == "open"

    def receive(self, data: Any) -> Any:
        """The message in one websocket message from the peer, or None for a type this version
        does not know; DisplayProtocolError when it is malformed or not allowed now."""
        if isinstance(data, str):
            raise DisplayProtocolError(ErrorCode.NOT_BINARY, "text frames are not accepted")
        message = decode(data, self.stats, self.max_bytes)
        if message is not None:
            self._advance(self.peer, message)
        return message

    def send(self, message: Any) -> bytes:
        """The bytes of one message this side sends; DisplayProtocolError when the protocol
        does not allow it now (a bug of this side, never the peer's)."""
        self._advance(self.side, message)
        return encode(message)

    def allows(self, kind: str) -> bool:
        """Whether this side may send a message of `kind` now (for bytes encoded once and
        shared between connections, such as the server's frames)."""
        return kind in MAY_SEND[self.side][self.state]

    def _advance(self, sender: Side, message: Any) -> None:
        kind = message.TYPE
        if kind not in _TYPES[sender]:
            other = "server" if sender == "client" else "client"
            raise DisplayProtocolError(ErrorCode.UNEXPECTED,
                                       f"{kind} is a {other} message")
        if kind not in MAY_SEND[sender][self.state]:
            raise DisplayProtocolError(ErrorCode.UNEXPECTED, self._why_not(sender, kind))
        if kind == "hello":
            self.hello, self.state = message, "greeted"
        elif kind == "welcome":
            self.welcome, self.state = message, "open"

    def _why_not(self, sender: Side, kind: str) -> str:
        if sender == "client":
            return "hello was already sent" if kind == "hello" else f"send hello before {kind}"
        if kind == "welcome":
            return "welcome was already sent" if self.state == "open" else \
                "welcome before the client's hello"
        return f"{kind} before welcome"
