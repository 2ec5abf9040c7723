"""Hanson's 4D light: lighting and thickening cost, w-buffer voxels/s, 3D-lit vs 4D-lit pictures."""

from __future__ import annotations

import time

import numpy as np

from bench.results import results_dir, write_results
from bench.timing import best_of
from server.fourd.lighting import LightingParams, light_mesh3, light_mesh4, shade
from server.fourd.mesh import Mesh3, Mesh4
from server.fourd.shapes.hypersphere import sphere3_mesh
from server.fourd.thicken import thicken_surface
from server.fourd.transforms import compose, rotation
from server.fourd.view import View4
from server.fourd.wbuffer import project_to_view_volume, projected_contour, wbuffer_render

LIGHT = LightingParams(light_pos=(2.5, 3.0, 2.0, 3.5), shininess=24.0)


def _shape(name: str, resolution: int, **params) -> Mesh4:
    """The registry's object; for the thickened surfaces, the bare surface (the picture
    thickens it itself, as the paper's 3D-lit comparison uses the surface)."""
    from server.fourd.shapes import registry

    shape = registry.build(name, resolution, **params)
    return shape.surface if shape.surface is not None else shape.primary


def _unit_scale(mesh: Mesh4) -> Mesh4:
    """Centre and scale to radius 1, so one view distance and light fit every object."""
    c = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
    r = np.linalg.norm(mesh.vertices - c, axis=1).max()
    return Mesh4((mesh.vertices - c) / r, mesh.cells, mesh.scalars,
                 mesh.normals, mesh.name)


def bench_lighting_cost(quick: bool) -> list[list]:
    """ns per vertex for Eqs. 3 + 6 on a 3-sphere, directional and point light."""
    n = 100_000 if quick else 1_000_000
    x = np.random.default_rng(0).normal(size=(n, 4))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    mesh = Mesh4(x, np.arange(n).reshape(-1, 1), normals=x)
    view = View4(eye_distance=4.0)
    rows = []
    for label, params in (("directional", LightingParams()), ("point", LIGHT)):
        t = best_of(lambda p=params: shade(x, x, view.eye_4d, p))
        t_mesh = best_of(lambda p=params: light_mesh4(mesh, view, p))
        rows.append([f"light 4D, {label}", n, t * 1e9 / n, t_mesh * 1e9 / n, "ns/vertex"])
    return rows


def bench_thickening_cost(quick: bool) -> list[list]:
    """us per surface vertex to thicken a flat torus (12 circle samples)."""
    rows = []
    for n in ((32,) if quick else (32, 96)):
        t = 2 * np.pi * np.arange(n) / n
        u, v = (a.reshape(-1) for a in np.meshgrid(t, t, indexing="ij"))
        x = np.stack([np.cos(u), np.sin(u), np.cos(v), np.sin(v)], 1) / np.sqrt(2)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")

        def idx(a, b, n=n):
            return (a % n) * n + (b % n)

        tri = np.concatenate([
            np.stack([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)], -1).reshape(-1, 3),
            np.stack([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)], -1).reshape(-1, 3)])
        mesh = Mesh4(x, tri)
        z = np.zeros_like(u)
        tangents = np.stack([np.stack([-np.sin(u), np.cos(u), z, z], 1),
                             np.stack([z, z, -np.sin(v), np.cos(v)], 1)], 1)
        out = thicken_surface(mesh, 0.05, 12)
        for label, tang in (("mesh tangents", None), ("analytic tangents", tangents)):
            dt = best_of(lambda m=mesh, tg=tang: thicken_surface(m, 0.05, 12, tangents=tg), 2)
            rows.append([f"thicken torus {n}x{n}, {label}", n * n, dt * 1e6 / (n * n),
                         len(out.cells), "us/surface vertex"])
    return rows


def bench_wbuffer(quick: bool) -> list[list]:
    """Grid voxels per second of the w-buffer on a 3-sphere (Phong, point light, specular)."""
    rows = []
    verts, tets = sphere3_mesh(8)
    mesh = Mesh4(verts, tets, normals=verts)
    view = View4(frame=compose(rotation("xw", 0.4), rotation("yz", 0.3)).linear, eye_distance=4.0)
    for res in ((32, 64) if quick else (64, 128)):
        start = time.perf_counter()
        img = wbuffer_render(mesh, view, LIGHT, res)  # first call: fresh memory pages
        cold = time.perf_counter() - start
        dt = best_of(lambda r=res: wbuffer_render(mesh, view, LIGHT, r), 3)
        filled = int(img.occupied.sum())
        rows.append([f"w-buffer {res}^3, 3-sphere {len(tets)} tets", res**3, res**3 / dt,
                     filled / dt, "voxels/s (grid, filled)"])
        rows.append([f"w-buffer {res}^3, first call", res**3, res**3 / cold, filled / cold,
                     "voxels/s (grid, filled)"])
    return rows


