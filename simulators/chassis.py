"""A simulated MotionStar chassis on TCP that looks to a real driver like the spec's chassis.

ERC at FBB address 1, sensors at 2, 3, 4, ... (head, left hand, right hand); system and bird
status and setup; single shot, run continuous, stop, shut down; header timestamps; sequence
numbers echoed in responses and counted up in data packets; faults on demand.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import random
import time
from dataclasses import dataclass, replace

import numpy as np

from protocol.motionstar import (
    BirdStatus,
    ErrorCode,
    Format,
    Msg,
    ProtocolError,
    Record,
    StreamReassembler,
    SystemStatus,
    TrackerToRoom,
    decode_bird_status,
    decode_system_status,
    encode_packet,
    encode_records,
)
from protocol.motionstar.choices import SIMULATOR_ANSWERS_SHUTDOWN
from protocol.motionstar.codes import (
    FORMAT_WORDS,
    ID_6DERC,
    ID_MOTIONSTAR,
    ID_WIRELESS,
    parse_setup_format_byte,
)
from protocol.motionstar.poses import pose_records
from protocol.motionstar.status import clamp_rate
from simulators.faults import Fault, FaultSchedule
from simulators.motion import Floor, MotionScript, make_script
from simulators.schedule import Ticker

log = logging.getLogger(__name__)

ERC_ADDRESS = 1
FIRST_SENSOR_ADDRESS = 2
#: When the motion script's t = 0 is: the simulator's start, or each start of the stream.
SCRIPT_CLOCKS = ("start", "stream")
_REQUESTS = {Msg.WAKE_UP, Msg.SHUT_DOWN, Msg.GET_STATUS, Msg.SEND_SETUP, Msg.SINGLE_SHOT,
             Msg.RUN_CONTINUOUS, Msg.STOP_DATA, Msg.SEND_DATA, Msg.SYNC_SEQUENCE}


@dataclass
class ChassisCounters:
    """What the simulated chassis has done, for tests and its status line."""

    connections: int = 0
    data_packets: int = 0
    dropped: int = 0
    bad_requests: int = 0
    garbage_bytes: int = 0


class SimulatedChassis:
    """The chassis: shared state (awake, rate, birds) and one TCP session at a time."""

    def __init__(self, script: MotionScript | str = "walk", *, sensors: int = 3,
                 rate_hz: float = 80.0, seed: int = 0, faults: FaultSchedule | None = None,
                 transform: TrackerToRoom | None = None, buttons: bool = True,
                 wireless: bool = False, answer_shutdown: bool = SIMULATOR_ANSWERS_SHUTDOWN,
                 spin_s: float = 0.0015, record_sends: bool = False,
                 transmitter_on: bool = True, illegal_wake_when_awake: bool = False,
                 floor: Floor | None = None, script_clock: str = "start") -> None:
        if script_clock not in SCRIPT_CLOCKS:
            raise ValueError(f"script_clock must be one of {', '.join(SCRIPT_CLOCKS)}, "
                             f"got {script_clock!r}")
        self.script = make_script(script, sensors=sensors, seed=seed, floor=floor) \
            if isinstance(script, str) else script
        self.sensors = self.script.sensors
        self.rate_hz = clamp_rate(rate_hz)
        self.transform = transform or TrackerToRoom()
        self.faults = faults or FaultSchedule()
        self.answer_shutdown = answer_shutdown
        self.spin_s = spin_s
        self.counters = ChassisCounters()
        # With the transmitter off the birds report no sensor (a client must say so).
        self.transmitter_on = transmitter_on
        # How a chassis still awake from an earlier session answers WAKE_UP: RSP_WAKE_UP with
        # an error code (default), or RSP_ILLEGAL (servers differ; clients must survive both).
        self.illegal_wake_when_awake = illegal_wake_when_awake
        self.awake = False
        self.data_sequence = 0
        # "stream": every client that starts the stream meets the visitor at the script's
        # start, as a server of its own in-process simulated tracker would
        self.script_clock = script_clock
        self.started = time.monotonic()
        self.send_log: collections.deque[tuple[int, float, float]] = collections.deque(
            maxlen=1_000_000 if record_sends else 0)
        self._rng = random.Random(seed)
        self._missing_until: dict[int, float] = {}
        self._bad_next: set[int] = set()
        self._server: asyncio.base_events.Server | None = None
        self._session: _Session | None = None
        self.erc = BirdStatus(status=0x43, id=ID_6DERC, data_format=0x00, report_rate=1,
                              scaling=0, fbb_address=ERC_ADDRESS, transmitter_type=0x90)
        ident = ID_WIRELESS if wireless else ID_MOTIONSTAR
        self.birds = {}
        for k in range(self.sensors):
            addr = FIRST_SENSOR_ADDRESS + k
            with_buttons = buttons and k in (1, 2)  # the hands carry buttons
            status = (0x4C if with_buttons else 0x44) if transmitter_on else 0x40
            self.birds[addr] = BirdStatus(status=status, id=ident,
                                          data_format=0x64, report_rate=1, scaling=0x0090,
                                          fbb_address=addr)

    # --- state -------------------------------------------------------------------------------

    @property
    def uptime(self) -> float:
        """Seconds since the chassis was made, or since the stream last started with
        script_clock "stream" (the clock of the motion script and the faults)."""
        return time.monotonic() - self.started

    @property
    def port(self) -> int:
        """The TCP port listened on (after `start`)."""
        assert self._server is not None, "start() the chassis first"
        return self._server.sockets[0].getsockname()[1]

    def system_status(self) -> SystemStatus:
        """The system status block as sent for GET_STATUS xtype 0."""
        devices = bytes([0xD1] + [0xE0 if self.transmitter_on else 0xC0] * self.sensors)
        return SystemStatus(all=0x84, flock_number=len(devices), server_number=1,
                            transmitter_number=(ERC_ADDRESS << 4), measurement_rate_hz=self.rate_hz,
                            chassis_number=1, chassis_devices=len(devices), first_address=1,
                            devices=devices)

    def inject(self, kind: str, value: float | None = None, extra: float | None = None) -> None:
        """Fire a fault before the next data packet (see simulators.faults)."""
        self.faults.inject(kind, value, extra)

    def data_body(self, t: float, cycle: int = 0) -> bytes:
        """The records of one measurement cycle at motion time t."""
        poses = self.script.poses(t)
        records: list[Record] = []
        groups: dict[int, list[int]] = {}  # format -> sensor indices, encoded together
        for k in range(self.sensors):
            addr = FIRST_SENSOR_ADDRESS + k
            bird = self.birds[addr]
            if self._missing_until.get(addr, 0.0) > t or cycle % max(1, bird.report_rate):
                continue
            fmt = bird.format
            if fmt == Format.NONE:
                continue
            if addr in self._bad_next:
                self._bad_next.discard(addr)
                buttons = int(poses.buttons[k]) if bird.appends_buttons else None
                records.append(Record(addr, Format.BAD_DATA, (0,) * FORMAT_WORDS[fmt], buttons))
                continue
            groups.setdefault(int(fmt), []).append(k)
        for fmt, idx in groups.items():
            birds = [self.birds[FIRST_SENSOR_ADDRESS + k] for k in idx]
            records += pose_records(
                [b.fbb_address for b in birds], Format(fmt), poses.positions_m[idx],
                poses.quaternions_wxyz[idx], self.transform,
                full_scale=np.array([b.full_scale for b in birds], dtype=np.float64),
                buttons=[int(poses.buttons[k]) if b.appends_buttons else None
                         for k, b in zip(idx, birds, strict=True)])
        records.sort(key=lambda r: r.address)  # ascending FBB address on the wire
        return encode_records(records)

    def _address(self, value: float) -> int:
        addr = int(value)
        return addr if addr in self.birds else max(self.birds)

    # --- network -----------------------------------------------------------------------------

    async def start(self, host: str = "127.0.0.1", port: int = 0) -> int:
        """Listen on host:port (0: any free port); return the port."""
        self._server = await asyncio.start_server(self._accept, host, port)
        return self.port

    async def close(self) -> None:
        """Stop listening and drop the session."""
        if self._session is not None:
            await self._session.close()
            self._session = None
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        # A chassis serves one host: a new connection replaces the old (e.g. a client that
        # reconnects after a broken stream the old socket has not noticed yet).
        if self._session is not None:
            await self._session.close()
        self.counters.connections += 1
        session = _Session(self, reader, writer)
        self._session = session
        try:
            await session.run()
        except (ConnectionError, OSError) as exc:
            log.info("simulator: client connection lost: %s", exc)
        finally:
            await session.close()
            if self._session is session:
                self._session = None

    async def serve_forever(self) -> None:
        """Serve until cancelled."""
        assert self._server is not None
        await self._server.serve_forever()


class _Session:
    """One TCP connection: requests in, responses and the data stream out."""

    #: The records of a cycle are encoded this long before its tick.
    ENCODE_LEAD_S = 0.004

    def __init__(self, chassis: SimulatedChassis, reader: asyncio.StreamReader,
                 writer: asyncio.StreamWriter) -> None:
        self.c = chassis
        self.reader, self.writer = reader, writer
        self.stream_task: asyncio.Task | None = None
        self.last_client_seq: int | None = None
        self.closed = False

    async def close(self) -> None:
        self.closed = True
        await self.stop_stream()
        if not self.writer.is_closing():
            self.writer.close()
        try:
            await asyncio.wait_for(self.writer.wait_closed(), 0.5)
        except (TimeoutError, OSError):
            pass

    async def stop_stream(self) -> None:
        task, self.stream_task = self.stream_task, None
        if task is not None and task is not asyncio.current_task():
            task.cancel()
            try:
                await task
            except (asyncio.CancelledError, OSError):
                pass

    def send(self, typ: int, seq: int, body: bytes = b"", *, xtype: int = 0,
             error: int = 0) -> None:
        now = time.time()
        secs = int(now)
        self.writer.write(encode_packet(typ, seq, body, xtype=xtype, time=secs,
                                        milliseconds=min(999, int((now - secs) * 1000)),
                                        error_code=error))

    async def run(self) -> None:
        reasm = StreamReassembler()
        while not self.closed:
            data = await self.reader.read(4096)
            if not data:
                return
            reasm.feed(data)
            while True:
                try:
                    packet = reasm.next_packet()
                except ProtocolError as exc:
                    self.c.counters.bad_requests += 1
                    log.info("simulator: bad bytes from the client: %s", exc)
                    continue
                if packet is None:
                    break
                await self.handle(packet.header.type, packet.header.sequence,
                                  packet.header.xtype, packet.body)
            await self.writer.drain()

    def _sequence_error(self, seq: int) -> int:
        last, self.last_client_seq = self.last_client_seq, seq
        if last is None:
            return 0
        gap = (seq - last - 1) & 0xFFFF
        if gap == 0xFFFF:
            return ErrorCode.SEQUENCE_REPEATED
        if gap == 0 or gap > 0x8000:
            return 0
        return ErrorCode.ONE_MISSING if gap == 1 else (
            ErrorCode.TWO_OR_MORE_MISSING if gap < 10 else ErrorCode.MANY_MISSING)

    async def handle(self, typ: int, seq: int, xtype: int, body: bytes) -> None:
        c = self.c
        err = self._sequence_error(seq)
        if typ not in _REQUESTS:
            self.send(Msg.RSP_ILLEGAL, seq, error=ErrorCode.UNEXPECTED_TYPE)
            return
        if typ == Msg.WAKE_UP:
            if c.awake:  # still awake from an earlier session: the client must shut down first
                self.send(Msg.RSP_ILLEGAL if c.illegal_wake_when_awake else Msg.RSP_WAKE_UP, seq,
                          error=ErrorCode.UNEXPECTED_TYPE)
            else:
                c.awake = True
                self.send(Msg.RSP_WAKE_UP, seq, error=err)
            return
        if typ == Msg.SHUT_DOWN:
            await self.stop_stream()
            c.awake = False
            if c.answer_shutdown:
                self.send(Msg.RSP_SHUT_DOWN, seq)
            return
        if not c.awake:
            self.send(Msg.RSP_ILLEGAL, seq, error=ErrorCode.NOT_READY)
            return
        if typ == Msg.GET_STATUS:
            if xtype == 0:
                self.send(Msg.RSP_GET_STATUS, seq, c.system_status().encode(), error=err)
            elif xtype == ERC_ADDRESS:
                self.send(Msg.RSP_GET_STATUS, seq, c.erc.encode(), xtype=xtype, error=err)
            elif xtype in c.birds:
                self.send(Msg.RSP_GET_STATUS, seq, c.birds[xtype].encode(), xtype=xtype,
                          error=err)
            else:
                self.send(Msg.RSP_GET_STATUS, seq, xtype=xtype, error=ErrorCode.NO_SUCH_DEVICE)
        elif typ == Msg.SEND_SETUP:
            self.send(Msg.RSP_SEND_SETUP, seq, xtype=xtype, error=self.setup(xtype, body) or err)
        elif typ == Msg.SINGLE_SHOT:
            self.send_data(seq, c.uptime)
        elif typ == Msg.RUN_CONTINUOUS:
            await self.stop_stream()
            if c.script_clock == "stream":
                c.started = time.monotonic()
            self.send(Msg.RSP_RUN_CONTINUOUS, seq, error=err)
            c.data_sequence = (seq + 1) & 0xFFFF
            self.stream_task = asyncio.create_task(self.stream())
        elif typ == Msg.STOP_DATA:
            await self.stop_stream()
            self.send(Msg.RSP_STOP_DATA, seq, error=err)
        elif typ == Msg.SEND_DATA:
            self.send(Msg.RSP_SEND_DATA, seq, error=err)
        elif typ == Msg.SYNC_SEQUENCE:
            c.data_sequence = 0
            self.send(Msg.RSP_SYNC_SEQUENCE, seq, error=err)

    def setup(self, xtype: int, body: bytes) -> int:
        """Apply a SEND_SETUP block; the error code to answer with (0 when accepted)."""
        c = self.c
        try:
            if xtype == 0:
                c.rate_hz = clamp_rate(decode_system_status(body).measurement_rate_hz)
                return 0
            if xtype not in c.birds:
                return ErrorCode.NO_SUCH_DEVICE
            block = decode_bird_status(body)
            parse_setup_format_byte(block.data_format)
            if block.report_rate < 1:
                return ErrorCode.ILLEGAL_SETUP
        except (ProtocolError, ValueError):
            return ErrorCode.ILLEGAL_SETUP
        old = c.birds[xtype]
        c.birds[xtype] = replace(old, setup=block.setup, data_format=block.data_format,
                                 report_rate=block.report_rate, hemisphere=block.hemisphere)
        return 0

    def send_data(self, seq: int, t: float, body: bytes | None = None) -> None:
        self.send(Msg.DATA_PACKET_MULTI, seq, self.c.data_body(t) if body is None else body)

    async def stream(self) -> None:
        """One DATA_PACKET_MULTI per measurement cycle, on the monotonic grid."""
        c = self.c
        ticker = Ticker(c.rate_hz, spin_s=c.spin_s)
        cycle = 0
        drop = 0
        while not self.writer.is_closing():
            # Encode the cycle's records shortly before its tick, not right after the previous
            # write, so the client has the CPU while it decodes (2 cores are easily shared).
            lead = ticker.next_due - self.ENCODE_LEAD_S - time.monotonic()
            if lead > 0:
                await asyncio.sleep(lead)
            body = c.data_body(ticker.next_due - c.started, cycle)
            due = await ticker.wait()
            for fault in c.faults.due(c.uptime):
                if fault.kind == "drop":
                    drop += max(1, int(fault.value))
                elif fault.kind == "stall":
                    await asyncio.sleep(fault.value)
                    ticker.restart()
                elif fault.kind == "garbage":
                    n = max(1, int(fault.value))
                    self.writer.write(bytes(c._rng.randrange(256) for _ in range(n)))
                    c.counters.garbage_bytes += n
                elif fault.kind == "disconnect":
                    packet = self._data_packet(body)
                    self.writer.write(packet[:len(packet) // 2])
                    await self.writer.drain()
                    self.writer.close()
                    return
                elif fault.kind == "bad":
                    c._bad_next.add(c._address(fault.value))
                    body = c.data_body(due - c.started, cycle)
                elif fault.kind == "missing":
                    c._missing_until[c._address(fault.value)] = c.uptime + fault.extra
                    body = c.data_body(due - c.started, cycle)
            seq = c.data_sequence
            c.data_sequence = (seq + 1) & 0xFFFF
            if drop:
                drop -= 1
                c.counters.dropped += 1
            elif body:
                packet = self._data_packet(body, seq)
                c.send_log.append((seq, time.monotonic(), due))
                self.writer.write(packet)
                c.counters.data_packets += 1
            cycle += 1
            if self.writer.transport.get_write_buffer_size() > 1 << 20:
                await self.writer.drain()  # a client that stopped reading: do not grow forever

    def _data_packet(self, body: bytes, seq: int | None = None) -> bytes:
        now = time.time()
        secs = int(now)
        return encode_packet(Msg.DATA_PACKET_MULTI, self.c.data_sequence if seq is None else seq,
                             body, time=secs, milliseconds=min(999, int((now - secs) * 1000)))


async def run_chassis(chassis: SimulatedChassis, host: str, port: int,
                      duration_s: float | None = None) -> None:
    """Serve `chassis` on host:port for `duration_s` seconds (None: until cancelled)."""
    await chassis.start(host, port)
    try:
        if duration_s is None:
            await chassis.serve_forever()
        else:
            await asyncio.sleep(duration_s)
    finally:
        await chassis.close()


__all__ = ["ChassisCounters", "Fault", "FaultSchedule", "SimulatedChassis", "run_chassis"]
