"""A 3D time series as a 4D object, time as w (Murata & Hashimoto Fig. 10): a procedurally
animated walking figure, or a sequence of OBJ meshes of one topology. Each triangle swept from
one frame to the next is a prism of three tetrahedra, so the slice w = t is the figure at t."""

from __future__ import annotations

import glob
import math

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.shapes._lattice import weld
from server.fourd.shapes.base import Shape, parse_resolution, positive


def unit_sphere(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward triangulated unit sphere: a k x k grid on each cube face, normalised."""
    a = np.linspace(-1.0, 1.0, k + 1)
    u, v = np.meshgrid(a, a, indexing="ij")
    u, v = u.ravel(), v.ravel()
    pts, tris = [], []
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    q = (i * (k + 1) + j).ravel()
    quad = np.stack([q, q + k + 1, q + k + 2, q + 1], axis=1)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.zeros((len(u), 3))
            p[:, axis] = sign
            p[:, (axis + 1) % 3], p[:, (axis + 2) % 3] = u, v
            base = len(pts) * len(u)
            pts.append(p)
            tris.append(base + quad[:, [0, 1, 2]])
            tris.append(base + quad[:, [0, 2, 3]])
    p = np.concatenate(pts)
    p = np.tan(p * math.pi / 4)
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    verts, cells = weld(p, np.concatenate(tris), 1e-9)
    c = verts[cells]
    inward = np.einsum("ij,ij->i", np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]),
                       c.mean(axis=1)) < 0
    cells[inward] = cells[inward][:, [0, 2, 1]]
    return verts, cells


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def walking_figure(k: int, frames: int, stride: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(frames, N, 3) vertex positions and (M, 3) outward triangles of a figure walking along
    +x over one gait cycle: a bobbing body, a head, two swinging arms and two legs."""
    sphere, tris = unit_sphere(k)
    # part: (radii, anchor relative to the body centre, pivot offset to the part's centre, swing)
    parts = [
        ((0.25, 0.45, 0.18), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0),
        ((0.15, 0.15, 0.15), (0.0, 0.65, 0.0), (0.0, 0.0, 0.0), 0.0),
        ((0.07, 0.28, 0.07), (0.0, 0.35, 0.33), (0.0, -0.30, 0.0), 0.5),
        ((0.07, 0.28, 0.07), (0.0, 0.35, -0.33), (0.0, -0.30, 0.0), -0.5),
        ((0.08, 0.30, 0.08), (0.0, -0.48, 0.12), (0.0, -0.32, 0.0), -0.45),
        ((0.08, 0.30, 0.08), (0.0, -0.48, -0.12), (0.0, -0.32, 0.0), 0.45),
    ]
    n = len(sphere)
    cells = np.concatenate([tris + p * n for p in range(len(parts))])
    out = np.empty((frames, n * len(parts), 3))
    for f in range(frames):
        phase = 2 * math.pi * f / max(frames - 1, 1)
        body = np.array([stride * (f / max(frames - 1, 1) - 0.5), 0.05 * math.cos(2 * phase), 0])
        for p, (radii, anchor, offset, swing) in enumerate(parts):
            rot = _rot_z(swing * math.sin(phase))
            local = sphere * np.array(radii) + np.array(offset)
            out[f, p * n:(p + 1) * n] = local @ rot.T + body + np.array(anchor)
    return out, cells


def sweep(frames: np.ndarray, triangles: np.ndarray, times: np.ndarray, name: str) -> Mesh4:
    """Tetrahedra of the triangles swept through time (frames (F, N, 3) at `times`), outward:
    each section w = t is wound like the input triangles."""
    nf, nv = frames.shape[:2]
    if nf < 2:
        raise GeometryError("a time series needs at least 2 frames")
    verts = np.concatenate([frames.reshape(-1, 3), np.repeat(times, nv)[:, None]], axis=1)
    order = np.argsort(triangles, axis=1)
    srt = np.take_along_axis(triangles, order, axis=1)
    # the staircase split: on the side (p, q), p < q, the diagonal is p0-q1 from both sides
    labels = [((0, 0), (1, 0), (2, 0), (2, 1)), ((0, 0), (1, 0), (1, 1), (2, 1)),
              ((0, 0), (0, 1), (1, 1), (2, 1))]
    # orientation from the reference prism (triangle corners (0,0), (1,0), (0,1) in their
    # input winding, time 0 or 1): the geometry-free sign, robust to any motion per step;
    # det < 0 there is the outward side (cross4 then points along the triangle's normal)
    ref2d = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])[order]  # (M, 3 sorted, 2)
    pieces, flips = [], []
    for tet in labels:
        ref = np.stack([np.concatenate([ref2d[:, k], np.full((len(srt), 1), float(t))], axis=1)
                        for k, t in tet], axis=1)
        det = np.linalg.det(ref[:, 1:] - ref[:, :1])
        pieces.append(np.stack([srt[:, k] + t * nv for k, t in tet], axis=1))
        flips.append(det > 0)
    base = np.concatenate(pieces)
    flip = np.concatenate(flips)
    base[flip, 2], base[flip, 3] = base[flip, 3], base[flip, 2].copy()
    tets = np.concatenate([base + f * nv for f in range(nf - 1)])
    return Mesh4(verts, tets, {"time": verts[:, 3].copy()}, name=name)


def build_timeseries(resolution: int | None = None, frames: int = 24, duration: float = 2.0,
                     files: str = "") -> Shape:
    """The walking figure (resolution = sphere subdivision per part) over `frames` frames, or
    the OBJ files in `files` (comma-separated paths or a glob, in sorted order), time running
    over [-duration/2, duration/2] as w."""
    k = parse_resolution(resolution, default=4, minimum=1, maximum=64)
    span = positive("duration", duration)
    if files:
        from server.fourd.readers import read_obj

        paths = []
        for part in (p.strip() for p in files.split(",")):
            matched = sorted(glob.glob(part))
            paths.extend(matched if matched else [part])
        meshes = [read_obj(p) for p in paths]
        first = meshes[0]
        for path, m in zip(paths[1:], meshes[1:], strict=True):
            if m.vertices.shape != first.vertices.shape or \
                    not np.array_equal(m.triangles, first.triangles):
                raise GeometryError(f"{path}: its vertices or faces differ from {paths[0]}; a "
                                    "time series needs one topology in every frame")
        stack = np.stack([m.vertices for m in meshes])
        tris = first.triangles
        name = "timeseries files"
    else:
        nf = parse_resolution(frames, default=24, minimum=2, maximum=10000)
        stack, tris = walking_figure(k, nf)
        name = "timeseries figure"
    times = np.linspace(-span / 2, span / 2, len(stack))
    mesh = sweep(stack, tris, times, name)
    return Shape("timeseries", {"solid": mesh}, 0.0, k,
                 {"frames": len(stack), "duration": span, "files": files}, smooth=False,
                 error_kind="exact")
