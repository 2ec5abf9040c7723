"""4D normals of 3-manifolds (Hanson & Heng, step 2 of the 4D rendering pipeline).

Three ways, as the paper lists them: the 4D cross product of three tangent vectors (the cofactor
vector of Eq. 5), the gradient of an implicit hypersurface (3-sphere, superquadric), and the
volume-weighted average of the cell normals of a general tetrahedral mesh. Cells are first
oriented consistently (neighbours induce opposite orientations on their shared face) and each
connected piece is then turned outward (positive enclosed volume), so that averaged normals
never cancel and point outward where there is an outside.

Which of them lights a shape's part is `lit_part`'s choice, the one place the scene and the
export ask: the closed form where the shape has one, flat facets for a polytope, the average only
otherwise.

One convention: `cross4` is the geometry core's `transforms.cross4` (X . y = det[a; b; c; y]),
and "outward" means cross4(p1-p0, p2-p0, p3-p0) points out of the object, the winding every
registry mesh already has (so `orient_cells` leaves those meshes as they are). Triangle meshes
in 3D get the same treatment (the 3D comparison lighting uses it).
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.transforms import cross4

if TYPE_CHECKING:  # annotations only: the shapes package imports this module
    from server.fourd.shapes.base import Shape

_TINY = 1e-300
#: The names a part's 4D normal components ride under as scalars (through slicing, to be lit
#: at the cut points).
NORMAL_SCALARS = ("_n0", "_n1", "_n2", "_n3")


def normalize(v: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """Unit vectors along the last axis; zero vectors become `fallback` (or zero), never NaN."""
    v = np.asarray(v, dtype=float)
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = length > _TINY
    out = np.where(ok, v / np.where(ok, length, 1.0), 0.0)
    if fallback is not None:
        out = np.where(ok, out, np.broadcast_to(fallback, out.shape))
    return out


def diffuse_eq5(light: np.ndarray, p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hanson Eq. 5 in the core's orientation: det[P; Q; R; L] / (|L| |cross4(P, Q, R)|), >= 0.

    det[P; Q; R; L] = L . cross4(P, Q, R): tangents ordered as a tetrahedron's edges
    (p1 - p0, p2 - p0, p3 - p0) of a mesh wound the core's way give the outward side. The
    paper prints the light in the first column, Det[L, P, Q, R] = -det[P; Q; R; L]: the same
    equation for the tangents listed in the opposite order.
    """
    light, p, q, r = np.broadcast_arrays(*(np.asarray(x, float) for x in (light, p, q, r)))
    det = np.linalg.det(np.stack([p, q, r, light], axis=-2))
    h = np.linalg.norm(light, axis=-1) * np.linalg.norm(cross4(p, q, r), axis=-1)
    return np.maximum(0.0, np.divide(det, h, out=np.zeros_like(det), where=h > _TINY))


def implicit_normals(points: np.ndarray, gradient) -> np.ndarray:
    """Unit normals of the level set f = const from `gradient(points) -> (N, 4)`."""
    pts = np.asarray(points, dtype=float)
    g = np.asarray(gradient(pts), dtype=float)
    if g.shape != pts.shape:
        raise GeometryError(f"gradient returned shape {g.shape}, expected {pts.shape}")
    # Where the gradient vanishes (a critical point) fall back to the radial direction.
    return normalize(g, fallback=normalize(pts, fallback=np.array([0.0, 0.0, 0.0, 1.0])))


