"""Client frame time vs triangle count (headless EGL) against a bare moderngl draw, and the time
from a frame's arrival to its pixels."""

from __future__ import annotations

import asyncio
import threading
import time

import numpy as np

from bench.results import gl_renderer, results_dir, write_results
from bench.timing import RoundRobin

SIZE = (1280, 720)
BARE_VS = """
#version 330
uniform mat4 mvp;
in vec3 in_pos;
in vec4 in_color;
in float in_intensity;
out vec4 v_color;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_color = vec4(in_color.rgb * in_intensity, 1.0);
}
"""
BARE_FS = """
#version 330
in vec4 v_color;
out vec4 f_color;
void main() { f_color = v_color; }
"""


def sheet(triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A wavy sheet of about `triangles` triangles in front of the front wall (room frame)."""
    k = max(1, int(round(np.sqrt(triangles / 2))))
    u, v = np.meshgrid(np.linspace(-1, 1, k + 1), np.linspace(0.5, 2.5, k + 1))
    z = -1.2 + 0.1 * np.sin(4 * u) * np.cos(3 * v)
    pos = np.stack([u, v, z], axis=-1).reshape(-1, 3).astype(np.float32)
    i = np.arange(k)[:, None] * (k + 1) + np.arange(k)[None, :]
    i = i.reshape(-1)
    tris = np.concatenate([np.stack([i, i + 1, i + k + 2], 1), np.stack([i, i + k + 2, i + k + 1],
                                                                        1)])
    colors = np.concatenate([(pos - pos.min(0)) / np.ptp(pos, 0).clip(1e-6),
                             np.ones((len(pos), 1))], 1).astype(np.float32)
    return pos, tris.astype(np.uint32), colors


def time_interleaved(variants: dict, finish, repeats: int) -> dict[str, float]:
    """Median milliseconds of each variant's draw()+finish(), taken in turns so that the load of
    a shared machine falls on all of them alike (one warm-up frame each)."""
    timer = RoundRobin(slot=0)
    for name, draw in variants.items():
        timer.add(name, lambda draw=draw: (draw(), finish()))
    timer.run(repeats)
    return {name: timer.median_ms(name) for name in variants}


def _measure_size(ctx, off, wall, eye: np.ndarray, n: int, repeats: int) -> list:
    """One row: the client and the bare draw of a sheet of about n triangles."""
    from client.offaxis import wall_matrix
    from client.renderer import Renderer, RenderOptions
    from client.scene import ClientScene, DrawObject
    from client.stereo import compose_frame

    pos, tris, colors = sheet(n)
    inten = np.linspace(0.5, 1.0, len(pos), dtype=np.float32)
    obj = DrawObject("sheet", 1, pos, tris, np.zeros((0, 2)), np.zeros(0), colors=colors,
                     intensity=inten)
    scene = ClientScene(connected=True, head_position=eye)
    scene.add(obj)
    renderer = Renderer(ctx, RenderOptions(legend=False))
    moved = [pos, pos + np.float32(0.001)]
    # the same sheet half transparent: blended, its triangles sorted far to near every frame
    veil = DrawObject("veil", 1, pos, tris, np.zeros((0, 2)), np.zeros(0), colors=colors,
                      intensity=inten, opacity=0.5)
    veiled = ClientScene(connected=True, head_position=eye)
    veiled.add(veil)
    veil_renderer = Renderer(ctx, RenderOptions(legend=False))

    def client_positions() -> None:
        obj.set_positions(moved[obj.positions_version % 2])
        renderer.sync(scene)
        compose_frame(renderer, scene, wall, "mono", off.fbo, SIZE, None)

    def transform_only(renderer: Renderer, scene: ClientScene, obj: DrawObject):  # noqa: ANN202
        """A frame that moves `obj` by a new transform (turn by turn 0 and 1 mm), no upload."""
        turns = [0]

        def draw() -> None:
            turns[0] ^= 1
            m = np.eye(4)
            m[0, 3] = 0.001 * turns[0]
            obj.set_transform(m)
            renderer.sync(scene)
            compose_frame(renderer, scene, wall, "mono", off.fbo, SIZE, None)

        return draw

    client_transform = transform_only(renderer, scene, obj)
    client_translucent = transform_only(veil_renderer, veiled, veil)

    prog = ctx.program(vertex_shader=BARE_VS, fragment_shader=BARE_FS)
    vbo, cbo, ibo_i = ctx.buffer(pos.tobytes()), ctx.buffer(colors.tobytes()), \
        ctx.buffer(inten.tobytes())
    ibo = ctx.buffer(tris.tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_pos"), (cbo, "4f", "in_color"),
                                  (ibo_i, "1f", "in_intensity")], index_buffer=ibo,
                           index_element_size=4)
    prog["mvp"].write(wall_matrix(wall, eye).T.astype(np.float32).tobytes())

    def bare() -> None:
        off.fbo.use()
        off.fbo.clear(0, 0, 0, 1, depth=1.0)
        ctx.enable(ctx.DEPTH_TEST)
        vao.render()

    flip = [0]

    def bare_upload() -> None:
        flip[0] ^= 1
        vbo.write(moved[flip[0]].tobytes())
        bare()

    reps = max(3, repeats if n <= 10**5 else repeats // 4)
    t = time_interleaved({"pos": client_positions, "tr": client_transform, "bare": bare,
                          "bare_up": bare_upload, "veil": client_translucent}, ctx.finish, reps)
    t_pos, t_tr, t_bare, t_bare_up = t["pos"], t["tr"], t["bare"], t["bare_up"]
    row = [len(tris), t_pos, t_bare_up, t_pos / t_bare_up, t_tr, t_bare, t_tr / t_bare,
           t["veil"]]
    for b in (vao, vbo, cbo, ibo_i, ibo, prog):
        b.release()
    renderer.release()
    veil_renderer.release()
    return row


def frame_time_rows(sizes: list[int], repeats: int) -> list[list]:
    """Client (new positions, transform only) and bare moderngl frame times per triangle count."""
    from client.headless import Offscreen, create_headless_context
    from client.offaxis import Wall

    ctx = create_headless_context()
    wall = Wall("front", (-1.5, 0, -1.5), (1.5, 0, -1.5), (-1.5, 3, -1.5))
    eye = np.array([0.1, 1.5, 1.0])
    off = Offscreen(ctx, SIZE, samples=0)
    rows = [_measure_size(ctx, off, wall, eye, n, repeats) for n in sizes]
    off.release()
    ctx.release()
    return rows


class _StreamServer:
    """A display-protocol server in its own thread streaming frames with new positions."""

    def __init__(self, triangles: int, rate_hz: float, frames: int) -> None:
        self.pos, self.tris, self.colors = sheet(triangles)
        self.rate_hz, self.frames = rate_hz, frames
        self.port = 0
        self.ready = threading.Event()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    async def _main(self) -> None:
        from websockets.asyncio.server import serve

        from protocol.display import (
            SUBPROTOCOL,
            Frame,
            Head,
            Mesh,
            ObjectUpdate,
            ViewState,
            Welcome,
            encode,
        )

        head = np.array([0.1, 1.5, 1.0])
        mesh = encode(Mesh(object_id="sheet", revision=1, cells=self.tris, positions=self.pos,
                           colors=self.colors))
        view = ViewState(mode="projection", frame4=np.eye(4), eye_4d=np.array([0, 0, 0, 3.0]))
        moved = [self.pos, self.pos + np.float32(0.001)]

        async def handler(ws) -> None:
            await ws.recv()
            await ws.send(encode(Welcome(server_version="bench", client_id=1, role="display")))
            await ws.send(mesh)
            for i in range(1, self.frames + 1):
                now = time.time()
                await ws.send(encode(Frame(
                    frame_id=i, sensor_time=now, sent_time=now,
                    head=Head(position_m=head, quaternion_wxyz=np.array([1.0, 0, 0, 0])),
                    view=view, objects=[ObjectUpdate(object_id="sheet", revision=1,
                                                     positions=moved[i % 2])])))
                await asyncio.sleep(1 / self.rate_hz)
            await asyncio.sleep(3600)

        async with serve(handler, "127.0.0.1", 0, subprotocols=[SUBPROTOCOL], compression=None,
                         max_size=2**25) as server:
            self.port = server.sockets[0].getsockname()[1]
            self.ready.set()
            while not self.stop.is_set():
                await asyncio.sleep(0.05)


def arrival_rows(sizes: list[int], frames: int, rate_hz: float) -> list[list]:
    """Arrival-to-pixels and sensor-to-pixels latency through the real link and viewer loop."""
    from client.app import Viewer, ViewerSettings
    from client.headless import Offscreen, create_headless_context
    from client.offaxis import Wall
    from client.renderer import RenderOptions

    rows = []
    wall = Wall("front", (-1.5, 0, -1.5), (1.5, 0, -1.5), (-1.5, 3, -1.5))
    for n in sizes:
        server = _StreamServer(n, rate_hz, frames)
        server.thread.start()
        server.ready.wait(10)
        ctx = create_headless_context()
        off = Offscreen(ctx, SIZE, samples=0)
        viewer = Viewer(ctx, ViewerSettings(server=f"ws://127.0.0.1:{server.port}", wall=wall,
                                            size=SIZE, render=RenderOptions(legend=False)))
        viewer.start()
        sensor_ms = []
        deadline = time.monotonic() + 20 + frames * 2 / rate_hz
        while viewer.presented < frames and time.monotonic() < deadline:
            if viewer.update() and viewer.has_pending_frame:
                sensor = viewer.scene.sensor_time
                viewer.draw(off.fbo, off.size)
                ctx.finish()
                viewer.frame_presented()
                sensor_ms.append((time.time() - sensor) * 1e3)
            else:
                time.sleep(0.0002)
        a = viewer.arrival_to_pixels_ms
        rows.append([len(server.tris), viewer.presented, viewer.dropped,
                     float(np.percentile(a, 50)), float(np.percentile(a, 99)),
                     float(np.percentile(sensor_ms, 50)), float(np.percentile(sensor_ms, 99))])
        viewer.close()
        off.release()
        ctx.release()
        server.stop.set()
        server.thread.join(5)
    return rows


def run(quick: bool) -> None:
    """Frame time table and chart; arrival-to-pixels table."""
    sizes = [10**3, 10**4, 10**5] if quick else [10**3, 10**4, 10**5, 10**6]
    rows = frame_time_rows(sizes, repeats=5 if quick else 15)
    cols = ["triangles", "client new positions ms", "bare draw + upload ms", "ratio",
            "client transform only ms", "bare draw ms", "ratio (transform)",
            "client translucent ms"]
    write_results("client_frame_time", cols, rows,
                  title=f"client frame time vs triangles, {SIZE[0]}x{SIZE[1]} headless EGL "
                        f"({gl_renderer()}), mono, median",
                  notes=["client = sync + compose_frame (clear, off-axis matrices, draw, "
                         "overlays) + glFinish; bare = the same buffers, one program, one draw "
                         "+ glFinish",
                         "'new positions' writes the N x 3 float32 vertex buffer every frame, "
                         "as for a 4D view change; 'transform only' uploads nothing",
                         "'translucent': the same sheet at opacity 0.5, transform only: blended "
                         "after the opaque objects, its triangles sorted far to near from the "
                         "eye every frame (up to 200 000 triangles; beyond, in mesh order)"])
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        tri = [r[0] for r in rows]
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.loglog(tri, [r[1] for r in rows], "o-", label="client, new positions")
        ax.loglog(tri, [r[2] for r in rows], "s--", label="bare moderngl + upload")
        ax.loglog(tri, [r[4] for r in rows], "o-", label="client, transform only")
        ax.loglog(tri, [r[5] for r in rows], "s--", label="bare moderngl draw")
        ax.set_xlabel("triangles")
        ax.set_ylabel("frame time (ms)")
        ax.set_title(f"client vs bare draw, {SIZE[0]}x{SIZE[1]}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(results_dir() / "client_frame_time.png", dpi=120)
        plt.close(fig)
    except ImportError:
        print("matplotlib missing: no chart")
    lat_sizes = [10**3, 10**4] if quick else [10**3, 10**4, 10**5]
    frames = 40 if quick else 150
    rows = arrival_rows(lat_sizes, frames, rate_hz=60.0)
    write_results("client_arrival_to_pixels",
                  ["triangles", "frames presented", "frames skipped", "arrival->pixels p50 ms",
                   "p99 ms", "sensor_time->pixels p50 ms", "p99 ms"], rows,
                  title="time from a frame's arrival (websocket bytes in) to its pixels "
                        "(glFinish), new positions every frame at 60 Hz, loopback",
                  notes=["arrival->pixels includes decode, waiting for the render loop, upload "
                         "and draw; sensor_time->pixels adds the server's encode and the "
                         "loopback send (same clock)"])
