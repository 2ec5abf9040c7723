"""4D occlusion of projected solids, two ways: a cut the screens make against one per-vertex
scalar (what the scene does), or a face set the server culls and re-sends each frame.

Per object at the level of detail the scene picks for the desk: the server's cost per frame of
each (the FACING scalar; the culled face set), the bytes each adds to a frame, and the screen's
draw time (llvmpipe here) of the whole object, the clipped object and the culled face set.
"""

from __future__ import annotations

import numpy as np

from bench.bench_client import SIZE, time_interleaved
from bench.results import write_results
from bench.timing import best_of
from server.fourd.view import View4
from server.parts import FACING, Geometry, unique_faces
from server.scene import Scene
from server.scene_config import SceneConfig

OBJECTS = (("superquadric", {"g": 3.0}), ("flat-torus", {}), ("knotted-sphere", {}))
VIEW = View4(frame=np.linalg.qr(np.random.default_rng(3).normal(size=(4, 4)))[0],
             eye_distance=4.0)


def _server_rows(name: str, params: dict) -> tuple[list, dict]:
    scene = Scene(SceneConfig(object_name=name, params=params))
    part = scene.compute(VIEW, light="diffuse")  # builds the level of detail and the faces
    base = scene.level.parts["solid"]
    rotation, translation = np.eye(4), np.zeros(4)
    t_plain = best_of(lambda: scene.compute(VIEW, light="diffuse"), 5)
    t_clip = best_of(lambda: scene.compute(VIEW, light="diffuse", occlusion=True), 5)
    facing = Geometry.facing(base, VIEW, rotation, translation)

    def culled() -> np.ndarray:
        f = Geometry.facing(base, VIEW, rotation, translation)
        kept = base.base.cells[(f[base.base.cells] > 0).any(axis=1)]
        return unique_faces(kept)

    t_cull = best_of(culled, 5)
    faces = culled()
    mesh = part["solid"]
    row = [name, len(base.base.cells), len(mesh.vertices), len(mesh.cells), len(faces),
           (t_clip - t_plain) * 1e3, 4 * len(mesh.vertices) / 1024,
           (t_cull - t_clip + t_plain) * 1e3 if t_cull > 0 else float("nan"),
           4 * 3 * len(faces) / 1024]
    return row, {"positions": mesh.vertices.astype(np.float32), "all": mesh.cells,
                 "culled": faces, "facing": facing.astype(np.float32),
                 "intensity": mesh.scalars.get("intensity")}


def _draw_rows(name: str, data: dict, repeats: int) -> list:
    from client.headless import Offscreen, create_headless_context
    from client.offaxis import Wall
    from client.renderer import Renderer, RenderOptions
    from client.scene import ClientScene, DrawObject
    from client.stereo import compose_frame

    ctx = create_headless_context()
    off = Offscreen(ctx, SIZE, samples=0)
    wall = Wall("front", (-1.5, 0, -1.5), (1.5, 0, -1.5), (-1.5, 3, -1.5))
    eye = np.array([0.0, 1.0, 1.0])
    pos = data["positions"]
    pos = (pos - pos.mean(axis=0)) / np.abs(pos).max() * 0.8 + np.array([0, 1, -1.0], np.float32)
    scenes = {}
    for key, tris, clip in (("all", data["all"], ""), ("clip", data["all"], FACING),
                            ("culled", data["culled"], "")):
        obj = DrawObject(key, 1, pos.astype(np.float32), tris, np.zeros((0, 2)), np.zeros(0),
                         intensity=data["intensity"], scalars={FACING: data["facing"]},
                         draw_mode="transparent", clip=clip)
        scene = ClientScene(connected=True, head_position=eye)
        scene.add(obj)
        renderer = Renderer(ctx, RenderOptions(legend=False, floor_grid=False))
        renderer.sync(scene)
        scenes[key] = (renderer, scene)

    def draw(key: str):
        renderer, scene = scenes[key]
        return lambda: compose_frame(renderer, scene, wall, "mono", off.fbo, SIZE, None)

    t = time_interleaved({k: draw(k) for k in scenes}, ctx.finish, repeats)
    for renderer, _ in scenes.values():
        renderer.release()
    off.release()
    ctx.release()
    return [name, t["all"], t["clip"], t["culled"]]


def run(quick: bool) -> None:
    """Write bench/results/occlusion.{json,md}: server cost, bytes and draw time of each way."""
    server, draws = [], []
    for name, params in OBJECTS[:1] if quick else OBJECTS:
        row, data = _server_rows(name, params)
        server.append(row)
        draws.append(_draw_rows(name, data, 5 if quick else 20))
    write_results(
        "occlusion",
        ["object", "tetrahedra", "vertices", "triangles", "culled triangles",
         "clip: server ms", "clip: kB/frame", "cull: server ms", "cull: kB/frame"],
        server, title="4D occlusion: a clip scalar against a culled face set, per frame",
        notes=["clip: the FACING scalar per vertex (float32), sent with the positions; "
               "the screen discards fragments where it is below 0",
               "cull: the faces of the tetrahedra facing the 4D eye, chosen and re-sent as "
               "new topology (uint32) every frame the view moves",
               "server ms: best of 5 on this machine (numpy, one core)"])
    write_results(
        "occlusion_draw", ["object", "all sheets ms", "clip ms", "culled ms"], draws,
        title="4D occlusion: the screen's draw time (median, llvmpipe, "
              f"{SIZE[0]}x{SIZE[1]}, transparent, sorted)")
