"""The websocket server the screens connect to: one encoded frame, many clients, newest wins.

`Broadcaster` speaks the display protocol (`protocol.display`, subprotocol ``hypercave.v1``,
permessage-deflate off). The pipeline hands it frames that are already encoded, once, and it
puts the same bytes in every client's one-frame slot: a newer frame replaces one not yet sent,
so a slow or stalled client never delays the others and never makes memory grow. Each client
has a writer task that drains its slot; the websocket's own write buffer is bounded by
`write_limit`, beyond which the writer waits on the socket while the slot keeps being replaced.

With `sync`, frame k is released to every display at once when each member of the barrier
presented k-1, and `swap` k follows: at once for screens that only report presented frames
(they present on swap, so frame and swap travel together), or once every two-phase member
(a screen that also sends `stats` with presented=false when k is rendered and ready) reported
k ready. A member that misses `sync_timeout_s` leaves the barrier (counted; it still gets every
frame and swap) and rejoins once it reports the newest released frame within the timeout of its
release, i.e. once it keeps up again. Those rules are `protocol.display.barrier.SyncBarrier`,
sans-I/O; this module carries out what it decides and wakes it at its deadlines. Each
connection's handshake is a `protocol.display.Session`.

Incoming messages come in one at a time per connection: malformed ones get an `error` reply,
one log line (rate-limited per client), and a count; the connection stays open. Control
messages need the token (compared in constant time, `server.tokens`) or, without a configured
token, a loopback peer; accepted ones wait in a queue the pipeline drains with
`take_controls()`, each with the id of the client that sent it, so the pipeline can answer a
refused object with `reply_error`.

Control is rate-limited per client (a token bucket of `max_controls_per_s`, bursts of twice
that): a message over the limit is dropped (an `error` rate_limited at most once a second);
the drops fill a second bucket that drains at the same rate, and a client that overflows it
(sending at several times the limit for a second or more) is closed with code 1008. Frames
and other clients are never held up by it.

Browsers send an `Origin` header: a connection that carries one is accepted only when it is in
`allowed_origins` (HTTP 403 otherwise); tools without the header are accepted. More than
`max_connections_per_address` connections from one address are closed at once with code 1008
and a reason that says so.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import time
from collections import deque
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from websockets.protocol import State

from protocol.display import (
    MAX_CLIENT_MESSAGE_BYTES,
    SUBPROTOCOL,
    Control,
    DecodeStats,
    DisplayProtocolError,
    Error,
    ErrorCode,
    Hello,
    Pose,
    Session,
    Stats,
    Swap,
    Welcome,
    encode,
    error_for,
    type_of,
)
from protocol.display.barrier import Action, Left, Rejoined, Release, SendSwap, SyncBarrier
from server.tokens import tokens_match

log = logging.getLogger("hypercave.broadcast")

#: websockets closes a connection whose message exceeds this (code 1009); anything between
#: `max_incoming_bytes` and this gets an `error` and the connection stays open.
HARD_INCOMING_LIMIT = 1 << 20


class BroadcastError(RuntimeError):
    """The display server cannot start or run (address in use, bad configuration)."""


@dataclass
class BroadcastConfig:
    """How the display server listens and behaves."""

    host: str = "127.0.0.1"
    port: int = 8765
    control_token: str | None = None
    sync: bool = False
    sync_timeout_s: float = 0.1
    server_version: str = ""
    tracker_rate_hz: float = 80.0
    display_hz: float = 0.0  # the frame rate displays are to hold (the scene's display_hz)
    scene: str = ""
    mode: str = "projection"
    room: dict[str, Any] = field(default_factory=dict)
    max_incoming_bytes: int = MAX_CLIENT_MESSAGE_BYTES
    write_limit: int = 1 << 16
    ping_interval_s: float | None = 20.0
    ping_timeout_s: float | None = 20.0  # a client that answers no ping for this long is dropped
    close_timeout_s: float = 1.0
    max_pending_controls: int = 256
    allowed_origins: tuple[str, ...] = ()  # browser origins accepted; no Origin header: always
    max_connections_per_address: int = 32
    max_controls_per_s: float = 100.0
    ssl: Any = None  # an ssl.SSLContext: serve wss://
    # answers plain HTTP requests on the same port (the browser client: server.webclient)
    http: Any = None
    # takes an authorised client's `pose` (client id, Pose, monotonic now) -> None, or why
    # not: the browser tracker source (server/tracking/browser.py); None refuses every pose
    poses: Any = None


@dataclass
class BroadcastCounters:
    """What the server did since it started; read by the status line and the tests."""

    connections: int = 0
    disconnects: int = 0
    frames_published: int = 0
    frames_sent: int = 0
    frames_replaced: int = 0  # a client's unsent frame replaced by a newer one (per client)
    meshes_sent: int = 0
    swaps_sent: int = 0
    status_sent: int = 0
    stats_received: int = 0
    controls_accepted: int = 0
    controls_refused: int = 0
    controls_dropped: int = 0  # accepted but the queue was full: the oldest went
    controls_limited: int = 0  # over a client's control rate: dropped
    poses_accepted: int = 0  # headset poses handed to the browser tracker
    poses_refused: int = 0  # poses of a client that may not drive (or no browser tracker)
    flood_disconnects: int = 0  # clients closed for flooding control messages
    barrier_timeouts: int = 0
    barrier_rejoins: int = 0
    refused_connections: int = 0  # over max_connections_per_address
    errors: dict[str, int] = field(default_factory=dict)

    @property
    def malformed(self) -> int:
        """Incoming messages answered with an error."""
        return sum(self.errors.values())


@dataclass(eq=False)
class ClientState:
    """One connection: who it is and what is waiting to be written to it."""

    id: int
    peer: str
    loopback: bool
    ws: Any
    session: Session  # the handshake and what may be sent when (protocol/display/session.py)
    authorized: bool = False
    wants_frames: bool = False
    wants_status: bool = False
    replies: deque = field(default_factory=lambda: deque(maxlen=16))
    meshes: dict[str, bytes] = field(default_factory=dict)
    frame: bytes | None = None
    frame_id: int = -1
    swap: bytes | None = None
    status: bytes | None = None
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    writing: bool = False  # its writer task is sending (maybe waiting on the socket)
    frames_sent: int = 0
    frames_replaced: int = 0
    errors: int = 0
    logged_at: float = -1e9
    log_suppressed: int = 0
    # control rate limit: the allowance (messages), the drops not yet drained, when last seen
    control_allowance: float = -1.0  # < 0: not yet filled
    control_debt: float = 0.0
    control_at: float = 0.0
    limited_replied_at: float = -1e9
    flooded: bool = False  # closed for a control flood; what it still sends is dropped

    @property
    def hello(self) -> Hello | None:
        """What the client said in its hello (None before it)."""
        return self.session.hello

    @property
    def role(self) -> str:
        """The role from hello ('' before it)."""
        return self.hello.role if self.hello else ""

    def next_message(self) -> bytes | None:
        """What to write next: replies, then meshes, then the frame, its swap, then status."""
        if self.replies:
            return self.replies.popleft()
        if self.meshes:
            key = next(iter(self.meshes))
            return self.meshes.pop(key)
        if self.frame is not None:
            data, self.frame = self.frame, None
            self.frames_sent += 1
            return data
        if self.swap is not None:
            data, self.swap = self.swap, None
            return data
        if self.status is not None:
            data, self.status = self.status, None
            return data
        return None


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host.split("%", 1)[0]).is_loopback
    except ValueError:
        return False


def p50_p99(values: Iterable[float]) -> tuple[float, float] | None:
    """The median and 99th percentile (linear interpolation) of `values`, or None if empty."""
    a = np.fromiter(values, dtype=float)
    if not a.size:
        return None
    p50, p99 = np.percentile(a, (50, 99))
    return float(p50), float(p99)


class Broadcaster:
    """The display websocket server; see the module docstring for its guarantees."""

    def __init__(self, config: BroadcastConfig | None = None) -> None:
        self.config = config or BroadcastConfig()
        if not self.config.server_version:
            from hypercave import __version__

            self.config.server_version = __version__
        self.counters = BroadcastCounters()
        self.decode_stats = DecodeStats()
        self._clients: dict[int, ClientState] = {}
        self._next_id = 1
        self._server: Any = None
        self._meshes: dict[str, bytes] = {}  # object id -> current mesh message (late joiners)
        self._last_frame: tuple[int, bytes] | None = None  # newest released frame
        self._sensor_times: dict[int, float] = {}
        self._sensor_order: deque[int] = deque()
        self._latency: deque[float] = deque(maxlen=2048)
        self._controls: deque[tuple[int, Control]] = deque()
        # (client id, frame id, render ms) of the displays' stats, for the frame budget
        self._renders: deque[tuple[int, int, float, float | None]] = deque(maxlen=4096)
        # --sync state
        self._held: tuple[int, bytes] | None = None
        self._held_meshes: dict[str, bytes] = {}
        self.barrier = SyncBarrier(self.config.sync_timeout_s)  # the rules, sans-I/O
        self._last_swap: bytes | None = None
        self._tick_timer: asyncio.TimerHandle | None = None  # wakes the barrier's deadline
        self._tick_at: float | None = None  # the deadline that timer is for
        self._loop: asyncio.AbstractEventLoop | None = None
        self._per_address: dict[str, int] = {}
        self._closing: set[asyncio.Future] = set()

    # ------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Bind and start accepting connections; BroadcastError if the address is unusable."""
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        try:
            self._server = await serve(
                self._handle,
                self.config.host,
                self.config.port,
                subprotocols=[SUBPROTOCOL],
                compression=None,
                max_size=HARD_INCOMING_LIMIT,
                max_queue=64,
                write_limit=self.config.write_limit,
                ping_interval=self.config.ping_interval_s,
                ping_timeout=self.config.ping_timeout_s,
                close_timeout=self.config.close_timeout_s,
                # the Origin check is ours (_process_request): the page this server serves
                # is an origin too, on a port known only once bound
                process_request=self._process_request,
                ssl=self.config.ssl,
            )
        except OSError as exc:
            raise BroadcastError(
                f"cannot listen on {self.config.host}:{self.config.port}: {exc.strerror or exc}"
            ) from exc
        log.info("display server listening on %s", self.url)

    async def stop(self) -> None:
        """Close every connection and stop listening."""
        if self._tick_timer is not None:
            self._tick_timer.cancel()
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 5.0)
            self._server = None

    async def __aenter__(self) -> Broadcaster:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    @property
    def port(self) -> int:
        """The bound port (the real one when configured with port 0)."""
        if self._server is None:
            return self.config.port
        return int(next(iter(self._server.sockets)).getsockname()[1])

    @property
    def url(self) -> str:
        """ws://host:port of this server (wss:// with TLS)."""
        host = self.config.host
        host = f"[{host}]" if ":" in host else host
        return f"{'wss' if self.config.ssl is not None else 'ws'}://{host}:{self.port}"

    # ------------------------------------------------------------------ what the pipeline calls

    def publish_frame(
        self,
        frame_id: int,
        data: bytes,
        meshes: Mapping[str, bytes] | None = None,
        sensor_time: float | None = None,
        retain: Collection[str] | None = None,
    ) -> None:
        """Hand one encoded frame (and the encoded meshes it introduces) to every client.

        `meshes` maps object id -> an encoded `mesh` message that must reach a client before this
        frame; `retain`, when given, lists the objects still in the scene (others are forgotten
        for clients that join later). Never blocks: it only fills slots.
        """
        self.counters.frames_published += 1
        if sensor_time is not None:
            self._sensor_times[frame_id] = sensor_time
            self._sensor_order.append(frame_id)
            while len(self._sensor_order) > 512:
                self._sensor_times.pop(self._sensor_order.popleft(), None)
        if retain is not None:
            for key in [k for k in self._meshes if k not in retain]:
                del self._meshes[key]
        if meshes:
            self._meshes.update(meshes)
        if not self.config.sync:
            self._deliver(frame_id, data, meshes or {})
            return
        if self._held is not None:
            self.counters.frames_replaced += 1
        self._held = (frame_id, data)
        if meshes:
            self._held_meshes.update(meshes)
        self._apply(self.barrier.offer(frame_id, time.monotonic()))

    def publish_status(self, data: bytes) -> None:
        """Hand one encoded `status` message to every monitor (newest replaces unsent)."""
        for client in self._clients.values():
            if client.wants_status:
                client.status = data
                client.wake.set()

    def take_controls(self) -> list[tuple[int, Control]]:
        """The control messages accepted since the last call, oldest first, with the id of
        the client that sent each."""
        out = list(self._controls)
        self._controls.clear()
        return out

    def take_renders(self) -> list[tuple[int, int, float, float | None]]:
        """(client id, frame id, render ms, mesh ms) of every display's `stats` since the last
        call, but those of frames drawn while the display lowered its own quality
        (`adapting`)."""
        out = list(self._renders)
        self._renders.clear()
        return out

    def reply_error(self, client_id: int, code: str, message: str,
                    ref_type: str | None = "control") -> bool:
        """Send one `error` to a client (the pipeline's answer to its control); False when it
        has gone. The caller logs; the message must name nothing the client should not see."""
        client = self._clients.get(client_id)
        if client is None:
            return False
        self._reply(client, encode(Error(code=code, message=message[:1024],
                                         ref_type=ref_type)))
        return True

    def clients(self, role: str | None = None) -> int:
        """Connected clients that said hello (of `role`, when given)."""
        return sum(
            1 for c in self._clients.values() if c.hello and (role is None or c.role == role)
        )

    def client_states(self) -> list[ClientState]:
        """A snapshot of the connections (for tests and the status line)."""
        return list(self._clients.values())

    def latency_ms(self) -> tuple[float, float] | None:
        """End-to-end latency p50 and p99 over the last 2048 presented frames, or None."""
        return p50_p99(self._latency)

    # ------------------------------------------------------------------ delivery

    def _deliver(self, frame_id: int, data: bytes, meshes: Mapping[str, bytes]) -> None:
        self._last_frame = (frame_id, data)
        for client in self._clients.values():
            if not client.wants_frames:
                continue
            if meshes:
                client.meshes.update(meshes)
            if client.frame is not None:
                client.frames_replaced += 1
                self.counters.frames_replaced += 1
            client.frame = data
            client.frame_id = frame_id
            self._write_now(client)

    def _write_now(self, client: ClientState) -> None:
        """Write what waits for `client` at once when its socket takes it without waiting;
        else (a write buffer over `write_limit`, a send in progress) wake its writer task,
        which waits on the socket while newer frames replace the slot."""
        ws = client.ws
        transport = getattr(ws, "transport", None)
        if client.writing or transport is None or ws.protocol.state is not State.OPEN:
            client.wake.set()
            return
        # The same bytes through the connection's sans-I/O protocol, no task and no await per
        # client: the loop over N screens costs N socket writes, like a bare server's.
        while transport.get_write_buffer_size() < self.config.write_limit:
            data = client.next_message()
            if data is None:
                return
            ws.protocol.send_binary(data)
            ws.send_data()
        client.wake.set()

    def _apply(self, actions: list[Action]) -> None:
        """--sync: carry out what the barrier decided, then wake it at its next deadline."""
        for action in actions:
            if isinstance(action, Release):
                frame_id, data = self._held  # type: ignore[misc]
                meshes, self._held, self._held_meshes = self._held_meshes, None, {}
                self._deliver(frame_id, data, meshes)
            elif isinstance(action, SendSwap):
                data = encode(Swap(frame_id=action.frame_id, members=action.members))
                self._last_swap = data
                for client in self._clients.values():
                    if client.wants_frames and client.role == "display":
                        client.swap = data
                        self._write_now(client)
                self.counters.swaps_sent += 1
            elif isinstance(action, Left):
                self.counters.barrier_timeouts += 1
                client = self._clients.get(action.member)
                log.warning("client %d (%s) missed the %s barrier for frame %d; it leaves the "
                            "barrier", action.member, client.peer if client else "?",
                            action.phase, action.frame_id)
            elif isinstance(action, Rejoined):
                self.counters.barrier_rejoins += 1
        deadline = self.barrier.next_deadline
        if deadline == self._tick_at:
            return  # the timer already set wakes it then (most reports change no deadline)
        if self._tick_timer is not None:
            self._tick_timer.cancel()
            self._tick_timer = None
        self._tick_at = None
        if deadline is not None and self._loop is not None:
            self._tick_timer = self._loop.call_later(max(0.0, deadline - time.monotonic()),
                                                     self._tick)
            self._tick_at = deadline

    def _tick(self) -> None:
        self._tick_timer, self._tick_at = None, None
        self._apply(self.barrier.tick(time.monotonic()))

    # ------------------------------------------------------------------ connections

    def _process_request(self, connection: Any, request: Any) -> Any:
        """Before the handshake: plain HTTP goes to the `http` hook (the page); an upgrade
        with a browser Origin other than the configured ones or this server's own page is
        refused with 403."""
        headers = request.headers
        if "websocket" not in headers.get("Upgrade", "").lower():
            return self.config.http(connection, request) if self.config.http else None
        origin = headers.get("Origin")
        if origin is None or origin in self.config.allowed_origins or \
                self._own_origin(origin, headers.get("Host", "")):
            return None
        return connection.respond(403, f"invalid Origin header: {origin[:200]}\n")

    def _own_origin(self, origin: str, host: str) -> bool:
        """Whether `origin` is the page this server served: same scheme and host:port, the
        host an address or localhost (a DNS name could be rebound to this address by another
        site: name it in allowed_origins)."""
        if self.config.http is None:
            return False
        scheme = "https" if self.config.ssl is not None else "http"
        if origin.lower() != f"{scheme}://{host}".lower():
            return False
        name = host[1:host.find("]")] if host.startswith("[") else host.rsplit(":", 1)[0]
        if name.lower() == "localhost":
            return True
        try:
            ipaddress.ip_address(name)
        except ValueError:
            return False
        return True

    async def _handle(self, ws: Any) -> None:
        from websockets.exceptions import ConnectionClosed

        peer_host = str(ws.remote_address[0]) if ws.remote_address else ""
        limit = self.config.max_connections_per_address
        if self._per_address.get(peer_host, 0) >= limit:
            self.counters.refused_connections += 1
            log.warning("refused a connection from %s: already %d from that address",
                        peer_host, limit)
            await ws.close(1008, f"too many connections from {peer_host} (limit {limit})")
            return
        self._per_address[peer_host] = self._per_address.get(peer_host, 0) + 1
        client = ClientState(
            id=self._next_id, peer=f"{peer_host}:{ws.remote_address[1] if peer_host else ''}",
            loopback=_is_loopback(peer_host), ws=ws,
            session=Session("server", stats=self.decode_stats,
                            max_bytes=self.config.max_incoming_bytes),
        )
        self._next_id += 1
        self._clients[client.id] = client
        self.counters.connections += 1
        writer = asyncio.create_task(self._write_loop(client))
        try:
            async for data in ws:
                self._on_message(client, data)
        except ConnectionClosed:
            pass
        finally:
            self._clients.pop(client.id, None)
            self.counters.disconnects += 1
            left = self._per_address.get(peer_host, 1) - 1
            if left > 0:
                self._per_address[peer_host] = left
            else:
                self._per_address.pop(peer_host, None)
            writer.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await writer
            if self.config.sync:
                # A leaving member must not hold the others up.
                self._apply(self.barrier.leave(client.id, time.monotonic()))
            log.info("client %d (%s, %s) disconnected", client.id, client.role, client.peer)

    async def _write_loop(self, client: ClientState) -> None:
        from websockets.exceptions import ConnectionClosed

        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                client.writing = True
                while (data := client.next_message()) is not None:
                    await client.ws.send(data)
                client.writing = False
        except ConnectionClosed:
            pass

    def _reply(self, client: ClientState, data: bytes) -> None:
        client.replies.append(data)
        client.wake.set()

    def _reject(self, client: ClientState, exc: DisplayProtocolError, ref: str | None) -> None:
        """Answer a message with `error`, count it, and log one line (rate-limited)."""
        self.counters.errors[exc.code] = self.counters.errors.get(exc.code, 0) + 1
        client.errors += 1
        self._reply(client, error_for(exc, ref))
        now = time.monotonic()
        if client.errors <= 5 or now - client.logged_at >= 1.0:
            extra = f" ({client.log_suppressed} more since)" if client.log_suppressed else ""
            log.warning("client %d (%s): %s%s", client.id, client.peer, exc, extra)
            client.logged_at = now
            client.log_suppressed = 0
        else:
            client.log_suppressed += 1

    def _on_message(self, client: ClientState, data: Any) -> None:
        try:
            message = client.session.receive(data)
        except DisplayProtocolError as exc:
            ref = type_of(data) if isinstance(data, bytes) else None
            self._reject(client, exc, ref)
            return
        if message is None:
            return  # an unknown type: counted by decode_stats, ignored
        try:
            self._dispatch(client, message)
        except DisplayProtocolError as exc:
            self._reject(client, exc, getattr(message, "TYPE", None))

    def _dispatch(self, client: ClientState, message: Any) -> None:
        # the session has checked the order (hello first, once) and the direction
        if isinstance(message, Hello):
            self._on_hello(client, message)
        elif isinstance(message, Stats):
            self._on_stats(client, message)
        elif isinstance(message, Control):
            self._on_control(client, message)
        elif isinstance(message, Pose):
            self._on_pose(client, message)
        elif isinstance(message, Error):
            log.info("client %d reports error %s: %s", client.id, message.code, message.message)

    def _token_ok(self, token: str | None) -> bool:
        expected = self.config.control_token
        if not expected:
            return False
        return token is not None and tokens_match(token, expected)

    def _control_allowed(self, client: ClientState, token: str | None) -> bool:
        if self.config.control_token:
            return self._token_ok(token)
        return client.loopback

    def _on_hello(self, client: ClientState, hello: Hello) -> None:
        client.authorized = self._control_allowed(client, hello.token)
        caps = set(hello.capabilities)
        client.wants_frames = hello.role == "display" or "frames" in caps
        client.wants_status = hello.role == "monitor" or "status" in caps
        cfg = self.config
        self._reply(client, client.session.send(Welcome(
            server_version=cfg.server_version, client_id=client.id, role=hello.role,
            tracker_rate_hz=cfg.tracker_rate_hz, frame_rate_hz=cfg.tracker_rate_hz,
            display_hz=cfg.display_hz,
            sync=cfg.sync, control_allowed=client.authorized, scene=cfg.scene, mode=cfg.mode,
            room=cfg.room,
        )))
        if client.wants_frames:
            client.meshes.update(self._meshes)
            if self._last_frame is not None:
                client.frame_id, client.frame = self._last_frame
            if cfg.sync and hello.role == "display":
                # A new screen joins the barrier at once, with the frame the others show and
                # its swap, so it can present and report like them.
                self.barrier.join(client.id)
                if self._last_frame is not None and \
                        self.barrier.swapped_id == self._last_frame[0]:
                    client.swap = self._last_swap
        log.info("client %d (%s) hello: %s role=%s wall=%s eye=%s", client.id, client.peer,
                 hello.client, hello.role, hello.wall, hello.eye)

    def _on_stats(self, client: ClientState, stats: Stats) -> None:
        self.counters.stats_received += 1
        if stats.presented and stats.render_ms is not None and client.role == "display" \
                and not stats.adapting:  # the display is making its frames cheaper itself
            self._renders.append((client.id, stats.frame_id, stats.render_ms, stats.mesh_ms))
        if stats.presented:
            if stats.latency_ms is not None:
                self._latency.append(stats.latency_ms)
            else:
                sensor_time = self._sensor_times.get(stats.frame_id)
                if sensor_time is not None:
                    self._latency.append((time.time() - sensor_time) * 1000.0)
        if self.config.sync and client.role == "display":
            self._apply(self.barrier.report(client.id, stats.frame_id, stats.presented,
                                            time.monotonic()))

    def _on_control(self, client: ClientState, control: Control) -> None:
        if not self._admit_control(client):
            return
        if not (client.authorized or self._control_allowed(client, control.token)):
            self.counters.controls_refused += 1
            why = ("a valid control token is required" if self.config.control_token
                   else "control is accepted only from loopback when no token is set")
            raise DisplayProtocolError(ErrorCode.UNAUTHORIZED, why)
        self.counters.controls_accepted += 1
        if len(self._controls) >= self.config.max_pending_controls:
            self._controls.popleft()
            self.counters.controls_dropped += 1
        self._controls.append((client.id, control))

    def _on_pose(self, client: ClientState, pose: Pose) -> None:
        """A headset's poses drive the view only from an authorised client (the hello's token,
        or loopback without one) and only through a browser tracker; others watch."""
        why = None
        if self.config.poses is None:
            why = (ErrorCode.UNEXPECTED, "this server's tracker is not the browser (hypercave "
                   "serve --tracker browser): poses are not taken")
        elif not client.authorized:
            why = (ErrorCode.UNAUTHORIZED, "poses drive the view: they need the control token "
                   "in hello" if self.config.control_token else "poses are taken only from "
                   "loopback when no token is set")
        else:
            busy = self.config.poses(client.id, pose, time.monotonic())
            if busy:
                why = (ErrorCode.UNEXPECTED, busy)
        if why is None:
            self.counters.poses_accepted += 1
            return
        self.counters.poses_refused += 1
        raise DisplayProtocolError(*why)

    def _admit_control(self, client: ClientState) -> bool:
        """The control rate limit (see the module docstring): whether to take this message;
        a client that keeps flooding is closed."""
        if client.flooded:
            return False
        rate = self.config.max_controls_per_s
        now = time.monotonic()
        elapsed = now - client.control_at
        client.control_at = now
        if client.control_allowance < 0:
            client.control_allowance = 2.0 * rate
        else:
            client.control_allowance = min(2.0 * rate, client.control_allowance + elapsed * rate)
        client.control_debt = max(0.0, client.control_debt - elapsed * rate)
        if client.control_allowance >= 1.0:
            client.control_allowance -= 1.0
            return True
        self.counters.controls_limited += 1
        client.control_debt += 1.0
        if client.control_debt > 2.0 * rate:
            self.counters.flood_disconnects += 1
            log.warning("client %d (%s) closed: control messages far over the limit of %g a "
                        "second", client.id, client.peer, rate)
            client.flooded = True
            closing = asyncio.ensure_future(client.ws.close(
                1008, f"control flood: over {rate:g} control messages a second"))
            self._closing.add(closing)  # held until done, or the loop may collect it
            closing.add_done_callback(self._closing.discard)
        elif now - client.limited_replied_at >= 1.0:
            client.limited_replied_at = now
            self._reply(client, encode(Error(
                code=ErrorCode.RATE_LIMITED, ref_type="control",
                message=f"over {rate:g} control messages a second: some were dropped")))
            log.warning("client %d (%s): control over %g a second, dropping", client.id,
                        client.peer, rate)
        return False