def sphere3_normals(points: np.ndarray, center=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """Outward unit normals of a 3-sphere: the gradient of |x - c|^2, i.e. (x - c) / |x - c|."""
    c = np.asarray(center, dtype=float)
    return implicit_normals(np.asarray(points, float) - c, lambda x: 2.0 * x)


def superquadric_gradient(points: np.ndarray, gamma: float) -> np.ndarray:
    """Gradient of sum |x_i|^gamma (the superquadric of the paper; gamma >= 1)."""
    if not gamma >= 1.0:
        raise GeometryError(f"superquadric exponent must be >= 1, got {gamma}")
    x = np.asarray(points, dtype=float)
    return gamma * np.sign(x) * np.abs(x) ** (gamma - 1.0)


def superquadric_normals(points: np.ndarray, gamma: float) -> np.ndarray:
    """Outward unit normals of |x|^g + |y|^g + |z|^g + |w|^g = r from its gradient."""
    return implicit_normals(points, lambda x: superquadric_gradient(x, gamma))


def cell_normals(vertices: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Unnormalised normals of codimension-1 simplices: |n| = (d-1)! x cell volume.

    Tetrahedra in 4D use the 4D cross product of their edges, triangles in 3D the ordinary one.
    """
    v = np.asarray(vertices, dtype=float)
    c = np.asarray(cells)
    dim = v.shape[1]
    if c.shape[1] != dim:
        raise GeometryError(
            f"cell normals need {dim}-vertex cells in {dim}D (a hypersurface), got {c.shape[1]}"
        )
    p = v[c]
    edges = p[:, 1:] - p[:, :1]
    if dim == 4:
        return cross4(edges[:, 0], edges[:, 1], edges[:, 2])
    if dim == 3:
        return np.cross(edges[:, 0], edges[:, 1])
    raise GeometryError(f"cell normals are defined in 3D and 4D, not {dim}D")


def _face_keys(cells: np.ndarray):
    """Each cell's faces (opposite each vertex), sorted, with the orientation sign they inherit."""
    m, k = cells.shape
    faces = np.stack([np.delete(cells, i, axis=1) for i in range(k)], axis=1)  # (m, k, k-1)
    inversions = np.zeros((m, k), dtype=np.int64)
    for i in range(k - 1):
        for j in range(i + 1, k - 1):
            inversions += faces[:, :, i] > faces[:, :, j]
    sign = np.where(inversions % 2 == 0, 1, -1) * np.where(np.arange(k) % 2 == 0, 1, -1)
    return np.sort(faces, axis=2).reshape(m * k, k - 1), sign.reshape(-1)


def _row_keys(rows: np.ndarray, n: int) -> np.ndarray:
    """One int64 per row of small sorted non-negative ints < n (rows of up to 3 entries)."""
    key = np.zeros(len(rows), dtype=np.int64)
    for j in range(rows.shape[1]):
        key = key * n + rows[:, j]
    return key


def cell_adjacency(cells: np.ndarray):
    """Pairs of cells sharing a face (manifold faces only) and whether one must flip to agree.

    Returns (a, b, flip): neighbouring cells agree when they induce opposite orientations on
    their shared face; `flip` is True where they induce the same one.
    """
    return face_incidence(cells)[:3]


def face_incidence(cells: np.ndarray):
    """`cell_adjacency`'s (a, b, flip), and a cell at each open face (a face of one cell only)
    and at each non-manifold one (a face of three cells or more)."""
    cells = np.asarray(cells, dtype=np.int64)
    m, k = cells.shape
    faces, sign = _face_keys(cells)
    owner = np.repeat(np.arange(m), k)
    n = int(cells.max()) + 1 if cells.size else 1
    if k - 1 <= 3 and float(n) ** (k - 1) < 2.0**62:
        key = _row_keys(faces, n)
    else:  # too many vertices for one integer key: number the distinct faces first
        key = np.unique(faces, axis=0, return_inverse=True)[1].reshape(-1)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    count = np.diff(np.r_[start, len(ks)])
    pair = start[count == 2]  # a manifold face: exactly two cells
    i, j = order[pair], order[pair + 1]
    return (owner[i], owner[j], sign[i] == sign[j], owner[order[start[count == 1]]],
            owner[order[start[count > 2]]])


def connected_labels(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Component label (the smallest member index) of each of n nodes joined by edges (a, b)."""
    labels = np.arange(n)
    if len(a) == 0:
        return labels
    while True:
        low = np.minimum(labels[a], labels[b])
        new = labels.copy()
        np.minimum.at(new, a, low)
        np.minimum.at(new, b, low)
        new = new[new]  # pointer jumping: shortcut chains of labels
        if np.array_equal(new, labels):
            return labels
        labels = new


def coherent_flips(m: int, a: np.ndarray, b: np.ndarray, flip_rel: np.ndarray,
                   labels: np.ndarray) -> np.ndarray:
    """Per cell, whether to turn it over so that its neighbours agree with it: propagated from
    each component's first cell along a breadth-first tree (`cell_adjacency`'s pairs and
    flips, `connected_labels`' labels); a non-orientable piece ends as its tree has it."""
    flip = np.zeros(m, dtype=bool)
    if flip_rel.any():  # already coherent (the usual case for built shapes): no search needed
        roots = np.nonzero(labels == np.arange(m))[0]
        for child, parent, edge in bfs_tree(m, a, b, roots):
            flip[child] = flip[parent] ^ flip_rel[edge]
    return flip


def bfs_tree(n: int, a: np.ndarray, b: np.ndarray, roots: np.ndarray):
    """Breadth-first forest over undirected edges (a, b): per level, arrays (child, parent, edge).

    Vectorised per level, each level reading only its frontier's edges (a table of edges by
    node), so the whole search reads every edge twice: no per-node Python loop, and no pass
    over all edges per level (a mesh's diameter is hundreds of levels).
    """
    src = np.concatenate([a, b])
    by_src = np.argsort(src, kind="stable")
    dst = np.concatenate([b, a])[by_src]
    eid = np.concatenate([np.arange(len(a)), np.arange(len(a))])[by_src]
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=start[1:])
    visited = np.zeros(n, dtype=bool)
    frontier = np.unique(np.asarray(roots, dtype=np.int64))
    visited[frontier] = True
    levels = []
    while len(frontier):
        lo = start[frontier]
        count = start[frontier + 1] - lo
        e = np.repeat(lo - (np.cumsum(count) - count), count) + np.arange(int(count.sum()))
        child = dst[e]
        fresh = ~visited[child]
        # one parent per child: the first edge that reaches it
        child, first = np.unique(child[fresh], return_index=True)
        if not len(child):
            break
        parent = np.repeat(frontier, count)[fresh][first]
        levels.append((child, parent, eid[e][fresh][first]))
        visited[child] = True
        frontier = child
    return levels


def orient_cells(vertices: np.ndarray, cells: np.ndarray, outward: bool = True) -> np.ndarray:
    """Cells reordered so neighbours agree and each connected piece faces outward.

    Outward means a positive sum of (centroid - piece centre) . normal: for a closed hypersurface
    that is d times its enclosed volume, independent of the centre; for an open piece it is the
    side facing away from its centre. Non-orientable pieces keep a spanning-tree orientation.
    """
    v = np.asarray(vertices, dtype=float)
    cells = np.array(cells, dtype=np.int64, copy=True)
    m = len(cells)
    if m == 0:
        return cells
    a, b, flip_rel = cell_adjacency(cells)
    labels = connected_labels(m, a, b)
    flip = coherent_flips(m, a, b, flip_rel, labels)
    if outward:
        n = cell_normals(v, cells) * np.where(flip, -1.0, 1.0)[:, None]
        centroid = v[cells].mean(axis=1)
        dim = v.shape[1]
        count = np.bincount(labels, minlength=m).astype(float)
        centre = np.stack(
            [np.bincount(labels, centroid[:, i], minlength=m) for i in range(dim)], axis=1
        ) / np.maximum(count, 1.0)[:, None]
        flux = np.einsum("ij,ij->i", centroid - centre[labels], n)
        piece_flux = np.bincount(labels, flux, minlength=m)
        flip ^= piece_flux[labels] < 0
    cells[flip, -2], cells[flip, -1] = cells[flip, -1].copy(), cells[flip, -2].copy()
    return cells


def vertex_normals(
    vertices: np.ndarray, cells: np.ndarray, orient: bool = True
) -> np.ndarray:
    """Unit vertex normals: volume-weighted average of the (oriented) incident cell normals.

    Vertices in no cell, or where the incident normals cancel, get a zero normal (never NaN):
    lighting then gives them zero diffuse and specular intensity.
    """
    v = np.asarray(vertices, dtype=float)
    c = orient_cells(v, cells) if orient else np.asarray(cells, dtype=np.int64)
    n = cell_normals(v, c)  # magnitude proportional to volume: the weighting is built in
    dim = v.shape[1]
    flat = c.reshape(-1)
    acc = np.stack(
        [np.bincount(flat, np.repeat(n[:, i], c.shape[1]), minlength=len(v)) for i in range(dim)],
        axis=1,
    )
    return normalize(acc)


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def mesh_normals(mesh: Mesh4 | Mesh3, orient: bool = True) -> np.ndarray:
    """The mesh's own normals where it carries them, else averaged cell normals (see above).

    Averaged normals are remembered per mesh object (meshes are immutable), so lighting the
    same object every frame orients and averages its cells once.
    """
    if mesh.normals is not None:
        if not np.all(np.isfinite(mesh.normals)):
            raise GeometryError(f"{type(mesh).__name__} {mesh.name!r} carries non-finite normals")
        return mesh.normals
    if mesh.cell_size != mesh.DIM:
        raise GeometryError(
            f"{type(mesh).__name__} {mesh.name!r} has {mesh.kind}: normals need "
            f"{'tetrahedra' if mesh.DIM == 4 else 'triangles'} (thicken points, curves and "
            "surfaces first: server.fourd.thicken.thicken)"
        )
    cached = _CACHE.get(mesh)
    if cached is not None and cached[0] == orient:
        return cached[1]
    normals = vertex_normals(mesh.vertices, mesh.cells, orient=orient)
    _CACHE[mesh] = (orient, normals)
    return normals


def lit_part(shape: Shape, part_name: str) -> tuple[Mesh4, np.ndarray]:
    """The part as 4D light shades it, carrying its unit normals, and those normals."""
    mesh = shape.meshes[part_name]
    if mesh.cell_size != 4:
        raise GeometryError(f"part {part_name!r} of {shape.name} has {mesh.kind}: 4D light needs "
                            "tetrahedra (thicken it first: server.fourd.thicken.thicken)")
    # Facets and the implicit describe the primary part (the polytope, the smooth 3-manifold).
    primary = part_name == next(iter(shape.meshes))
    if primary and shape.facets is not None:
        # flat facets: an average over a polytope's ridge would lean with the triangulation, so
        # each facet gets its own exact normal, on vertices split per facet
        lit = _split_facets(mesh, shape.facets)
        return lit, lit.normals
    if mesh.normals is not None:  # built exact (the 3-sphere's, a tube's Eq. 7): kept
        return mesh, mesh_normals(mesh)
    normals = None
    # the gradient of an analytic implicit (superquadric, Gaussian graph) is the closed form; a
    # finite-difference one (a user's field) is not, and the average stays
    if primary and shape.implicit is not None and getattr(shape.implicit, "analytic", False):
        gradient = np.asarray(shape.implicit(mesh.vertices)[1], dtype=float)
        normals = normalize(gradient)
        # a critical point (the gradient vanishes) has no closed form: the average there
        flat = ~np.any(normals != 0.0, axis=1)
        if flat.any():
            normals[flat] = mesh_normals(mesh)[flat]
    if normals is None:
        normals = mesh_normals(mesh)
    return Mesh4(mesh.vertices, mesh.cells, mesh.scalars, normals, mesh.name), normals


def _split_facets(mesh: Mesh4, facets: np.ndarray) -> Mesh4:
    """The mesh with every vertex copied once per facet using it, each copy carrying its facet's
    unit normal (the sum of the facet's cell normals: exact for a flat facet)."""
    facets = np.asarray(facets)
    m, nv = len(mesh.cells), len(mesh.vertices)
    if facets.shape != (m,) or not np.issubdtype(facets.dtype, np.integer) or (
            m and facets.min() < 0):
        raise GeometryError(f"{mesh.name!r}: facets must be {m} non-negative integers, one per "
                            f"tetrahedron, got shape {facets.shape} of {facets.dtype}")
    facets = facets.astype(np.int64)
    n_facets = int(facets.max()) + 1 if m else 0
    key = facets[:, None] * nv + mesh.cells  # one key per (facet, vertex) pair
    if n_facets * nv <= 16 * key.size:  # few facets (a polytope): a scatter table, no sort
        used = np.zeros(n_facets * nv, dtype=bool)
        used[key] = True
        keys = np.flatnonzero(used)
        number = np.cumsum(used) - 1
        cells = number[key]
    else:
        keys, inverse = np.unique(key, return_inverse=True)
        cells = inverse.reshape(key.shape)
    # copies come facet by facet in the original vertex order, so every copy of an edge runs
    # the same way and the cut points of neighbouring facets' slices coincide bit for bit
    source, facet_of = keys % nv, keys // nv
    n = cell_normals(mesh.vertices, mesh.cells)
    total = np.stack([np.bincount(facets, n[:, i], minlength=n_facets) for i in range(4)], axis=1)
    normals = normalize(total)[facet_of]
    scalars = {k: s[source] for k, s in mesh.scalars.items()}
    return Mesh4(mesh.vertices[source], cells, scalars, normals, mesh.name)


def double_cover(mesh: Mesh4 | Mesh3) -> Mesh4 | Mesh3:
    """Both sides of a one-sided (or open) hypersurface: a copy with reversed cells and normals."""
    n = mesh_normals(mesh)
    nv = len(mesh.vertices)
    cells = mesh.cells.copy()
    cells[:, [-2, -1]] = cells[:, [-1, -2]]
    return type(mesh)(
        np.concatenate([mesh.vertices, mesh.vertices]),
        np.concatenate([mesh.cells, cells + nv]),
        {k: np.concatenate([s, s]) for k, s in mesh.scalars.items()},
        np.concatenate([n, -n]),
        mesh.name,
    )


def fold_contour(mesh3: Mesh3) -> Mesh3:
    """The apparent contour of a projected 3-manifold: its fold faces, as a triangle Mesh3.

    With cells oriented coherently (combinatorially, as in 4D), two neighbours whose projected
    tetrahedra have opposite signed volumes fold over their shared face: there the 4D line of
    sight grazes the object, and for a closed object these faces bound its 3D image. This is
    the surface the paper's comparison (3D projection, 3D light) shades for a 3-manifold.
    """
    if mesh3.cell_size != 4:
        raise GeometryError(f"fold contours are made from projected tetrahedra, got {mesh3.kind}")
    cells = orient_cells(mesh3.vertices, mesh3.cells, outward=False)
    e = mesh3.vertices[cells[:, 1:]] - mesh3.vertices[cells[:, :1]]
    sign = np.sign(np.linalg.det(e))
    a, b, _ = cell_adjacency(cells)
    fold = (sign[a] != sign[b]) & (sign[a] != 0) & (sign[b] != 0)
    a, b = a[fold], b[fold]
    shared = (cells[a][:, :, None] == cells[b][:, None, :]).any(axis=2)  # three True per row
    order = np.argsort(~shared, axis=1, kind="stable")[:, :3]
    faces = np.take_along_axis(cells[a], order, axis=1)
    return Mesh3(mesh3.vertices, faces, dict(mesh3.scalars), None, mesh3.name)
