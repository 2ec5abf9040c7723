"""The chassis client: asyncio TCP to a MotionStar (real or simulated), yielding `Sample`s.

Session as the spec gives it: connect, wake up (shut down and wake again when the wake-up
carries an error), system status, rate, each sensor's setup, run continuous, data. Every wait
has a timeout; a broken stream reconnects with exponential backoff capped at 1 s; sequence gaps,
format-15 records and resyncs are counted, never fatal.
"""

from __future__ import annotations

import asyncio
import errno
import logging
import socket
import time
from collections.abc import AsyncIterator
from dataclasses import replace

from protocol.motionstar import (
    BirdStatus,
    Format,
    Msg,
    Packet,
    ProtocolError,
    Record,
    StreamReassembler,
    SystemStatus,
    TrackerToRoom,
    decode_bird_status,
    decode_records,
    decode_system_status,
    encode_packet,
)
from protocol.motionstar.choices import POSITION_UNIT_METRES, SHUTDOWN_RESPONSE_WAIT_S
from protocol.motionstar.codes import DATA_CODES
from protocol.motionstar.poses import POSE_FORMATS, room_poses
from protocol.motionstar.status import clamp_rate
from server.tracking.counters import TrackerCounters
from server.tracking.errors import (
    ChassisRefused,
    ChassisTimeout,
    ChassisUnreachable,
    NoSensorsFound,
    StreamBroken,
    TrackerError,
)
from server.tracking.sample import Sample, SensorPose

log = logging.getLogger(__name__)


class _Reconfigure(TrackerError):
    """A record came from an address not configured: start the session again."""


