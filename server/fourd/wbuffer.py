"""Hanson & Heng's w-buffer: tetrahedra rasterised into a view-volume voxel grid (steps 1-7).

1. The 3-manifold comes as tetrahedra (thicken surfaces, curves and points first).
2. Vertex normals: the mesh's own, or volume-weighted cell averages (normals.py).
3. Each vertex is projected from the 4D eye at d n to the view volume:
   p = d (x . e1, x . e2, x . e3) / w, with w = d - x . n its depth along the line of sight.
4. Scan planes: every voxel layer z = k crossing a tetrahedron cuts it in a polygon; the
   polygon's corners lie on the tetrahedron's edges.
5. Inside each polygon every voxel centre gets perspective-correct barycentric weights of the
   tetrahedron (1/w is affine in p for a flat tetrahedron, so depth and attributes interpolate
   exactly), which is the same as interpolating along the polygon's edges then across it.
6. Phong: the normal and the 4D point are interpolated, the normal renormalised and lit with
   Eqs. 3 and 6 (or Gouraud: the vertex intensities are interpolated).
7. The w-buffer keeps, per voxel, the sample nearest the eye along its 4D line of sight.

Everything is batched over (tetrahedron, scan plane) pairs and candidate voxels in numpy, in
chunks that bound memory; there is no per-voxel Python loop. The result is a 3D intensity
image with its depth; `wbuffer_points` and `wbuffer_isosurface` turn it into geometry the
server can send.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from server.fourd.lighting import INTENSITY, LightingParams, shade
from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import fold_contour, mesh_normals, normalize
from server.fourd.view import View4

_TET_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])


@dataclass(frozen=True, eq=False)
class WBufferImage:
    """A w-buffered view volume: intensity and 4D depth per voxel, on the box [lo, hi]."""

    intensity: np.ndarray  # (R0, R1, R2) float32, 0 where empty
    depth: np.ndarray  # (R0, R1, R2) float64, +inf where empty
    lo: np.ndarray  # (3,) view-volume corner
    voxel: float  # edge length of a (cubic) voxel

    @property
    def occupied(self) -> np.ndarray:
        """Voxels some tetrahedron covers."""
        return np.isfinite(self.depth)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Voxel counts along e1, e2, e3."""
        return self.depth.shape

    def volume_uint8(self) -> np.ndarray:
        """The intensity as a 3D texture: 0 empty, 1..255 the occupied voxels scaled to the
        brightest (so a ray-marching client can tell dark surfaces from empty space)."""
        top = float(self.intensity.max()) if self.occupied.any() else 0.0
        scaled = np.zeros(self.shape, dtype=np.uint8)
        if top > 0:
            level = 1.0 + np.clip(self.intensity / top, 0.0, 1.0) * 254.0
            scaled[self.occupied] = np.rint(level[self.occupied]).astype(np.uint8)
        else:
            scaled[self.occupied] = 1
        return scaled

    def centers(self, index: np.ndarray) -> np.ndarray:
        """View-volume coordinates of voxel centres given integer indices (..., 3)."""
        return self.lo + (np.asarray(index, dtype=float) + 0.5) * self.voxel


def project_to_view_volume(vertices: np.ndarray, view: View4) -> tuple[np.ndarray, np.ndarray]:
    """Perspective from the 4D eye: view-volume points (N, 3) and depths w (N,) along -n."""
    y = np.asarray(vertices, dtype=float) @ np.asarray(view.frame, dtype=float).T
    d = float(view.eye_distance)
    w = d - y[:, 3]
    safe = np.where(w > 0, w, 1.0)
    return d * y[:, :3] / safe[:, None], w