def _volume_image(img, alpha: float = 0.1) -> np.ndarray:
    """The view volume seen from +e3, ray-marched front to back with a fixed voxel opacity."""
    occ = img.occupied[:, :, ::-1]
    inten = np.where(img.occupied, img.intensity, 0.0)[:, :, ::-1]
    before = np.cumsum(occ, axis=2) - occ
    out = (alpha * (1 - alpha) ** before * occ * inten).sum(axis=2)
    return out.T  # rows = e2 (up), columns = e1 (right)


def _draw_mesh3(ax, mesh3: Mesh3) -> None:
    """A lit triangle mesh seen from +e3, orthographic, painter's order, grey by intensity."""
    from matplotlib import cm
    from matplotlib.collections import PolyCollection

    tri = mesh3.vertices[mesh3.cells]
    order = np.argsort(tri[:, :, 2].mean(axis=1))  # far (small e3) first
    face_i = mesh3.scalars["intensity"][mesh3.cells].mean(axis=1)[order]
    colours = cm.gray(np.clip(face_i / max(face_i.max(), 1e-9), 0, 1))
    ax.add_collection(PolyCollection(tri[order][:, :, :2], facecolors=colours,
                                     edgecolors=colours, linewidths=0.2))


def picture_pair(name: str, mesh: Mesh4, view: View4, res: int, radius: float) -> str:
    """3D-lit projection beside the 4D-lit (thickened, w-buffered) object, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p3 = LightingParams(mode="3d", light_pos=LIGHT.light_pos, shininess=LIGHT.shininess,
                        two_sided=True)
    if mesh.kind == "triangles":
        solid = thicken_surface(mesh, radius, 16)
        proj, _ = project_to_view_volume(mesh.vertices, view)
        surface3 = Mesh3(proj, mesh.cells)
    else:
        solid = mesh
        surface3 = None
    img = wbuffer_render(solid, view, LIGHT, res)
    if surface3 is None:
        surface3 = projected_contour(mesh, view)  # the outline of the projected volume
    lit3 = light_mesh3(surface3, view, p3)
    half = 0.5 * img.voxel * max(img.shape)
    centre = img.lo + half
    box = (centre[0] - half, centre[0] + half, centre[1] - half, centre[1] + half)
    fig, (ax3, ax4) = plt.subplots(1, 2, figsize=(10, 5.4), facecolor="black")
    _draw_mesh3(ax3, lit3)
    ax3.set_title(f"{name}: 3D projection, 3D light", color="white")
    ax4.imshow(_volume_image(img), origin="lower", cmap="gray", extent=box)
    what = "thickened, " if mesh.kind == "triangles" else ""
    ax4.set_title(f"{name}: 4D light, {what}w-buffer {res}^3", color="white")
    for ax in (ax3, ax4):
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
        ax.set_aspect("equal")
        ax.set_axis_off()
    path = results_dir() / f"lighting_{name.replace(' ', '_')}.png"
    fig.savefig(path, dpi=80, facecolor="black")
    plt.close(fig)
    return path.name


def bench_pictures(quick: bool) -> list[list]:
    """The paper's comparison pictures (Figs. 6, 8-10) for four objects."""
    res = 64 if quick else 128
    view = View4(frame=compose(rotation("xw", 0.6), rotation("yw", 0.4),
                                    rotation("yz", 0.3)).linear, eye_distance=4.0)
    rows = []
    objects = [  # label, registry name, resolution, tube radius (0: a solid already), params
        ("superquadric", "superquadric", 6, 0.0, {"g": 4.0}),
        ("steiner", "steiner", 48, 0.06, {}),
        ("flat torus", "flat-torus", 48, 0.08, {}),
        ("knotted sphere", "knotted-sphere", 48, 0.05, {}),
    ]
    for label, name, resolution, radius, params in objects:
        mesh = _unit_scale(_shape(name, resolution if not quick else resolution // 2, **params))
        start = time.perf_counter()
        png = picture_pair(label, mesh, view, res, radius)
        rows.append([f"picture {label}", len(mesh.vertices), time.perf_counter() - start, png,
                     name])
    return rows


def run(quick: bool) -> None:
    """Run all parts and write bench/results/lighting.{json,md} and the PNG pairs."""
    rows = bench_lighting_cost(quick) + bench_thickening_cost(quick) + bench_wbuffer(quick)
    write_results(
        "lighting",
        ["case", "size", "cost / rate", "second figure", "unit"],
        rows,
        title="4D lighting, thickening and w-buffer",
        notes=["light rows: shade() alone, then light_mesh4 (normals + new Mesh4)",
               "thicken rows: second figure = tetrahedra produced",
               "w-buffer rows: third column grid voxels/s, fourth filled voxels/s; best of 3 "
               "after a first call (shown separately: it pays for fresh memory pages)",
               "numpy on the CPU; no GPU was lent to this task"],
    )
    write_results("lighting_pictures", ["case", "vertices", "seconds", "png", "object"],
                  bench_pictures(quick), title="3D-lit against 4D-lit pictures")