class _Connection:
    """One TCP connection: whole packets in with timeouts, requests out with sequence numbers."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 counters: TrackerCounters) -> None:
        self.reader, self.writer = reader, writer
        self.reasm = StreamReassembler()
        self.counters = counters
        self.seq = 0
        self.busy = False  # a coroutine is waiting in next_packet

    async def next_packet(self, timeout: float, what: str) -> Packet:
        """The next whole packet within `timeout` seconds; ChassisTimeout / StreamBroken."""
        self.busy = True
        try:
            return await self._next_packet(timeout, what)
        finally:
            self.busy = False

    async def _next_packet(self, timeout: float, what: str) -> Packet:
        deadline = time.monotonic() + timeout
        while True:
            skipped = self.reasm.skipped_bytes
            try:
                packet = self.reasm.next_packet()
            except ProtocolError as exc:
                self.counters.protocol_errors += 1
                log.warning("tracker: bad bytes from the chassis, resynchronising: %s", exc)
                continue
            finally:
                self.counters.skipped_bytes += self.reasm.skipped_bytes - skipped
            if packet is not None:
                return packet
            left = deadline - time.monotonic()
            if left <= 0:
                self.counters.timeouts += 1
                raise ChassisTimeout(f"no {what} from the chassis within {timeout:.2f} s")
            try:
                async with asyncio.timeout(left):  # no extra task per read, unlike wait_for
                    data = await self.reader.read(65536)
            except TimeoutError:
                continue
            except OSError as exc:
                raise StreamBroken(f"connection to the chassis broke: {exc}") from exc
            if not data:
                if self.reasm.packets == 0 and (self.reasm.errors or self.reasm.pending):
                    raise ChassisRefused(
                        "the peer answered, but not in the MotionStar protocol, and closed "
                        "the connection: is this the chassis' address and port?")
                part = f" mid-packet ({self.reasm.pending} bytes pending)" \
                    if self.reasm.pending else ""
                raise StreamBroken(f"the chassis closed the connection{part}")
            self.reasm.feed(data)

    def send(self, code: int, xtype: int = 0, body: bytes = b"") -> int:
        """Send one request (clients send 0 in the time fields); return its sequence number."""
        self.seq = (self.seq + 1) & 0xFFFF
        self.writer.write(encode_packet(code, self.seq, body, xtype=xtype))
        return self.seq

    async def request(self, code: int, expect: int, timeout: float, *, xtype: int = 0,
                      body: bytes = b"") -> Packet:
        """Send a request and wait for the response of type `expect`, dropping all others."""
        self.send(code, xtype, body)
        await self.writer.drain()
        deadline = time.monotonic() + timeout
        while True:
            packet = await self.next_packet(max(0.0, deadline - time.monotonic()),
                                            f"answer to {Msg(code).name}")
            if packet.type == expect:
                return packet
            if packet.type in (Msg.RSP_ILLEGAL, Msg.RSP_UNKNOWN):
                raise ChassisRefused(f"the chassis called {Msg(code).name} "
                                     f"{Msg(packet.type).name[4:].lower()} "
                                     f"(error code {packet.header.error_code})")
            self.counters.other_packets += 1

    async def close(self) -> None:
        if not self.writer.is_closing():
            self.writer.close()
        try:
            await asyncio.wait_for(self.writer.wait_closed(), 0.5)
        except (TimeoutError, OSError):
            pass


class TrackerClient:
    """Reads a MotionStar chassis at host:port and yields room-frame `Sample`s.

    `samples()` runs until cancelled (or `close()`), reconnecting by itself. `counters` holds
    what it has seen; `counters.status_line()` is a one-line summary.
    """

    def __init__(self, host: str, port: int = 6000, *, rate_hz: float = 80.0,
                 data_format: Format = Format.POS_QUAT, transform: TrackerToRoom | None = None,
                 buttons: bool | None = None, connect_timeout: float = 2.0,
                 reply_timeout: float = 1.0, data_timeout: float | None = None,
                 backoff_initial: float = 0.05, backoff_max: float = 1.0) -> None:
        if Format(data_format) not in POSE_FORMATS:
            raise ValueError(f"data format {Format(data_format).name} carries no pose")
        self.host, self.port = host, int(port)
        self.rate_hz = clamp_rate(rate_hz)
        self.data_format = Format(data_format)
        self.transform = transform or TrackerToRoom()
        self.buttons = buttons
        self.connect_timeout = connect_timeout
        self.reply_timeout = reply_timeout
        # Ten missed cycles (at least 0.25 s) without data: the stream is stalled.
        self.data_timeout = data_timeout or max(0.25, 10.0 / self.rate_hz)
        self.backoff_initial, self.backoff_max = backoff_initial, backoff_max
        self.counters = TrackerCounters()
        self.system: SystemStatus | None = None
        self.birds: dict[int, BirdStatus] = {}
        self._full_scale: dict[int, float] = {}
        self._conn: _Connection | None = None
        self._closing = False
        self._expected_seq: int | None = None

    @property
    def address(self) -> str:
        """host:port of the chassis."""
        return f"{self.host}:{self.port}"

    # --- connecting and configuring ----------------------------------------------------------

    async def _connect(self) -> _Connection:
        where = self.address
        try:
            reader, writer = await asyncio.wait_for(
                asyncio.open_connection(self.host, self.port), self.connect_timeout)
        except TimeoutError as exc:
            raise ChassisTimeout(
                f"no answer from {where} within {self.connect_timeout:.1f} s: is the chassis "
                f"on, and is this its address? (check the network cable and the IP)") from exc
        except socket.gaierror as exc:
            raise ChassisUnreachable(f"cannot resolve host {self.host!r}: {exc.strerror}") \
                from exc
        except ConnectionRefusedError as exc:
            raise ChassisUnreachable(
                f"connection refused by {where}: nothing listens there. Is the chassis (or "
                f"`hypercave simulate`) running, and is the port right (MotionStar: 6000)?") \
                from exc
        except OSError as exc:
            if exc.errno in (errno.EHOSTUNREACH, errno.ENETUNREACH):
                raise ChassisUnreachable(
                    f"no route to {self.host}: check the network cable, the interface "
                    f"address and the netmask (the chassis must be on this subnet)") from exc
            raise ChassisUnreachable(f"cannot connect to {where}: {exc.strerror or exc}") \
                from exc
        sock = writer.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return _Connection(reader, writer, self.counters)

    async def _wake(self, conn: _Connection) -> None:
        try:
            rsp = await conn.request(Msg.WAKE_UP, Msg.RSP_WAKE_UP, self.reply_timeout)
            if rsp.header.error_code == 0:
                return
            why = f"error {rsp.header.error_code}"
        except ChassisRefused as exc:  # some answer RSP_ILLEGAL while still awake
            why = str(exc)
        log.info("tracker: wake-up answered with %s: shutting down and waking again", why)
        await self._shutdown(conn)
        rsp = await conn.request(Msg.WAKE_UP, Msg.RSP_WAKE_UP, self.reply_timeout)
        if rsp.header.error_code:
            raise ChassisRefused(f"the chassis will not wake up (error code "
                                 f"{rsp.header.error_code}) even after a shutdown: power-cycle it")

    async def _shutdown(self, conn: _Connection) -> None:
        try:  # some servers never answer RSP_SHUT_DOWN
            await conn.request(Msg.SHUT_DOWN, Msg.RSP_SHUT_DOWN, SHUTDOWN_RESPONSE_WAIT_S)
        except ChassisTimeout:
            self.counters.timeouts -= 1  # expected of such servers, not a fault

    async def _configure(self, conn: _Connection) -> None:
        rsp = await conn.request(Msg.GET_STATUS, Msg.RSP_GET_STATUS, self.reply_timeout)
        try:
            system = decode_system_status(rsp.body)
        except ProtocolError as exc:
            raise ChassisRefused(f"the chassis sent an unreadable system status: {exc}") from exc
        if not system.usable:
            raise ChassisRefused(
                f"the chassis reports status 0x{system.all:02x} (not running, or an error bit "
                f"set): check its front panel and the FBB cabling, then power-cycle it")
        if abs(system.measurement_rate_hz - self.rate_hz) > 1e-3:
            block = replace(system, measurement_rate_hz=self.rate_hz)
            rsp = await conn.request(Msg.SEND_SETUP, Msg.RSP_SEND_SETUP, self.reply_timeout,
                                     body=block.encode())
            if rsp.header.error_code:
                raise ChassisRefused(f"the chassis refused the rate {self.rate_hz:g} Hz "
                                     f"(error code {rsp.header.error_code})")
            system = block
        self.system = system
        addresses = system.sensor_addresses()
        if not addresses:
            raise NoSensorsFound(f"no sensors found on {self.address}: is the transmitter on, "
                                 f"and are the sensors plugged in?")
        birds: dict[int, BirdStatus] = {}
        for addr in addresses:
            rsp = await conn.request(Msg.GET_STATUS, Msg.RSP_GET_STATUS, self.reply_timeout,
                                     xtype=addr)
            if rsp.header.error_code or len(rsp.body) < 70:
                log.warning("tracker: no status for address %d (error %d): skipped", addr,
                            rsp.header.error_code)
                continue
            bird = decode_bird_status(rsp.body)
            if not bird.has_sensor:
                continue
            want = bird.configured(self.data_format, report_rate=1, buttons=self.buttons)
            rsp = await conn.request(Msg.SEND_SETUP, Msg.RSP_SEND_SETUP, self.reply_timeout,
                                     xtype=addr, body=want.encode())
            if rsp.header.error_code:
                raise ChassisRefused(f"the chassis refused the setup of the sensor at address "
                                     f"{addr} (error code {rsp.header.error_code})")
            birds[addr] = want
        if not birds:
            raise NoSensorsFound(f"no sensors found on {self.address}: is the transmitter on?")
        self.birds = birds
        self._full_scale = {a: float(b.full_scale) for a, b in birds.items()}
        for a, b in birds.items():
            if b.unit_code not in POSITION_UNIT_METRES:
                log.warning("tracker: sensor %d reports unit code %d; read as inches", a,
                            b.unit_code)

    async def open(self) -> None:
        """Connect, wake, configure and start the stream (raises TrackerError subclasses)."""
        conn = await self._connect()
        try:
            await self._wake(conn)
            await self._configure(conn)
            rsp = await conn.request(Msg.RUN_CONTINUOUS, Msg.RSP_RUN_CONTINUOUS,
                                     self.reply_timeout)
        except BaseException:
            await conn.close()
            raise
        self._expected_seq = (rsp.header.sequence + 1) & 0xFFFF
        self._conn = conn
        self.counters.connects += 1
        self.counters.connected = True
        log.info("tracker: streaming from %s at %g Hz, sensors %s", self.address, self.rate_hz,
                 sorted(self.birds))

    async def close(self) -> None:
        """Stop the stream, shut the chassis down politely, close the connection."""
        self._closing = True
        conn, self._conn = self._conn, None
        self.counters.connected = False
        if conn is None:
            return
        if conn.busy:
            # samples() is reading this connection in another task: only close the socket
            # (two readers on one stream is an error); that task then ends its iteration.
            await conn.close()
            return
        try:
            await conn.request(Msg.STOP_DATA, Msg.RSP_STOP_DATA, self.reply_timeout)
            await self._shutdown(conn)
        except (TrackerError, OSError):
            pass
        finally:
            await conn.close()

    async def _drop_connection(self) -> None:
        conn, self._conn = self._conn, None
        self.counters.connected = False
        if conn is not None:
            await conn.close()

    # --- data --------------------------------------------------------------------------------

    def _count_sequence(self, seq: int) -> None:
        expected = self._expected_seq
        if expected is not None and seq != expected:
            gap = (seq - expected) & 0xFFFF
            if gap < 0x8000:
                self.counters.lost += gap
            else:
                self.counters.repeated += 1
        self._expected_seq = (seq + 1) & 0xFFFF
        self.counters.last_sequence = seq

    def sample_from_packet(self, packet: Packet, received: float) -> Sample | None:
        """The Sample of one data packet (None when no record carried a usable pose)."""
        try:
            records = decode_records(packet.body)
        except ProtocolError as exc:
            self.counters.protocol_errors += 1
            log.warning("tracker: unreadable data packet %d skipped: %s",
                        packet.header.sequence, exc)
            return None
        self._count_sequence(packet.header.sequence)
        poses: list[Record] = []
        buttons: dict[int, int] = {}
        for rec in records:
            if rec.address not in self.birds:
                self.counters.unknown_addresses += 1
                raise _Reconfigure(f"a record from address {rec.address}, which is not a "
                                   f"configured sensor: reconfiguring")
            if rec.format == Format.BAD_DATA:
                self.counters.bad_records += 1
                continue
            if rec.format == Format.FEEDTHROUGH:
                buttons[rec.address] = rec.feedthrough_buttons
                continue
            if rec.format != self.data_format:
                self.counters.format_mismatch += 1
                if self.counters.format_mismatch in (1, 100, 10000):
                    log.warning("tracker: sensor %d sends format %d, configured %s",
                                rec.address, rec.format, self.data_format.name)
                if rec.format not in POSE_FORMATS:
                    continue
            poses.append(rec)
            if rec.buttons is not None:
                buttons[rec.address] = rec.buttons
        missing = len(self.birds) - len({r.address for r in records})
        if missing > 0:
            self.counters.missing_records += missing
        if not poses:
            return None
        sensors: list[SensorPose] = []
        by_format: dict[int, list[Record]] = {}
        for rec in poses:
            by_format.setdefault(rec.format, []).append(rec)
        for group in by_format.values():
            pos, quat = room_poses(group, self.transform, self._full_scale)
            for rec, p, q in zip(group, pos, quat, strict=True):
                sensors.append(SensorPose(rec.address, p, q, buttons.get(rec.address, 0)))
        if len(by_format) > 1:
            sensors.sort(key=lambda s: s.address)
        return Sample(received, packet.header.timestamp, packet.header.sequence,
                      self.counters.lost, tuple(sensors))

    async def _session_samples(self) -> AsyncIterator[Sample]:
        await self.open()
        conn = self._conn
        assert conn is not None
        while not self._closing:
            packet = await conn.next_packet(self.data_timeout, "data")
            received = time.monotonic()
            if packet.type not in DATA_CODES:
                self.counters.other_packets += 1
                continue
            sample = self.sample_from_packet(packet, received)
            if sample is not None:
                self.counters.note_sample(received)
                yield sample

    async def samples(self, *, reconnect: bool = True,
                      first_error_fatal: bool = False) -> AsyncIterator[Sample]:
        """Samples for as long as the caller iterates, reconnecting after any broken session.

        With `first_error_fatal`, a failure before the first sample is raised (an operator
        checking the wiring wants the reason, not a retry loop); with `reconnect=False` every
        failure is raised.
        """
        self._closing = False
        backoff = self.backoff_initial
        got_any = False
        try:
            while not self._closing:
                try:
                    async for sample in self._session_samples():
                        got_any = True
                        backoff = self.backoff_initial
                        yield sample
                    return
                except _Reconfigure as exc:
                    log.warning("tracker: %s", exc)
                    self.counters.last_error = str(exc)
                    await self._drop_connection()
                    self.counters.reconnects += 1
                    continue  # at once: the chassis is there, only its set-up changed
                except (TrackerError, OSError) as exc:
                    self.counters.last_error = str(exc)
                    await self._drop_connection()
                    if self._closing:
                        return  # close() from another task broke the stream on purpose
                    if not reconnect or (first_error_fatal and not got_any):
                        raise
                    log.warning("tracker: %s; reconnecting in %.2f s", exc, backoff)
                await asyncio.sleep(backoff)
                backoff = min(self.backoff_max, backoff * 2.0)
                self.counters.reconnects += 1
        finally:
            await self.close()