def projected_contour(mesh: Mesh4, view: View4) -> Mesh3:
    """The apparent contour of a projected 3-manifold (see `normals.fold_contour`)."""
    if not isinstance(mesh, Mesh4) or mesh.cell_size != 4:
        raise GeometryError("the projected contour is defined for tetrahedra (a 3-manifold)")
    p3, w = project_to_view_volume(mesh.vertices, view)
    cells = mesh.cells[(w[mesh.cells] > 0).all(axis=1)]
    return fold_contour(Mesh3(p3, cells, dict(mesh.scalars), name=f"{mesh.name} contour"))


def _resolution(resolution) -> np.ndarray:
    r = np.broadcast_to(np.asarray(resolution, dtype=np.int64), (3,)).copy()
    if (r < 1).any() or (r > 2048).any():
        raise GeometryError(f"w-buffer resolution must be 1..2048 per axis, got {resolution!r}")
    return r


def _ragged(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For counts c_i: owner index and local 0..c_i-1 of every one of sum(c) items."""
    owner = np.repeat(np.arange(len(counts)), counts)
    starts = np.cumsum(counts) - counts
    return owner, np.arange(int(counts.sum())) - starts[owner]


def _interpolate(table, weights, corner) -> np.ndarray:
    """sum_j weight_j * table[:, corner_j] per component, with 1D gathers (much faster)."""
    return np.stack([sum(weights[j] * col[corner[j]] for j in range(4)) for col in table], 1)


def wbuffer_render(
    mesh: Mesh4,
    view: View4,
    params: LightingParams | None = None,
    resolution: int | tuple[int, int, int] = 64,
    bounds: tuple[np.ndarray, float] | None = None,
    shading: Literal["phong", "gouraud"] = "phong",
    max_candidates: int = 200_000,
) -> WBufferImage:
    """Rasterise a tetrahedral Mesh4 into a w-buffered, lit view-volume voxel image.

    `bounds` = (lo (3,), voxel size); by default a cube around the projection, `resolution`
    voxels per axis. Phong shading lights each voxel with `params` (default LightingParams());
    Gouraud interpolates the mesh's 'intensity' scalar (or lights the vertices first).
    """
    if not isinstance(mesh, Mesh4) or mesh.cell_size != 4:
        raise GeometryError(
            "the w-buffer renders tetrahedra (a 3-manifold); thicken points, curves and "
            "surfaces first"
        )
    params = params if params is not None else LightingParams()
    if params.dim != 4:
        raise GeometryError("the w-buffer lights in 4D: give a 4D light")
    res = _resolution(resolution)
    p3, w = project_to_view_volume(mesh.vertices, view)
    cells = mesh.cells[(w[mesh.cells] > 1e-9 * max(float(view.eye_distance), 1.0)).all(axis=1)]
    if bounds is None:
        used = p3[cells.reshape(-1)] if len(cells) else np.zeros((1, 3))
        lo_c, hi_c = used.min(axis=0), used.max(axis=0)
        centre, half = 0.5 * (lo_c + hi_c), 0.5 * (hi_c - lo_c).max() * 1.02 + 1e-9
        voxel = 2 * half / float(res.max())
        lo = centre - 0.5 * res * voxel
    else:
        lo, voxel = np.asarray(bounds[0], dtype=float).reshape(3), float(bounds[1])
        if not voxel > 0:
            raise GeometryError(f"w-buffer voxel size must be > 0, got {voxel}")
    depth = np.full(int(np.prod(res)), np.inf)
    intensity = np.zeros(int(np.prod(res)), dtype=np.float32)
    if len(cells) == 0:
        return WBufferImage(intensity.reshape(res), depth.reshape(res), lo, voxel)

    normals = mesh_normals(mesh) if shading == "phong" else None
    if shading == "gouraud":
        vertex_i = mesh.scalars.get(INTENSITY)
        if vertex_i is None:
            vertex_i = shade(mesh.vertices, mesh_normals(mesh), view.eye_4d, params)
    elif shading != "phong":
        raise GeometryError(f"w-buffer shading must be 'phong' or 'gouraud', got {shading!r}")

    g = (p3 - lo) / voxel - 0.5  # voxel-index coordinates: voxel centre i sits at g = i
    tet_g = g[cells]  # (T, 4, 3)
    edges3 = tet_g[:, 1:] - tet_g[:, :1]
    det = np.linalg.det(edges3)
    scale = np.abs(edges3).max(axis=(1, 2)) ** 3
    good = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)  # flat (edge-on) tetrahedra vanish
    cells, tet_g, edges3 = cells[good], tet_g[good], edges3[good]
    inv = np.linalg.inv(np.swapaxes(edges3, 1, 2))  # lambda_123 = inv @ (q - g0)
    inv_w = 1.0 / w[cells]  # (T, 4)

    # Step 4: (tetrahedron, scan plane) pairs and the bounding box of each cut polygon.
    z = tet_g[:, :, 2]
    k0 = np.clip(np.ceil(z.min(axis=1)), 0, res[2]).astype(np.int64)
    k1 = np.clip(np.floor(z.max(axis=1)), -1, res[2] - 1).astype(np.int64)
    tet_of_pair, local = _ragged(np.maximum(k1 - k0 + 1, 0))
    kz = k0[tet_of_pair] + local
    # Corners of the cut polygon: where the plane z = k crosses the six edges. Per-coordinate
    # 1D gathers, since fancy indexing of (P, 6, 3) blocks is several times slower.
    cols = [[np.ascontiguousarray(tet_g[:, v, c])[tet_of_pair] for c in range(3)]
            for v in range(4)]
    kzf = kz.astype(float)
    lo_x = np.full(len(kz), np.inf)
    lo_y = np.full(len(kz), np.inf)
    hi_x = np.full(len(kz), -np.inf)
    hi_y = np.full(len(kz), -np.inf)
    for va, vb in _TET_EDGES:
        (xa, ya, za), (xb, yb, zb) = cols[va], cols[vb]
        crosses = (np.minimum(za, zb) <= kzf) & (kzf <= np.maximum(za, zb))
        dz = zb - za
        flat = dz == 0
        t = np.clip(np.where(flat, 0.0, (kzf - za) / np.where(flat, 1.0, dz)), 0.0, 1.0)
        cx_, cy_ = xa + t * (xb - xa), ya + t * (yb - ya)
        lo_x = np.where(crosses, np.minimum(lo_x, cx_), lo_x)
        hi_x = np.where(crosses, np.maximum(hi_x, cx_), hi_x)
        lo_y = np.where(crosses, np.minimum(lo_y, cy_), lo_y)
        hi_y = np.where(crosses, np.maximum(hi_y, cy_), hi_y)
    lo_xy = np.stack([np.clip(np.ceil(lo_x), 0, res[0]), np.clip(np.ceil(lo_y), 0, res[1])],
                     1).astype(np.int64)
    hi_xy = np.stack([np.clip(np.floor(hi_x), -1, res[0] - 1),
                      np.clip(np.floor(hi_y), -1, res[1] - 1)], 1).astype(np.int64)
    nx = np.maximum(hi_xy[:, 0] - lo_xy[:, 0] + 1, 0)
    ny = np.maximum(hi_xy[:, 1] - lo_xy[:, 1] + 1, 0)
    counts = nx * ny
    keep = counts > 0
    tet_of_pair, kz, lo_xy, ny, counts = (
        tet_of_pair[keep], kz[keep], lo_xy[keep], ny[keep], counts[keep]
    )

    # Per pair, the perspective weights bary_i / w_i are affine in the voxel's (x, y) on the
    # scan plane: persp_i = c0_i + a cx_i + b cy_i with (a, b) the offset from the polygon box
    # corner. Kept as separate 1D arrays: numpy repeats and compresses those much faster.
    tinv = inv[tet_of_pair]  # (P, 3, 3)
    full = np.concatenate([-tinv.sum(axis=1, keepdims=True), tinv], axis=1)  # (P, 4, 3)
    corner_q = np.stack([lo_xy[:, 0], lo_xy[:, 1], kz], axis=1).astype(float)
    offset = np.einsum("pij,pj->pi", full, corner_q - tet_g[tet_of_pair, 0])
    offset[:, 0] += 1.0
    iw = inv_w[tet_of_pair]
    c0 = np.ascontiguousarray((offset * iw).T)
    cx = np.ascontiguousarray((full[:, :, 0] * iw).T)
    cy = np.ascontiguousarray((full[:, :, 1] * iw).T)
    stride_x, stride_y = int(res[1] * res[2]), int(res[2])
    cells_t = np.ascontiguousarray(cells.T)
    verts_t = np.ascontiguousarray(mesh.vertices.T)
    normals_t = np.ascontiguousarray(normals.T) if normals is not None else None
    base_vid = (lo_xy[:, 0] * res[1] + lo_xy[:, 1]) * res[2] + kz
    tol = -1e-10 * iw.max(axis=1)

    # Scan lines: each row a of a cut polygon's box is an x-line; on it the four weights are
    # affine in b, so the inside span [b_lo, b_hi] follows from four inequalities.
    nx = np.maximum(hi_xy[keep][:, 0] - lo_xy[:, 0] + 1, 0)
    row_pair, row_a = _ragged(nx)
    row_af = row_a.astype(float)
    b_lo = np.zeros(len(row_pair))
    b_hi = (ny[row_pair] - 1).astype(float)
    row_ok = np.ones(len(row_pair), dtype=bool)
    row_c = []
    row_tol = tol[row_pair]
    for i in range(4):
        c_i = c0[i][row_pair] + row_af * cx[i][row_pair]
        y_i = cy[i][row_pair]
        row_c.append(c_i)
        # c_i + b y_i >= tol: a lower bound on b where y_i > 0, an upper one where y_i < 0.
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = (row_tol - c_i) / y_i
        b_lo = np.where(y_i > 0, np.maximum(b_lo, bound), b_lo)
        b_hi = np.where(y_i < 0, np.minimum(b_hi, bound), b_hi)
        row_ok &= (y_i != 0) | (c_i >= row_tol)
    b_lo = np.ceil(b_lo - 1e-9)
    b_hi = np.floor(b_hi + 1e-9)
    row_count = np.where(row_ok, np.maximum(b_hi - b_lo + 1, 0), 0).astype(np.int64)
    live = row_count > 0
    row_pair, row_a, b_lo, row_count = row_pair[live], row_a[live], b_lo[live], row_count[live]
    row_c = [c_i[live] for c_i in row_c]
    row_y = [np.ascontiguousarray(cy[i][row_pair]) for i in range(4)]
    row_vid = base_vid[row_pair] + row_a * stride_x + b_lo.astype(np.int64) * stride_y
    # Start each row's weights at its first inside voxel.
    row_c = [row_c[i] + b_lo * row_y[i] for i in range(4)]

    # Steps 5-7 in chunks of rows whose voxels fit the memory budget.
    bounds_idx = np.searchsorted(np.cumsum(row_count),
                                 np.arange(0, row_count.sum(), max_candidates))
    bounds_idx = np.unique(np.append(bounds_idx, len(row_count)))
    for s, e in zip(bounds_idx[:-1], bounds_idx[1:], strict=True):
        cnt = row_count[s:e]
        row, loc = _ragged(cnt)
        row += s
        bf = loc.astype(float)
        persp = [np.repeat(row_c[i][s:e], cnt) + bf * np.repeat(row_y[i][s:e], cnt)
                 for i in range(4)]
        # Rounding at the span ends may leave a weight a hair below zero: clamp, never NaN.
        persp = [np.maximum(p_i, 0.0) for p_i in persp]
        vid = np.repeat(row_vid[s:e], cnt) + loc * stride_y
        pair = row_pair[row]
        sum_p = persp[0] + persp[1] + persp[2] + persp[3]
        sample_w = 1.0 / sum_p
        # The w-buffer test: keep, per voxel, the sample nearest the eye so far.
        np.minimum.at(depth, vid, sample_w)
        win = sample_w <= depth[vid]
        if not win.any():
            continue
        vid = vid[win]
        tet = tet_of_pair[pair[win]]
        wts = [p_i[win] * sample_w[win] for p_i in persp]
        corner = [cells_t[j][tet] for j in range(4)]

        if shading == "phong":
            n = normalize(_interpolate(normals_t, wts, corner))
            value = shade(_interpolate(verts_t, wts, corner), n, view.eye_4d, params)
        else:
            value = _interpolate([vertex_i], wts, corner)[:, 0]
        intensity[vid] = value
    return WBufferImage(intensity.reshape(res), depth.reshape(res), lo, voxel)


def wbuffer_points(image: WBufferImage) -> Mesh3:
    """The occupied voxels as a point Mesh3 with 'intensity' and 'depth' scalars."""
    idx = np.argwhere(image.occupied)
    pts = image.centers(idx)
    t = tuple(idx.T)
    return Mesh3(
        pts, np.arange(len(pts)).reshape(-1, 1),
        {INTENSITY: image.intensity[t].astype(float), "depth": image.depth[t]},
        name="w-buffer points",
    )


# Kuhn split of a unit cube into 6 tetrahedra sharing the main diagonal (corner bits x, y, z).
_CUBE_TETS = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7],
                       [0, 4, 5, 7], [0, 4, 6, 7]])
_CORNERS = np.array([[(c >> 2) & 1, (c >> 1) & 1, c & 1] for c in range(8)])


def isosurface(
    field: np.ndarray,
    level: float,
    lo: np.ndarray,
    voxel: float,
    values: np.ndarray | None = None,
) -> Mesh3:
    """Marching tetrahedra on a voxel grid: the triangle Mesh3 of field == level.

    Sample (i, j, k) sits at lo + ((i, j, k) + 0.5) * voxel. Triangles face away from the region
    where field > level. `values` (same shape), when given, becomes the 'intensity' scalar,
    taken from the endpoint of each crossed edge that lies inside.
    """
    f = np.asarray(field, dtype=float)
    if f.ndim != 3 or min(f.shape) < 2:
        raise GeometryError(f"isosurface needs a 3D grid of at least 2^3 samples, got {f.shape}")
    sx, sy, sz = f.shape
    inside = f > level
    # Cubes with both inside and outside corners are the only ones that produce triangles.
    cube_any = np.zeros((sx - 1, sy - 1, sz - 1), dtype=bool)
    cube_all = np.ones_like(cube_any)
    for dx, dy, dz in _CORNERS:
        c = inside[dx:sx - 1 + dx, dy:sy - 1 + dy, dz:sz - 1 + dz]
        cube_any |= c
        cube_all &= c
    base = np.argwhere(cube_any & ~cube_all)  # (C, 3)
    corner_idx = base[:, None, :] + _CORNERS[None]  # (C, 8, 3)
    flat = (corner_idx[..., 0] * sy + corner_idx[..., 1]) * sz + corner_idx[..., 2]
    tv = flat[:, _CUBE_TETS].reshape(-1, 4)  # (6C, 4) global sample ids
    fin = inside.reshape(-1)[tv]
    n_in = fin.sum(axis=1)
    tv, fin, n_in = tv[(n_in > 0) & (n_in < 4)], fin[(n_in > 0) & (n_in < 4)], n_in[
        (n_in > 0) & (n_in < 4)]
    order = np.argsort(~fin, axis=1, kind="stable")  # inside corners first
    o = np.take_along_axis(tv, order, axis=1)
    tri_edges = []
    one = n_in == 1
    tri_edges.append(np.stack([o[one][:, [0, 1]], o[one][:, [0, 2]], o[one][:, [0, 3]]], 1))
    three = n_in == 3
    tri_edges.append(np.stack([o[three][:, [0, 3]], o[three][:, [1, 3]], o[three][:, [2, 3]]], 1))
    two = n_in == 2
    q = o[two]
    ac, ad, bd, bc = q[:, [0, 2]], q[:, [0, 3]], q[:, [1, 3]], q[:, [1, 2]]
    tri_edges.append(np.stack([ac, ad, bd], 1))
    tri_edges.append(np.stack([ac, bd, bc], 1))
    edges = np.concatenate(tri_edges)  # (F, 3, 2): (inside, outside) sample ids per corner
    fv = f.reshape(-1)
    key = np.minimum(edges[..., 0], edges[..., 1]) * f.size + np.maximum(
        edges[..., 0], edges[..., 1])
    uniq, first, inv = np.unique(key.reshape(-1), return_index=True, return_inverse=True)
    e_in = edges.reshape(-1, 2)[first, 0]
    e_out = edges.reshape(-1, 2)[first, 1]
    fa, fb = fv[e_in], fv[e_out]
    t = np.clip((level - fa) / np.where(fb != fa, fb - fa, 1.0), 0.0, 1.0)

    def pos(ids):
        i, rem = np.divmod(ids, sy * sz)
        j, k = np.divmod(rem, sz)
        return np.stack([i, j, k], axis=1).astype(float)

    pts = lo + (pos(e_in) + t[:, None] * (pos(e_out) - pos(e_in)) + 0.5) * voxel
    faces = inv.reshape(-1, 3)
    # Orient: the face normal should point from the inside corners to the outside ones.
    p = pts[faces]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    away = pos(edges[..., 1].reshape(-1)).reshape(-1, 3, 3).mean(1) - pos(
        edges[..., 0].reshape(-1)).reshape(-1, 3, 3).mean(1)
    flip = np.einsum("ij,ij->i", nrm, away) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    scalars = {}
    if values is not None:
        scalars[INTENSITY] = np.asarray(values, dtype=float).reshape(-1)[e_in]
    return Mesh3(pts, faces, scalars, name="isosurface")


def _blur(field: np.ndarray, passes: int) -> np.ndarray:
    """`passes` rounds of the [1, 2, 1] / 4 filter along each axis (zero outside)."""
    f = field
    for _ in range(passes):
        for axis in range(3):
            p = np.pad(f, [(1, 1) if a == axis else (0, 0) for a in range(3)])
            lo = np.take(p, range(0, f.shape[axis]), axis=axis)
            hi = np.take(p, range(2, f.shape[axis] + 2), axis=axis)
            f = 0.25 * lo + 0.5 * f + 0.25 * hi
    return f


def wbuffer_isosurface(image: WBufferImage, smooth: int = 1) -> Mesh3:
    """The boundary of the occupied view volume as triangles carrying the voxel intensities.

    `smooth` rounds of a [1, 2, 1] filter on the occupancy first take the voxel staircase off
    the surface (0: the raw voxel boundary); intensities are averaged with the same filter over
    occupied voxels only, so empty space never darkens them.
    """
    if smooth < 0:
        raise GeometryError(f"isosurface smoothing must be >= 0 passes, got {smooth}")
    pad = 1 + int(smooth)
    occ = np.pad(image.occupied.astype(float), pad)
    weighted = np.pad(np.where(image.occupied, image.intensity, 0.0).astype(float), pad)
    occ_s, weighted_s = _blur(occ, smooth), _blur(weighted, smooth)
    vals = np.where(occ_s > 1e-12, weighted_s / np.maximum(occ_s, 1e-12), 0.0)
    return isosurface(occ_s, 0.5, image.lo - pad * image.voxel, image.voxel, vals)
