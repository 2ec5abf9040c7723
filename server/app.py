"""`ServerApp`: the whole server pipeline in one asyncio task group, startable in process.

    tracker source --Sample--> [latest-value slot] --> mapping -> scene -> encode --> broadcast

The tracker task only stores the newest sample and wakes the frame task; it never waits for
geometry. The frame task takes the newest sample (samples that arrived while the previous frame
was computing are superseded and counted, never queued) and runs mapping, scene and encoding:
inline when the last frame took under half the tracker period (a thread hop costs more
than that under the GIL), else in a worker thread, so that a heavy frame never stops the loop
from reading the tracker and writing to the screens.
Each frame is encoded once and handed to the broadcaster, which puts the same bytes in every
client's one-frame slot.

A control's object is checked before the mapper sees it: a registered object, next / previous
and a file already loaded go through; `file:NAME` is read from the operator's data folder
(`server.datafiles`) in a daemon thread, so neither the loop nor a stop waits for it, and its
object control follows once it is read; anything else is answered with one `error` to the
client that sent it (no server path, no file content) and one line in the operator's log.

When the tracker goes quiet (disconnected, reconnecting, stalled) for `lost_after_s`, frames keep
coming at `lost_frame_interval_s` with `tracking: lost` and the view held; the tracker client
reconnects by itself, and a source whose iterator ends or fails is restarted after a second:
nothing the tracker does makes the server exit.

In process (what `hypercave demo` does)::

    app = ServerApp(ServerConfig(tracker="sim", listen="127.0.0.1:0"))
    await app.start()            # binds; app.url is ws://127.0.0.1:PORT
    ...                          # connect viewers to app.url
    await app.stop()

From a thread that is not running asyncio (a window's main loop): `ServerThread(config)
.start()` ... `.stop()`; `run_server(config)` is `hypercave serve` (until Ctrl-C / SIGTERM).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import json
import logging
import math
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from protocol.display import Control, ErrorCode, Frame, Head, Status, ViewState, encode
from server.broadcast import BroadcastConfig, Broadcaster, p50_p99
from server.config import ServerConfig
from server.datafiles import FILE_PREFIX, DataFolder, ObjectRefused, public_name
from server.fourd.mesh import GeometryError
from server.scene import Scene
from server.scene_config import SCREEN_LIGHT, SceneConfig

log = logging.getLogger("hypercave.server")
#: Frames whose level's cells are remembered, to date the displays' render reports (stats
#: come back a few frames late; 80 Hz for several seconds).
_FRAME_CELLS_KEPT = 1024


@dataclass
class AppCounters:
    """What the pipeline did since it started."""

    samples: int = 0  # samples the tracker source yielded
    processed: int = 0  # samples that became a frame
    superseded: int = 0  # samples replaced by a newer one before a frame could use them
    frames: int = 0  # frames published (tracked and lost)
    lost_frames: int = 0  # frames published while the tracker was quiet
    frame_errors: int = 0  # frames that could not be computed (logged, skipped)
    control_errors: int = 0
    objects_refused: int = 0  # object requests answered with an error (unknown, refused, bad)
    files_loaded: int = 0  # file objects read for a control client
    source_restarts: int = 0
    compute_ms: deque = field(default_factory=lambda: deque(maxlen=2048), repr=False)


@dataclass
class StatusFigures:
    """One reading of the live figures (the status line, --log-json and the monitors')."""

    time: float
    tracker_rate_hz: float
    lost_packets: int
    tracker_connected: bool
    frames_per_s: float
    frame_id: int
    clients: int
    displays: int
    latency_p50_ms: float | None
    latency_p99_ms: float | None
    compute_p50_ms: float | None
    compute_p99_ms: float | None
    superseded: int
    frames_replaced: int
    malformed: int
    tracking: str
    object_name: str
    mode: str
    resolution: int
    error_px: float
    lod_bound: str = ""  # why the level is what it is: error, cells, budget, fixed
    light: str = "diffuse"  # the light mode shown (protocol.display.LIGHTING_MODES)
    building: bool = False  # a finer or coarser mesh is being built
    refused: int = 0  # control messages refused: no token, over the rate, an object refused
    controls_limited: int = 0  # control messages dropped over a client's rate
    flood_disconnects: int = 0  # clients closed for flooding control

    def line(self) -> str:
        """The one-line terminal form."""
        def ms(v: float | None) -> str:
            return "-" if v is None else f"{v:.2f}"

        return (f"tracker {self.tracker_rate_hz:5.1f} Hz lost {self.lost_packets} | "
                f"frames {self.frames_per_s:5.1f}/s #{self.frame_id} superseded "
                f"{self.superseded} | clients {self.clients} | latency p50 "
                f"{ms(self.latency_p50_ms)} p99 {ms(self.latency_p99_ms)} ms | compute p50 "
                f"{ms(self.compute_p50_ms)} ms | {self.tracking} | {self.object_name} "
                f"{self.mode} res {self.resolution} ({self.error_px:.2f} px, {self.lod_bound}) "
                f"light {self.light}"
                f"{', building' if self.building else ''}"
                f"{f' | control refused {self.refused}' if self.refused else ''}")

    def as_dict(self) -> dict[str, Any]:
        """The --log-json form."""
        return dict(self.__dict__)


def mapping_config(config: ServerConfig) -> Any:
    """The MappingConfig this server configuration asks for (home and R from the room's
    staging unless the file sets them)."""
    from server.mapping import MappingConfig

    staging = config.staging()
    return MappingConfig(object_name=config.object_name, mode=config.mode,
                         **{"home_m": staging.home_m, "radius_m": staging.radius_m,
                            **config.mapping})


def orientation_controls(normal: Any) -> list:
    """Rotations in the xw, yw, zw planes (in that order) that turn the unit `normal` onto
    (0, 0, 0, 1): applied to the object, the home view meets it along `normal`."""
    from server.mapping import Command

    u = np.asarray(normal, dtype=np.float64).reshape(4)
    length = float(np.linalg.norm(u))
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"slice normal must be a non-zero 4D vector, got {normal!r}")
    x, y, z, w = u / length
    controls = []
    for plane, a in (("xw", x), ("yw", y), ("zw", z)):
        # In the (a, w) plane a rotation by atan2(a, w) sends a to 0 and w to hypot(a, w).
        angle = math.atan2(a, w)
        if angle != 0.0:
            controls.append(Command("rotate", plane=plane, amount=angle))
        w = math.hypot(a, w)
    return controls


