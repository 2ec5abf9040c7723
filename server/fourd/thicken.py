"""Thickening (Hanson & Heng, Table 1 and Eq. 7): points, curves and surfaces made 3-manifolds.

A d-manifold in 4D gets a (3 - d)-sphere of radius r in its normal space at every point: a
surface a circle, a curve a 2-sphere, a point a 3-sphere. The result is a tetrahedral Mesh4
whose vertex normals are exact (the unit vector from the base point, Eq. 7), ready to be lit,
projected and sliced like any other 3-manifold.

Normal spaces come from analytic tangents when the surface supplies them, else from the mesh:
the area-weighted sum of the projectors onto the incident triangles' planes, whose smallest
eigenvectors span the normal plane (no division by a tangent length, so stable at poles and
zero tangents). Vertices with no usable triangle take the normal space of their neighbours.
Frames (N1, N2) are carried from vertex to vertex by projection (a discrete parallel transport)
along a breadth-first tree, and every mesh edge records how the circle samples at its two ends
line up (a shift and possibly a reversal), so frames need not be globally consistent: the
normal bundles of the Steiner surface and of other one-sided surfaces are handled without a
double cover, since the circle bundle of a surface in 4D is a closed 3-manifold whichever side
is which. Where the rounded shifts do not close up around a triangle (a twist of d steps: the
Steiner surface's twisted normal bundle, along the seam of the transport tree), that triangle's
bundle is not a stack of prisms but of k slabs, each a cone from a new vertex over its sides
(the three edge strips, cut like the neighbours' prisms, and two polygons shared with the next
slabs), so every tube is closed: each face in exactly two tetrahedra. Tetrahedra are wound the
core's way, outward, and coherently; a few slivers of those slabs lean over (about 0.2 % of
the Steiner tube's tetrahedra, 1e-4 of its volume).
"""

from __future__ import annotations

import numpy as np

from server.fourd.mesh import GeometryError, Mesh4
from server.fourd.normals import bfs_tree, connected_labels, normalize, orient_cells
from server.fourd.transforms import cross4

_EYE4 = np.eye(4)