def scene_config(config: ServerConfig) -> SceneConfig:
    """The SceneConfig this server configuration asks for (placement from the room's staging,
    LOD from the largest wall)."""
    staging = config.staging()
    _, _, _, px_per_m = config.largest_wall()
    mapping = mapping_config(config)
    eye_distance = mapping.eye_distance.neutral
    return SceneConfig.from_settings(
        config, px_per_m=px_per_m, center_m=staging.object_center_m,
        object_radius_m=staging.object_radius_m, reference_eye_distance=eye_distance,
        slice_depth_range=(min(mapping.slice_depth.at_low, mapping.slice_depth.at_high),
                           max(mapping.slice_depth.at_low, mapping.slice_depth.at_high)),
        display_hz=config.display_hz or config.rate_hz,
        light=replace(SCREEN_LIGHT, **config.light) if config.light else SCREEN_LIGHT,
    )


class ServerApp:
    """Tracker -> mapping -> scene -> broadcast, as asyncio tasks; see the module docstring."""

    def __init__(
        self,
        config: ServerConfig | None = None,
        *,
        source: Any = None,
        status_out: TextIO | None = None,
        lost_frame_interval_s: float = 0.1,
    ) -> None:
        from server.mapping import Mapper

        self.config = config or ServerConfig()
        cfg = self.config
        cfg.secure()
        host, port = cfg.listen_host_port()
        self._source_given = source is not None
        self.source = source if source is not None else self._open_source()
        scene = scene_config(cfg)
        self.broadcaster = Broadcaster(BroadcastConfig(
            host=host, port=port, control_token=cfg.control_token, sync=cfg.sync,
            sync_timeout_s=cfg.sync_timeout_s, tracker_rate_hz=cfg.rate_hz,
            display_hz=scene.display_hz, scene=public_name(cfg.object_name), mode=cfg.mode,
            room=cfg.room(),
            allowed_origins=tuple(cfg.allowed_origins),
            max_connections_per_address=cfg.max_connections_per_address,
            max_controls_per_s=cfg.max_controls_per_s, ssl=cfg.tls_context(),
            http=self._web_client().respond,
            poses=getattr(self.source, "offer_pose", None),  # --tracker browser
        ))
        if cfg.exposed_in_clear():
            log.warning("the control token crosses the network in clear: give the server a "
                        "certificate (tls_cert, tls_key) so screens connect with wss://")
        self.mapper = Mapper(mapping_config(cfg))
        if cfg.slice_normal is not None:
            for control in orientation_controls(cfg.slice_normal):
                self.mapper.apply(control)
        # finer or coarser meshes are built here while the frames keep the one in use
        # Two: a new object's first mesh need not wait behind a level of detail being built.
        self._lod_builder = ThreadPoolExecutor(2, thread_name_prefix="hypercave-lod")
        self.scene = Scene(scene, builder=self._lod_builder)
        self.files = DataFolder(Path(cfg.data_dir) if cfg.data_dir else None,
                                cfg.max_file_bytes)
        if cfg.object_name.startswith(FILE_PREFIX):
            # The operator's own file, named on their command line or in their file: anywhere,
            # read now, so a broken one stops the start with its line named.
            from server.fourd.readers import read_shape

            self.scene.add_file_object(cfg.object_name, read_shape(
                cfg.object_name[len(FILE_PREFIX):], cfg.max_file_bytes))
        self._loading: str | None = None  # the file object being read for a client
        self._loaded_controls: list[Control] = []  # object controls of files just read
        self._refusals_logged: deque[float] = deque(maxlen=10)
        self._refusals_suppressed = 0
        self.counters = AppCounters()
        self.status_out = status_out
        self.lost_frame_interval_s = lost_frame_interval_s
        self.figures: StatusFigures | None = None
        self._latest: Any = None
        self._latest_count = 0
        self._used_count = 0
        self._wake = asyncio.Event()
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="hypercave-frame")
        self._tasks: list[asyncio.Task] = []
        self._next_frame_id = 0
        self._frame_cells: dict[int, int] = {}  # frame id -> cells of the level it showed
        self._last_out: Any = None
        self._last_sample: Any = None
        self._tracking = "lost"
        self._frames_at: deque[float] = deque(maxlen=400)
        self._error_logged = 0.0
        self._started = False
        self._stopping = False
        # Frames computing in under half the tracker period run inline; the first
        # frame (shapes being built) and any slower one go to the worker thread.
        self._inline_limit_ms = 500.0 / self.config.rate_hz
        self._last_compute_ms = math.inf

    @staticmethod
    def _web_client() -> Any:
        # the browser page on the display port (server/webclient.py)
        from server.webclient import WebClient

        return WebClient()

    def _open_source(self) -> Any:
        from server.tracking import open_source

        transform = None
        if self.config.tracker_to_room:
            from protocol.motionstar import TrackerToRoom

            transform = TrackerToRoom.from_config(self.config.tracker_to_room)
        return open_source(self.config.tracker, rate_hz=self.config.rate_hz,
                           transform=transform, floor=self.config.staging().floor())

    # ------------------------------------------------------------------ lifecycle

    async def start(self) -> None:
        """Bind the display server and start the tracker, frame and status tasks."""
        await self.broadcaster.start()
        self._started = True
        if self.config.gc_freeze:
            # Everything built so far (modules, shapes, tables) lives as long as the server:
            # out of the collector's sight, a full collection no longer walks it mid-frame.
            gc.collect()
            gc.freeze()
        self._tasks = [
            asyncio.create_task(self._tracker_loop(), name="hypercave-tracker"),
            asyncio.create_task(self._frame_loop(), name="hypercave-frames"),
            asyncio.create_task(self._status_loop(), name="hypercave-status"),
        ]
        log.info("serving %s %s to %s from tracker %s", public_name(self.config.object_name),
                 self.config.mode, self.url, self.config.tracker)
        why = self.config.staging().why
        log.info("room: %s", why)
        if self.status_out is not None and not self.config.log_json:
            # what the room chose, once, above the status lines
            self.status_out.write(f"room: {why}\n")
            # ws -> http, wss -> https: the page on the same port
            self.status_out.write(f"browser: http{self.url[2:]}/\n")
            self.status_out.flush()

    async def stop(self) -> None:
        """Stop every task, close the tracker source and every connection."""
        self._stopping = True
        self._wake.set()
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            _, pending = await asyncio.wait(self._tasks, timeout=5.0)
            for task in pending:
                log.warning("task %s did not stop within 5 s", task.get_name())
        self._tasks = []
        with contextlib.suppress(Exception):
            await self.source.close()
        await self.broadcaster.stop()
        self._executor.shutdown(wait=True, cancel_futures=True)
        # a level of detail being built runs to its end (numpy cannot be interrupted): waited
        # for, so that no build outlives the server and takes a core from what runs next
        await asyncio.to_thread(self._lod_builder.shutdown, wait=True, cancel_futures=True)

    async def __aenter__(self) -> ServerApp:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def serve_forever(self) -> None:
        """Run until cancelled (Ctrl-C); `hypercave serve` calls this."""
        await self.start()
        try:
            await asyncio.Event().wait()
        finally:
            await self.stop()

    @property
    def url(self) -> str:
        """ws://HOST:PORT where screens connect."""
        return self.broadcaster.url

    @property
    def port(self) -> int:
        """The bound port."""
        return self.broadcaster.port

    # ------------------------------------------------------------------ tracker

    async def _tracker_loop(self) -> None:
        while True:
            try:
                async for sample in self.source.samples():
                    self.counters.samples += 1
                    self._latest = sample
                    self._latest_count += 1
                    self._wake.set()
                    # Packets read together come out back to back: let the frame task take
                    # this one before the next replaces it (a real supersede needs a busy
                    # frame task, not a burst).
                    await asyncio.sleep(0)
                log.warning("tracker source ended; restarting it in 1 s")
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # noqa: BLE001 - whatever the source does, we carry on
                log.warning("tracker source failed (%s: %s); restarting it in 1 s",
                            type(exc).__name__, exc)
            self.counters.source_restarts += 1
            await asyncio.sleep(1.0)

    # ------------------------------------------------------------------ frames

    async def _frame_loop(self) -> None:
        loop = asyncio.get_running_loop()
        wait = self.config.lost_after_s
        while not self._stopping:
            try:
                # asyncio.timeout, not wait_for: 3.11's wait_for can swallow a cancel that
                # lands as the event fires (80 times a second here), and stop() would hang.
                async with asyncio.timeout(wait):
                    await self._wake.wait()
            except TimeoutError:
                # The tracker is quiet: say so, holding the view, at a low rate.
                self._tracking = "lost"
                wait = self.lost_frame_interval_s
                await self._publish(loop, None)
                continue
            self._wake.clear()
            wait = self.config.lost_after_s
            sample = self._latest
            count = self._latest_count
            # Everything the tracker yielded since the last frame but this one is superseded.
            self.counters.superseded += max(0, count - self._used_count - 1)
            self._used_count = count
            await self._publish(loop, sample)

    async def _publish(self, loop: asyncio.AbstractEventLoop, sample: Any) -> None:
        now = time.monotonic()
        for client_id, frame_id, render_ms, mesh_ms in self.broadcaster.take_renders():
            cells = self._frame_cells.get(frame_id)
            if cells is not None:
                self.scene.report_render(client_id, cells, render_ms, now, mesh_ms)
        controls = self._loaded_controls + self._screen_objects(self.broadcaster.take_controls())
        self._loaded_controls = []
        try:
            out, tracking = self._map(sample, controls)
            if self._last_compute_ms <= self._inline_limit_ms:
                # A quick frame runs right here: handing it to a thread costs more (the GIL
                # switch interval is 5 ms) than it saves.
                result = self._make_frame(out, tracking)
            else:
                # A heavy one runs in the worker thread while the loop keeps reading the
                # tracker (newest sample wins) and writing to the screens.
                result = await loop.run_in_executor(self._executor, self._make_frame, out,
                                                    tracking)
        except (GeometryError, ValueError) as exc:
            self.counters.frame_errors += 1
            now = time.monotonic()
            if now - self._error_logged > 1.0:
                log.warning("frame skipped: %s", exc)
                self._error_logged = now
            return
        frame_id, data, meshes, sensor_time, retain = result
        self.broadcaster.publish_frame(frame_id, data, meshes, sensor_time=sensor_time,
                                       retain=retain)
        self.counters.frames += 1
        self._frames_at.append(time.monotonic())
        if sample is None:
            self.counters.lost_frames += 1
        else:
            self.counters.processed += 1

    def _screen_objects(self, controls: list[tuple[int, Control]]) -> list[Control]:
        """The control messages with their object requests checked (see the module docstring):
        an object that cannot go through now is taken out of its message."""
        from server.fourd.shapes import registry

        own = self.config.object_name
        out = []
        for client_id, message in controls:
            name = message.object
            if name is not None and name != own and name == public_name(own):
                # the operator's own file object, by the name welcome gave it
                message, name = replace(message, object=own), own
            if (name is None or name in ("next", "previous") or name in registry.SPECS
                    or self.scene.has_file_object(name)):
                out.append(message)
                continue
            out.append(replace(message, object=None))
            if not name.startswith(FILE_PREFIX):
                self._refuse(client_id, ObjectRefused(
                    ErrorCode.UNKNOWN_OBJECT, f"object {name!r} unknown; known: "
                    f"{', '.join(registry.SPECS)}, or file:NAME in the data folder",
                    f"object {name!r} unknown"))
            elif self._loading is not None:
                self._refuse(client_id, ObjectRefused(
                    ErrorCode.OBJECT_REFUSED, f"object {name!r} refused: another file is being "
                    "read; ask again in a moment", f"object {name!r} refused: busy reading "
                    f"{self._loading!r}"))
            else:
                self._load_file(client_id, name)
        return out

    def _load_file(self, client_id: int, name: str) -> None:
        """Check `file:NAME` now (no read), then read and parse it in a daemon thread."""
        try:
            self.files.check(name)
        except ObjectRefused as exc:
            self._refuse(client_id, exc)
            return
        self._loading = name
        loop = asyncio.get_running_loop()

        def read() -> None:
            try:
                result: Any = self.files.load(name)
            except ObjectRefused as exc:
                result = exc
            except Exception as exc:  # noqa: BLE001 - whatever a file does, the server goes on
                result = ObjectRefused(ErrorCode.OBJECT_UNREADABLE,
                                       f"object {name!r} cannot be read",
                                       f"object {name!r}: {type(exc).__name__}")
            with contextlib.suppress(RuntimeError):  # the loop closed: the server has stopped
                loop.call_soon_threadsafe(self._file_read, client_id, name, result)

        # A daemon thread, not an executor: a stop never waits for a file being parsed.
        threading.Thread(target=read, name="hypercave-file", daemon=True).start()

    def _file_read(self, client_id: int, name: str, result: Any) -> None:
        """On the loop: a file object read for a client, or why it could not be."""
        self._loading = None
        if isinstance(result, ObjectRefused):
            self._refuse(client_id, result)
            return
        self.counters.files_loaded += 1
        self.scene.add_file_object(name, result)
        log.info("client %d: object %r read (%d vertices)", client_id, name,
                 sum(len(m.vertices) for m in result.meshes.values()))
        self._loaded_controls.append(Control(object=name))
        self._wake.set()

    def _refuse(self, client_id: int, exc: ObjectRefused) -> None:
        """Answer a refused object with one `error` (the public text) and log the detail in one
        line (past ten a second, the rest are counted into the next line)."""
        self.counters.objects_refused += 1
        self.broadcaster.reply_error(client_id, exc.code, exc.public)
        now = time.monotonic()
        logged = self._refusals_logged
        if len(logged) == logged.maxlen and now - logged[0] < 1.0:
            self._refusals_suppressed += 1
            return
        logged.append(now)
        more = self._refusals_suppressed
        self._refusals_suppressed = 0
        log.warning("client %d: %s%s", client_id, exc.detail,
                    f" ({more} more refused since, not logged)" if more else "")

    def _apply_controls(self, controls: list) -> None:
        from server.mapping import CommandError, controls_from_display

        for message in controls:
            try:
                for control in controls_from_display(message):
                    self.mapper.apply(control)
            except (CommandError, ValueError) as exc:
                self.counters.control_errors += 1
                log.warning("control ignored: %s", exc)

    def _map(self, sample: Any, controls: list) -> tuple[Any, str]:
        """Controls and the mapping for one sample (None: the tracker is lost, the view holds)."""
        self._apply_controls(controls)
        if sample is not None:
            self._last_sample = sample
            out = self.mapper.update(sample)
            return out, out.tracking
        out = self._last_out
        if out is None or controls:
            # No sample yet (the chassis is not there) or a control while lost: the mapper's
            # view for its current state, so screens show the object and "lost" at once.
            out = self.mapper.output()
        return out, "lost"

    def _make_frame(self, out: Any, tracking: str) -> tuple:
        """Scene and encoding for one mapping output (maybe in the worker thread)."""
        t0 = time.perf_counter()
        update = self.scene.update(out)
        if update.refused is not None:
            name, why = update.refused
            log.warning("object %r cannot be shown (%s); keeping %r", public_name(name), why,
                        public_name(self.scene.object_name))
        if update.level_failed is not None:
            log.warning("%s", update.level_failed)
        self._last_out = out
        self._tracking = tracking
        frame_id = self._next_frame_id
        self._next_frame_id += 1
        self._frame_cells[frame_id] = self.scene.stats.cells  # what its displays' draws cost
        self._frame_cells.pop(frame_id - _FRAME_CELLS_KEPT, None)
        base = self._last_sample
        now_epoch = time.time()
        if base is not None:
            sensor_time = now_epoch - (time.monotonic() - float(base.receive_time))
            sequence = int(base.sequence) & 0xFFFF
        else:
            sensor_time, sequence = now_epoch, None
        view = out.view
        frame = Frame(
            frame_id=frame_id, sensor_time=sensor_time, sent_time=now_epoch,
            head=Head(out.head_position_m, out.head_quaternion_wxyz),
            view=ViewState(view.mode, view.frame, view.eye_4d, float(view.slice_depth),
                           view.rotation3, float(view.scale)),
            eyes={"left": out.eye_left_m, "right": out.eye_right_m},
            objects=update.objects, tracking=tracking, tracker_sequence=sequence,
        )
        data = encode(frame)
        meshes = {oid: encode(m) for oid, m in update.meshes.items()}
        retain = set(self.scene.geometry)
        ms = (time.perf_counter() - t0) * 1000.0
        self.counters.compute_ms.append(ms)
        self._last_compute_ms = ms
        return frame_id, data, meshes, sensor_time, retain

    # ------------------------------------------------------------------ status

    def read_figures(self) -> StatusFigures:
        """The live figures now."""
        counters = getattr(self.source, "counters", None)
        now = time.monotonic()
        recent = [t for t in self._frames_at if now - t <= 2.0]
        fps = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) >= 2 else 0.0
        if recent and now - recent[-1] > 1.0:
            fps = 0.0
        latency = self.broadcaster.latency_ms()
        c50, c99 = p50_p99(self.counters.compute_ms) or (None, None)
        stats = self.scene.stats
        return StatusFigures(
            time=time.time(),
            tracker_rate_hz=float(counters.rate_hz) if counters is not None else 0.0,
            lost_packets=int(counters.lost) if counters is not None else 0,
            tracker_connected=bool(counters.connected) if counters is not None else False,
            frames_per_s=fps, frame_id=self._next_frame_id - 1,
            clients=self.broadcaster.clients(), displays=self.broadcaster.clients("display"),
            latency_p50_ms=None if latency is None else latency[0],
            latency_p99_ms=None if latency is None else latency[1],
            compute_p50_ms=c50, compute_p99_ms=c99, superseded=self.counters.superseded,
            frames_replaced=self.broadcaster.counters.frames_replaced,
            malformed=self.broadcaster.counters.malformed, tracking=self._tracking,
            object_name=public_name(self.scene.object_name),
            mode=self._last_out.view.mode if self._last_out is not None else self.config.mode,
            resolution=stats.resolution, error_px=stats.error_px, lod_bound=stats.bound,
            building=stats.building,
            light=Scene.light_mode(self._last_out.lighting if self._last_out is not None
                                   else self.mapper.lighting),
            refused=(self.broadcaster.counters.controls_refused
                     + self.broadcaster.counters.controls_limited
                     + self.counters.objects_refused),
            controls_limited=self.broadcaster.counters.controls_limited,
            flood_disconnects=self.broadcaster.counters.flood_disconnects,
        )

    async def _status_loop(self) -> None:
        interval = self.config.status_interval_s
        while True:
            await asyncio.sleep(interval)
            fig = self.read_figures()
            self.figures = fig
            extra = {k: v for k, v in fig.as_dict().items()
                     if k in ("superseded", "frames_replaced", "malformed", "displays",
                              "compute_p50_ms", "compute_p99_ms", "object_name", "mode",
                              "resolution", "error_px", "lod_bound", "tracker_connected",
                              "refused",
                              "controls_limited", "flood_disconnects")
                     and v is not None and not (isinstance(v, float) and not math.isfinite(v))}
            self.broadcaster.publish_status(encode(Status(
                time=fig.time, frame_id=max(fig.frame_id, 0), tracking=fig.tracking,
                tracker_rate_hz=fig.tracker_rate_hz, lost_packets=fig.lost_packets,
                frames_per_s=fig.frames_per_s, clients=fig.clients,
                latency_p50_ms=fig.latency_p50_ms, latency_p99_ms=fig.latency_p99_ms,
                extra=extra,
            )))
            out = self.status_out
            if out is None:
                continue
            if self.config.log_json:
                out.write(json.dumps(fig.as_dict()) + "\n")
            elif out.isatty():
                out.write("\r\x1b[2K" + fig.line())
            else:
                out.write(fig.line() + "\n")
            out.flush()


def run_server(config: ServerConfig, status_out: TextIO | None = sys.stderr) -> int:
    """Run the server until Ctrl-C (the body of `hypercave serve`); returns the exit status."""
    app_holder: dict[str, ServerApp] = {}

    async def main() -> None:
        app = ServerApp(config, status_out=status_out)
        app_holder["app"] = app
        await app.serve_forever()

    async def main_with_signals() -> None:
        import signal

        task = asyncio.current_task()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGHUP):
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, task.cancel)  # a service stop: a clean exit
        with contextlib.suppress(asyncio.CancelledError):
            await main()

    try:
        asyncio.run(main_with_signals())
    except KeyboardInterrupt:
        pass
    finally:
        if status_out is not None and status_out.isatty():
            status_out.write("\n")
    return 0


class ServerThread:
    """The server on its own event loop in a background thread, for a process whose main thread
    belongs to something else (a window): `start()` returns once it listens, `stop()` ends it.

        server = ServerThread(ServerConfig(listen="127.0.0.1:0")).start()
        ...  # connect viewers to server.url
        server.stop()
    """

    def __init__(self, config: ServerConfig | None = None, *, source: Any = None,
                 status_out: TextIO | None = None) -> None:
        self.config = config or ServerConfig()
        self._source = source
        self._status_out = status_out
        self.app: ServerApp | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: Any = None
        self._ready: Any = None
        self._error: BaseException | None = None
        self._done: asyncio.Event | None = None

    @property
    def url(self) -> str:
        """ws://HOST:PORT of the running server."""
        assert self.app is not None, "start() first"
        return self.app.url

    def start(self, timeout: float = 30.0) -> ServerThread:
        """Start the thread and wait until the server listens (raises what start raised)."""
        import threading

        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="hypercave-server", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout):
            raise TimeoutError(f"the server did not start within {timeout} s")
        if self._error is not None:
            raise self._error
        return self

    def _run(self) -> None:
        async def main() -> None:
            self._loop = asyncio.get_running_loop()
            self._done = asyncio.Event()
            try:
                self.app = ServerApp(self.config, source=self._source,
                                     status_out=self._status_out)
                await self.app.start()
            except BaseException as exc:  # noqa: BLE001 - handed to the starting thread
                self._error = exc
                self._ready.set()
                return
            self._ready.set()
            try:
                await self._done.wait()
            finally:
                await self.app.stop()

        asyncio.run(main())

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the server and join the thread."""
        if self._loop is not None and self._done is not None and not self._loop.is_closed():
            with contextlib.suppress(RuntimeError):
                self._loop.call_soon_threadsafe(self._done.set)
        if self._thread is not None:
            self._thread.join(timeout)