def _edges(cells: np.ndarray) -> np.ndarray:
    """Unique undirected edges (i < j) of a simplicial cell array."""
    k = cells.shape[1]
    pairs = [cells[:, [i, j]] for i in range(k) for j in range(i + 1, k)]
    e = np.sort(np.concatenate(pairs), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    if len(e) == 0:
        return e.reshape(0, 2)
    n = int(e.max()) + 1
    key = np.unique(e[:, 0] * n + e[:, 1])  # one integer per edge: a 1D sort, not a row sort
    return np.stack([key // n, key % n], axis=1)


def _accumulate(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum (M, ...) values into n bins by index, vectorised per component."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(index, flat[:, i], minlength=n) for i in range(flat.shape[1])], 1)
    return out.reshape((n,) + values.shape[1:])


def _span_projector(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Projector onto span of (M, d, 4) vectors and whether they span d dimensions."""
    g = np.einsum("mik,mjk->mij", vectors, vectors)
    d = vectors.shape[1]
    scale = np.maximum(np.einsum("mii->m", g), 1e-300)
    if d == 1:
        ok = g[:, 0, 0] > 1e-24
        inv = np.where(ok, 1.0 / np.where(ok, g[:, 0, 0], 1.0), 0.0)[:, None, None]
    else:
        det = g[:, 0, 0] * g[:, 1, 1] - g[:, 0, 1] * g[:, 1, 0]
        ok = det > 1e-12 * scale**2
        safe = np.where(ok, det, 1.0)
        inv = np.stack(
            [np.stack([g[:, 1, 1], -g[:, 0, 1]], -1), np.stack([-g[:, 1, 0], g[:, 0, 0]], -1)], 1
        ) / safe[:, None, None]
        inv = np.where(ok[:, None, None], inv, 0.0)
    proj = np.einsum("mia,mij,mjb->mab", vectors, inv, vectors)
    return proj, ok


def _normal_projectors_from_mesh(vertices: np.ndarray, cells: np.ndarray):
    """Per-vertex normal-space projectors from the incident cells (triangles or segments)."""
    n = len(vertices)
    p = vertices[cells]
    edges = p[:, 1:] - p[:, :1]  # (M, d, 4) tangent vectors of each cell
    proj, ok = _span_projector(edges)
    d = edges.shape[1]
    if d == 2:
        weight = 0.5 * np.sqrt(np.maximum(
            np.einsum("mi,mi->m", edges[:, 0], edges[:, 0])
            * np.einsum("mi,mi->m", edges[:, 1], edges[:, 1])
            - np.einsum("mi,mi->m", edges[:, 0], edges[:, 1]) ** 2, 0.0))
    else:
        weight = np.linalg.norm(edges[:, 0], axis=1)
    weight = np.where(ok, weight, 0.0)
    k = cells.shape[1]
    tangent = _accumulate(cells.reshape(-1), np.repeat(proj * weight[:, None, None], k, 0), n)
    total = _accumulate(cells.reshape(-1), np.repeat(weight, k), n)
    _, vecs = np.linalg.eigh(tangent)  # ascending: the first 4 - d span the normal space
    basis = np.swapaxes(vecs[:, :, : 4 - d], 1, 2)
    valid = total > 0
    # Tangent spread over more than d dimensions (a cusp, a pinch) still gives a best fit.
    pn = np.einsum("nik,nil->nkl", basis, basis)
    return pn, valid


def _normal_projectors_from_tangents(tangents: np.ndarray):
    """Normal-space projectors I - T T^+ from analytic tangents (N, d, 4)."""
    proj, ok = _span_projector(np.asarray(tangents, dtype=float))
    return _EYE4 - proj, ok


def _fill_from_neighbours(pn: np.ndarray, valid: np.ndarray, edges: np.ndarray, m: int):
    """Give invalid vertices the mean normal space of their valid neighbours, ring by ring."""
    n = len(pn)
    valid = valid.copy()
    pn = pn.copy()
    a, b = edges[:, 0], edges[:, 1]
    while not valid.all():
        src = np.concatenate([a, b])
        dst = np.concatenate([b, a])
        use = valid[src] & ~valid[dst]
        if not use.any():
            break
        acc = _accumulate(dst[use], pn[src[use]], n)
        got = np.zeros(n, dtype=bool)
        got[dst[use]] = True
        _, vecs = np.linalg.eigh(acc[got])
        basis = np.swapaxes(vecs[:, :, 4 - m:], 1, 2)
        pn[got] = np.einsum("nik,nil->nkl", basis, basis)
        valid |= got
    if not valid.all():
        # An isolated vertex with no usable neighbour: any normal space is as good as another.
        default = np.zeros((4, 4))
        default[4 - m:, 4 - m:] = np.eye(m)
        pn[~valid] = default
    return pn


def _basis_of(pn: np.ndarray, m: int) -> np.ndarray:
    _, vecs = np.linalg.eigh(pn)
    return np.swapaxes(vecs[:, :, 4 - m:], 1, 2)


def _transport(parent_frame: np.ndarray, pn_child: np.ndarray, own: np.ndarray) -> np.ndarray:
    """Project the parent's frame into the child's normal space and re-orthonormalise it.

    Vectors that project to (almost) nothing are replaced by the child's own basis vectors
    before Gram-Schmidt, so the result is always an orthonormal frame.
    """
    m = parent_frame.shape[1]
    cand = np.einsum("nkl,nil->nik", pn_child, parent_frame)
    out = np.empty_like(cand)
    for i in range(m):
        v = cand[:, i]
        for j in range(i):
            v = v - np.einsum("nk,nk->n", v, out[:, j])[:, None] * out[:, j]
        ok = np.linalg.norm(v, axis=1) > 1e-6
        if not ok.all():
            # Pick the child's own basis vector least aligned with what is already there.
            alt = own.copy()
            for j in range(i):
                alt = alt - np.einsum("nak,nk->na", alt, out[:, j])[:, :, None] * out[:, None, j]
            best = np.argmax(np.linalg.norm(alt, axis=2), axis=1)
            v = np.where(ok[:, None], v, alt[np.arange(len(alt)), best])
        out[:, i] = normalize(v)
    return out


def normal_frames(
    vertices: np.ndarray,
    cells: np.ndarray,
    tangents: np.ndarray | None = None,
) -> np.ndarray:
    """Orthonormal frames (N, 4 - d, 4) of the normal spaces of a d-mesh (d = 1 or 2) in 4D.

    `tangents` (N, d, 4), when given, are analytic tangents; where they are degenerate (a zero
    tangent at a pole) the mesh estimate is used, and where that fails too, the neighbours'.
    Frames vary smoothly along a breadth-first tree of the mesh (discrete parallel transport).
    """
    v = np.asarray(vertices, dtype=float)
    cells = np.asarray(cells, dtype=np.int64)
    d = cells.shape[1] - 1
    m = 4 - d
    n = len(v)
    pn, valid = _normal_projectors_from_mesh(v, cells)
    if tangents is not None:
        t = np.asarray(tangents, dtype=float)
        if t.shape != (n, d, 4) or not np.all(np.isfinite(t)):
            raise GeometryError(
                f"analytic tangents must be finite with shape ({n}, {d}, 4), got {t.shape}"
            )
        pa, ok = _normal_projectors_from_tangents(t)
        pn = np.where(ok[:, None, None], pa, pn)
        valid = valid | ok
    edges = _edges(cells)
    pn = _fill_from_neighbours(pn, valid, edges, m)
    own = _basis_of(pn, m)
    frames = own.copy()
    labels = connected_labels(n, edges[:, 0], edges[:, 1])
    roots = np.nonzero(labels == np.arange(n))[0]
    depth = np.zeros(n, dtype=np.int64)
    branch = np.arange(n)
    in_tree = np.zeros(len(edges), dtype=bool)
    is_root = labels == np.arange(n)
    for child, parent, edge in bfs_tree(n, edges[:, 0], edges[:, 1], roots):
        frames[child] = _transport(frames[parent], pn[child], own[child])
        depth[child] = depth[parent] + 1
        branch[child] = np.where(is_root[parent], child, branch[parent])
        in_tree[edge] = True
    if d == 1:
        frames = _spread_loop_holonomy(frames, pn, own, edges, labels, depth, branch, in_tree)
    return frames


def _rotation_log(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis (unit) and angle of 3x3 rotations (batched); a is orthonormalised first."""
    u, _, vt = np.linalg.svd(a)
    r = u @ vt
    angle = np.arccos(np.clip((np.einsum("nii->n", r) - 1.0) / 2.0, -1.0, 1.0))
    axis = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], 1)
    # Near pi the antisymmetric part vanishes: the axis is then the eigenvector for 1.
    near_pi = np.linalg.norm(axis, axis=1) < 1e-6
    if near_pi.any():
        sym = r[near_pi] + np.swapaxes(r[near_pi], 1, 2)
        _, vecs = np.linalg.eigh(sym)
        axis[near_pi] = vecs[:, :, -1]
    return normalize(axis, fallback=np.array([1.0, 0.0, 0.0])), angle


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) by angle about axis."""
    k = np.zeros((len(axis), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _spread_loop_holonomy(frames, pn, own, edges, labels, depth, branch, in_tree):
    """Closed curves: share the transport's mismatch at the seam evenly over the whole loop.

    The breadth-first tree of a closed chain runs down two branches from the root that meet at
    one seam edge; the frame carried across it differs from the other side by a rotation A
    (the holonomy). Frames are turned by exp(-p/L log A) at loop position p, so every edge
    carries the same small twist |log A| / L instead of one edge carrying all of it.
    """
    n = len(frames)
    degree = np.bincount(edges.reshape(-1), minlength=n)
    n_vert = np.bincount(labels, minlength=n)
    n_edge = np.bincount(labels[edges[:, 0]], minlength=n)
    bad = np.bincount(labels, weights=(degree != 2).astype(float), minlength=n)
    seam = np.nonzero(~in_tree)[0]
    comp = labels[edges[seam, 0]]
    cycle = (n_vert[comp] == n_edge[comp]) & (bad[comp] == 0) & (n_vert[comp] >= 3)
    seam, comp = seam[cycle], comp[cycle]
    if len(seam) == 0:
        return frames
    i, j = edges[seam, 0], edges[seam, 1]
    carried = _transport(frames[i], pn[j], own[j])
    a = np.einsum("nrk,nsk->nrs", carried, frames[j])  # carried = A @ frames[j]
    if (np.linalg.det(a) <= 0).any():
        keep = np.linalg.det(a) > 0
        i, j, a, comp = i[keep], j[keep], a[keep], comp[keep]
    axis, angle = _rotation_log(a)
    loop_axis = np.zeros((n, 3))
    loop_angle = np.zeros(n)
    length = np.ones(n)
    side_i = np.full(n, -1)
    loop_axis[comp], loop_angle[comp] = axis, angle
    length[comp] = depth[i] + depth[j] + 1
    side_i[comp] = branch[i]
    member = np.isin(labels, comp)
    v = np.nonzero(member)[0]
    lab = labels[v]
    on_i_side = branch[v] == side_i[lab]
    pos = np.where(on_i_side, depth[v], length[lab] - depth[v])
    # Positions run 0 at the root up the i-branch, across the seam, and back to L at the root.
    turn = _rodrigues(loop_axis[lab], -loop_angle[lab] * pos / length[lab])
    turn = np.where(on_i_side[:, None, None], turn, _rodrigues(
        loop_axis[lab], loop_angle[lab] * (length[lab] - pos) / length[lab]))
    out = frames.copy()
    out[v] = np.einsum("nrs,nsk->nrk", turn, frames[v])
    return out


def _edge_maps(frames: np.ndarray, edges: np.ndarray, k: int):
    """For each edge (i < j): circle sample s at i meets sample (shift + sign * s) mod k at j."""
    fa, fb = frames[edges[:, 0]], frames[edges[:, 1]]
    a = np.einsum("eik,ejk->eij", fa, fb)  # (cos, sin) at i -> coordinates at j
    det = a[:, 0, 0] * a[:, 1, 1] - a[:, 0, 1] * a[:, 1, 0]
    sign = np.where(det < 0, -1, 1)
    phi = np.arctan2(a[:, 0, 1], a[:, 0, 0])
    shift = np.rint(phi * k / (2 * np.pi)).astype(np.int64) % k
    return shift, sign


# Dompierre et al.: a prism (bottom v0 v1 v2, top w0 w1 w2) split so that every quad face is
# cut along the diagonal through its smallest global vertex id; the split of two prisms sharing
# a quad then agrees. Positions 0..5 = v0 v1 v2 w0 w1 w2.
_PRISM_ROTATIONS = np.array(
    [[0, 1, 2, 3, 4, 5], [1, 2, 0, 4, 5, 3], [2, 0, 1, 5, 3, 4],
     [3, 5, 4, 0, 2, 1], [4, 3, 5, 1, 0, 2], [5, 4, 3, 2, 1, 0]]
)
_SPLIT_A = np.array([[0, 1, 2, 5], [0, 1, 5, 4], [0, 4, 5, 3]])  # opposite quad cut v1-w2
_SPLIT_B = np.array([[0, 1, 2, 4], [0, 4, 2, 5], [0, 4, 5, 3]])  # opposite quad cut v2-w1


def orient_along_normals(vertices: np.ndarray, tets: np.ndarray, normals: np.ndarray
                         ) -> np.ndarray:
    """Tetrahedra wound the core's way: cross4(p1-p0, p2-p0, p3-p0) along their vertices' mean
    exact normal (outward from the thickened object), so slices come out oriented too."""
    p = vertices[tets]
    x = cross4(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0])
    flip = np.einsum("ij,ij->i", x, normals[tets].sum(axis=1)) < 0
    out = tets.copy()
    out[flip, 2], out[flip, 3] = tets[flip, 3], tets[flip, 2]
    return out


def split_prisms(prisms: np.ndarray) -> np.ndarray:
    """Tetrahedra (3P, 4) of prisms (P, 6) given as global ids (v0, v1, v2, w0, w1, w2)."""
    first = np.argmin(prisms, axis=1)
    # The rotation that brings the smallest id to position 0 (v0), keeping prism structure.
    rot = _PRISM_ROTATIONS[first]
    p = np.take_along_axis(prisms, rot, axis=1)
    cut_a = np.minimum(p[:, 1], p[:, 5]) < np.minimum(p[:, 2], p[:, 4])
    tets_a = p[:, _SPLIT_A]
    tets_b = p[:, _SPLIT_B]
    return np.where(cut_a[:, None, None], tets_a, tets_b).reshape(-1, 4)


def thicken_surface(
    mesh: Mesh4,
    radius: float,
    segments: int = 12,
    tangents: np.ndarray | None = None,
) -> Mesh4:
    """A triangle Mesh4 swept by a circle of `radius` in its normal plane (Eq. 7): tetrahedra.

    Vertex i, sample s (index i * segments + s) sits at x_i + r (cos t_s N1_i + sin t_s N2_i),
    t_s = 2 pi s / segments, with that unit vector as its exact normal. Triangles whose circle
    maps twist (see the module docstring) add 2 * segments vertices each after those, on the
    tube over their centroid. Scalars are carried over and 'theta' is added.
    """
    _check_input(mesh, 3, "thicken_surface", radius)
    if segments < 3:
        raise GeometryError(f"a thickening circle needs at least 3 segments, got {segments}")
    k = int(segments)
    frames = normal_frames(mesh.vertices, mesh.cells, tangents)
    theta = 2 * np.pi * np.arange(k) / k
    circle = np.stack([np.cos(theta), np.sin(theta)], 1)  # (k, 2)
    normals = np.einsum("sj,njk->nsk", circle, frames)  # (N, k, 4)
    verts = mesh.vertices[:, None, :] + radius * normals
    edges = _edges(mesh.cells)
    shift, sign = _edge_maps(frames, edges, k)
    tri = np.sort(mesh.cells, axis=1)
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2])]
    # Edge lookup for (a, b) and (a, c) with a the smallest id of the triangle.
    nv = len(mesh.vertices)
    keys = edges[:, 0] * nv + edges[:, 1]
    e_ab = np.searchsorted(keys, tri[:, 0] * nv + tri[:, 1])
    e_ac = np.searchsorted(keys, tri[:, 0] * nv + tri[:, 2])
    s = np.arange(k)
    s1 = (s + 1) % k

    def ring(vertex, e, samples):
        if e is None:
            return vertex[:, None] * k + samples[None, :]
        return vertex[:, None] * k + (shift[e][:, None] + sign[e][:, None] * samples) % k

    e_bc = np.searchsorted(keys, tri[:, 1] * nv + tri[:, 2])
    # The ring at c reached through b is the ring reached directly from a, turned by d steps:
    # d = 0 but where the rounded circle maps disagree around the triangle (a discrete twist)
    via_b = shift[e_bc] + sign[e_bc] * shift[e_ab]
    twist = (via_b - shift[e_ac]) % k
    twist = np.where(twist > k // 2, twist - k, twist) * sign[e_ac]
    flat = (twist == 0) | (sign[e_ab] * sign[e_bc] != sign[e_ac])
    good = tri[flat]
    prisms = np.stack(
        [ring(good[:, 0], None, s), ring(good[:, 1], e_ab[flat], s),
         ring(good[:, 2], e_ac[flat], s), ring(good[:, 0], None, s1),
         ring(good[:, 1], e_ab[flat], s1), ring(good[:, 2], e_ac[flat], s1)], -1
    ).reshape(-1, 6)
    verts, normals = verts.reshape(-1, 4), normals.reshape(-1, 4)
    tets = [split_prisms(prisms)]
    scalars = {name: np.repeat(values, k) for name, values in mesh.scalars.items()}
    scalars["theta"] = np.tile(theta, nv)
    if not flat.all():
        rows = np.flatnonzero(~flat)
        a_ring = ring(tri[rows, 0], None, s)
        b_ring = ring(tri[rows, 1], e_ab[rows], s)
        c_ring = ring(tri[rows, 2], e_ac[rows], s)
        slab_tets, apex_ring, centre_ring = _twisted_slabs(a_ring, b_ring, c_ring, twist[rows],
                                                           len(verts))
        # apices and centres sit on the tube over the triangle's centroid (Eq. 7 holds there
        # too), each normal the mean of its ring vertices' made orthogonal to the triangle
        corners = mesh.vertices[tri[rows]]
        base = np.repeat(corners.mean(axis=1), k, axis=0)
        proj, _ = _span_projector(np.repeat(corners[:, 1:] - corners[:, :1], k, axis=0))
        new_n = []
        for ring_ids in (apex_ring, centre_ring):
            n_mean = normals[ring_ids].mean(axis=1)
            new_n.append(normalize(n_mean - np.einsum("mab,mb->ma", proj, n_mean)))
        new_n = np.concatenate(new_n)
        tets.append(slab_tets)
        verts = np.concatenate([verts, np.tile(base, (2, 1)) + radius * new_n])
        normals = np.concatenate([normals, new_n])
        for name, values in mesh.scalars.items():
            mean = np.repeat(values[tri[rows]].mean(axis=1), k)
            scalars[name] = np.concatenate([scalars[name], mean, mean])
        angles = []
        for ring_ids in (apex_ring, centre_ring):
            t = scalars["theta"][ring_ids]
            angles.append(np.arctan2(np.sin(t).mean(axis=1), np.cos(t).mean(axis=1)))
        scalars["theta"] = np.concatenate([scalars["theta"], *angles]) % (2 * np.pi)
    # Wound by their shape first, then made coherent by their neighbours (combinatorially):
    # a sliver closing a twist, or a prism where the tube folds (radius above the local
    # curvature radius), may lean over; coherence is what slicing needs
    tets = orient_cells(verts, orient_along_normals(verts, np.concatenate(tets), normals))
    return Mesh4(verts, tets, scalars, normals, mesh.name)


def _split_quads(q: np.ndarray) -> np.ndarray:
    """Quads (M, 4) in cyclic order as two triangles each (M, 2, 3), cut along the diagonal
    through the smallest id: the rule of `split_prisms`, so they match the neighbours' prisms."""
    through_02 = np.minimum(q[:, 0], q[:, 2]) < np.minimum(q[:, 1], q[:, 3])
    t02 = np.stack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1)
    t13 = np.stack([q[:, [1, 2, 3]], q[:, [1, 3, 0]]], axis=1)
    return np.where(through_02[:, None, None], t02, t13)


def _twisted_slabs(a: np.ndarray, b: np.ndarray, c: np.ndarray, twist: np.ndarray,
                   first_apex: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fill the bundle over triangles whose circle maps do not close up (a twist of d steps).

    Rings a, b, c are (T, k) vertex ids, b and c as reached from a; in the neighbours' strips
    b_s pairs with c_(s+d). Slab s lies between the polygons Q_s = (a_s, b_s, c_(s+d), ...,
    c_s) and Q_(s+1); its sides are the strips a-b, a-c and b-c (each with its own edge's
    pairing, cut like the neighbours' prisms), and it is filled as a cone from one new apex
    vertex (ids first_apex + t k + s; Q_s is a fan from a centre vertex, ids after the
    apices), so the tube closes without a crack. Returns the tetrahedra and, per apex (T k, 8)
    and per centre (T k, 4), the ring vertices around it (for its normal).
    """
    n_tri, k = a.shape
    apex_id = first_apex + np.arange(n_tri * k).reshape(n_tri, k)
    centre_id = apex_id + n_tri * k
    members = np.empty((n_tri, k, 8), dtype=np.int64)
    q_members = np.empty((n_tri, k, 4), dtype=np.int64)
    s = np.arange(k)
    tets = []
    for d in np.unique(twist):
        rows = np.flatnonzero(twist == d)
        ar, br, cr = a[rows], b[rows], c[rows]

        def at(ring_ids: np.ndarray, offset: int) -> np.ndarray:
            return ring_ids[:, (s + offset) % k]  # (R, k): sample s + offset for every s

        faces = []
        for lo, hi, shift in ((ar, br, 0), (ar, cr, 0), (br, cr, int(d))):
            quad = np.stack([at(lo, 0), at(hi, shift), at(hi, shift + 1), at(lo, 1)], -1)
            faces.append(_split_quads(quad.reshape(-1, 4)).reshape(len(rows), k, 2, 3))
        # Q_s as a fan from its own centre vertex m_s (a fan from a corner would put a
        # triangle of two c's and a into the a-c wall, where a twisted neighbour could put
        # the same one: a face of four tetrahedra)
        sign = 1 if d > 0 else -1
        for offset in (0, 1):
            loop = [at(ar, offset), at(br, offset)]
            loop += [at(cr, offset + int(d) - j * sign) for j in range(abs(int(d)) + 1)]
            centre = at(centre_id[rows], offset)
            faces.append(np.stack([np.stack([centre, loop[j], loop[(j + 1) % len(loop)]], -1)
                                   for j in range(len(loop))], axis=2))
        boundary = np.concatenate(faces, axis=2)  # (R, k, F, 3)
        apex = np.broadcast_to(apex_id[rows][:, :, None, None], boundary.shape[:3] + (1,))
        cone = np.concatenate([apex, boundary], axis=3).reshape(-1, 4)
        # Where two side strips are cut so that they share a triangle, the pair cancels as a
        # boundary mod 2 (it would be a doubled face inside the slab)
        key = np.sort(cone, axis=1)
        _, inverse, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        tets.append(cone[count[inverse.reshape(-1)] == 1])
        members[rows] = np.stack([at(ar, 0), at(ar, 1), at(br, 0), at(br, 1), at(cr, 0),
                                  at(cr, 1), at(cr, int(d)), at(cr, int(d) + 1)], -1)
        q_members[rows] = np.stack([at(ar, 0), at(br, 0), at(cr, 0), at(cr, int(d))], -1)
    return (np.concatenate(tets), members.reshape(n_tri * k, 8),
            q_members.reshape(n_tri * k, 4))


def _sphere2(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit 2-sphere: an octahedron with each face split 4^subdivisions times, projected."""
    verts = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    faces = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                      [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    for _ in range(subdivisions):
        e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mids = len(verts) + inv.reshape(3, -1).T  # midpoint ids of edges 01, 12, 20
        verts = np.concatenate([verts, 0.5 * (verts[uniq[:, 0]] + verts[uniq[:, 1]])])
        a, b, c = faces.T
        ab, bc, ca = mids.T
        faces = np.concatenate([np.stack(f, 1) for f in
                                ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    return normalize(verts), faces


def thicken_curve(mesh: Mesh4, radius: float, subdivisions: int = 1) -> Mesh4:
    """A segment Mesh4 swept by a 2-sphere of `radius` in its normal 3-space: tetrahedra.

    The sphere is an octahedron subdivided `subdivisions` times; frames are carried along the
    curve, so a closed curve may show one crack at the tree's seam.
    """
    _check_input(mesh, 2, "thicken_curve", radius)
    sv, sf = _sphere2(int(subdivisions))
    ns = len(sv)
    frames = normal_frames(mesh.vertices, mesh.cells)  # (N, 3, 4)
    normals = np.einsum("sj,njk->nsk", sv, frames)
    verts = mesh.vertices[:, None, :] + radius * normals
    seg = mesh.cells[mesh.cells[:, 0] != mesh.cells[:, 1]]
    a, b = seg[:, 0], seg[:, 1]
    prisms = np.concatenate(
        [a[:, None, None] * ns + sf[None], b[:, None, None] * ns + sf[None]], axis=2
    ).reshape(-1, 6)
    scalars = {name: np.repeat(values, ns) for name, values in mesh.scalars.items()}
    verts, normals = verts.reshape(-1, 4), normals.reshape(-1, 4)
    tets = orient_along_normals(verts, split_prisms(prisms), normals)
    return Mesh4(verts, tets, scalars, normals, mesh.name)


def thicken_points(mesh: Mesh4, radius: float, resolution: int = 1) -> Mesh4:
    """Each vertex of a Mesh4 becomes a small 3-sphere of `radius` (tetrahedra, exact normals)."""
    if not isinstance(mesh, Mesh4):
        raise GeometryError(f"thicken_points needs a Mesh4, got {type(mesh).__name__}")
    from server.fourd.shapes.hypersphere import sphere3_mesh  # shapes build on thicken

    _check_radius(radius)
    sv, st = sphere3_mesh(resolution)
    n, ns = len(mesh.vertices), len(sv)
    verts = mesh.vertices[:, None, :] + radius * sv[None]
    st = orient_along_normals(sv, st, sv)
    cells = (np.arange(n)[:, None, None] * ns + st[None]).reshape(-1, 4)
    scalars = {name: np.repeat(values, ns) for name, values in mesh.scalars.items()}
    return Mesh4(verts.reshape(-1, 4), cells, scalars, np.tile(sv, (n, 1)), mesh.name)


def default_radius(mesh: Mesh4, fraction: float = 0.04) -> float:
    """A thickening radius that suits the object: `fraction` of its bounding radius."""
    v = mesh.vertices
    if len(v) == 0:
        return fraction
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    size = float(np.linalg.norm(v - centre, axis=1).max())
    return fraction * size if size > 0 else fraction


def thicken(mesh: Mesh4, radius: float | None = None, **options) -> Mesh4:
    """Any Mesh4 made a lightable 3-manifold: points, curves or surfaces thickened (radius
    None: `default_radius`); tetrahedra pass through unchanged. Options go to thicken_points
    (resolution), thicken_curve (subdivisions) or thicken_surface (segments, tangents)."""
    kind = mesh.kind
    if kind == "tetrahedra":
        return mesh
    r = default_radius(mesh) if radius is None else radius
    if kind == "triangles":
        return thicken_surface(mesh, r, **options)
    if kind == "segments":
        return thicken_curve(mesh, r, **options)
    return thicken_points(mesh, r, **options)


def _check_radius(radius: float) -> None:
    if not (np.isfinite(radius) and radius > 0):
        raise GeometryError(f"thickening radius must be a finite number > 0, got {radius!r}")


def _check_input(mesh: Mesh4, cell_size: int, who: str, radius: float) -> None:
    if not isinstance(mesh, Mesh4):
        raise GeometryError(f"{who} needs a Mesh4, got {type(mesh).__name__}")
    if mesh.cell_size != cell_size:
        raise GeometryError(f"{who} needs {('', '', 'segments', 'triangles')[cell_size]}, "
                            f"got {mesh.kind} in {mesh.name!r}")
    _check_radius(radius)
