"""The vectorised, welded slicer against a plain per-cell reference (in this file) on random
hyperplanes in generic position: the same oriented triangles at the same points, the same
interpolated scalars and normals, whichever path (every cell, the vertex band, a slider's
interval table) and frame handedness the slice takes."""

import numpy as np
import pytest

from server.fourd import View4
from server.fourd.shapes import build
from server.fourd.slicing import SliceIndex, slice_hyperplane, slice_mesh
from server.fourd.transforms import cross4, frame_from_normal
from tests.server.fourd.checks import assert_clean_closed_surface


def reference_slice(mesh, frame, depth):
    """Per cell, the textbook cut: points where the hyperplane crosses the cell's edges; one
    triangle with a lone vertex on one side, else the quad of the two-two split divided along
    the diagonal from edge (first inside, first outside) to edge (second inside, second
    outside) in the cell's own corner order; each triangle wound so that its 3D normal points
    along the cell's 4D normal projected on the hyperplane. Returns oriented triangles as
    (T, 3, 3) points, and per corner the interpolated scalars and normals."""
    n = frame[3]
    f3 = frame[:3]
    tris, scal, nrm = [], [], []
    names = list(mesh.scalars)
    for cell in mesh.cells:
        p = mesh.vertices[cell]
        s = p @ n - depth
        assert np.all(s != 0), "reference is for generic position only"
        inside = [i for i in range(4) if s[i] > 0]
        outside = [i for i in range(4) if s[i] <= 0]
        if len(inside) in (0, 4):
            continue

        def cut(a, b, cell=cell, p=p, s=s):
            t = s[a] / (s[a] - s[b])
            point = (p[a] + t * (p[b] - p[a])) @ f3.T
            values = [mesh.scalars[k][cell[a]] + t * (mesh.scalars[k][cell[b]]
                                                     - mesh.scalars[k][cell[a]]) for k in names]
            normal = None
            if mesh.normals is not None:
                na, nb = mesh.normals[cell[a]] @ f3.T, mesh.normals[cell[b]] @ f3.T
                normal = na + t * (nb - na)
                normal = normal / np.linalg.norm(normal)
            return point, values, normal

        if len(inside) in (1, 3):
            lone = inside[0] if len(inside) == 1 else outside[0]
            polys = [[(lone, o) for o in range(4) if o != lone]]
        else:
            (i, j), (k, m) = inside, outside
            polys = [[(i, k), (i, m), (j, m)], [(i, k), (j, m), (j, k)]]
        m4 = cross4(p[1] - p[0], p[2] - p[0], p[3] - p[0])
        m3 = f3 @ m4
        for poly in polys:
            pts = [cut(a, b) for a, b in poly]
            xyz = np.array([q[0] for q in pts])
            if np.cross(xyz[1] - xyz[0], xyz[2] - xyz[0]) @ m3 < 0:
                pts = [pts[0], pts[2], pts[1]]
            tris.append([q[0] for q in pts])
            scal.append([q[1] for q in pts])
            nrm.append([q[2] for q in pts])
    return np.array(tris), np.array(scal), nrm


def canonical(tris: np.ndarray) -> list:
    """Oriented triangles as rounded point triples, rotated to start at the smallest point."""
    out = []
    for t in np.round(tris, 9):
        keys = [tuple(q) for q in t]
        r = keys.index(min(keys))
        out.append(tuple(keys[r:] + keys[:r]))
    return sorted(out)


def check_against_reference(mesh, section, frame, depth):
    tris, scal, nrm = reference_slice(mesh, frame, depth)
    got = section.vertices[section.cells]
    assert len(got) == len(tris) > 0
    assert canonical(got) == canonical(tris)
    # welded: one output vertex per distinct cut point, every one used
    assert len(section.vertices) == len(np.unique(np.round(tris.reshape(-1, 3), 9), axis=0))
    assert len(np.unique(section.cells)) == len(section.vertices)
    # scalars and normals travel with their points
    ref_by_point = {}
    for t, sv, nv in zip(tris, scal, nrm, strict=True):
        for q, values, normal in zip(t, sv, nv, strict=True):
            ref_by_point[tuple(np.round(q, 9))] = (values, normal)
    for v, point in enumerate(section.vertices):
        values, normal = ref_by_point[tuple(np.round(point, 9))]
        for name, expected in zip(mesh.scalars, values, strict=True):
            assert section.scalars[name][v] == pytest.approx(expected, abs=1e-12)
        if normal is not None:
            assert np.allclose(section.normals[v], normal, atol=1e-9)


def random_unit(rng, size=4):
    v = rng.normal(size=size)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("seed", range(4))
def test_random_slices_of_the_3sphere_match_the_reference(seed):
    rng = np.random.default_rng(seed)
    mesh = build("3-sphere", 5).primary
    normal = random_unit(rng)
    for depth in (rng.uniform(-0.3, 0.3), rng.uniform(0.75, 0.95)):  # every cell / a cap
        frame = frame_from_normal(normal)
        section = slice_hyperplane(mesh, normal, depth)
        assert_clean_closed_surface(section)
        check_against_reference(mesh, section, frame, depth)


def test_left_handed_frames_keep_the_winding_outward():
    rng = np.random.default_rng(11)
    mesh = build("3-sphere", 4).primary
    frame = frame_from_normal(random_unit(rng))
    frame[[0, 1]] = frame[[1, 0]]  # det -1
    section = slice_mesh(mesh, View4(frame=frame, mode="slice", slice_depth=0.2))
    assert_clean_closed_surface(section)
    check_against_reference(mesh, section, frame, 0.2)


@pytest.mark.parametrize("plain", [False, True])
def test_every_candidate_path_matches_the_reference(plain):
    """The band's candidates (a cap, a middle) and every cell (the plain pass) alike."""
    rng = np.random.default_rng(plain)
    mesh = build("gaussian", 8, extent=1.5).primary
    index = SliceIndex(mesh, find_candidates=False) if plain else SliceIndex(mesh)
    for cap, normal, depth in ((True, np.array([0, 0, 0, 1.0]), 0.9 + 0.05 * rng.random()),
                               (False, random_unit(rng), rng.uniform(-0.2, 0.4))):
        frame = frame_from_normal(normal)
        section = slice_hyperplane(mesh, normal, depth, index=index)
        check_against_reference(mesh, section, frame, depth)
        if plain or cap:  # a middle may cut a large share: then every cell is examined
            assert (index.last_candidates is None) == plain


@pytest.mark.parametrize("seed", [7, 8])
@pytest.mark.parametrize("left_handed", [False, True])
def test_band_path_matches_the_reference(seed, left_handed):
    """A thin cap cut along a new normal takes the band's few candidate cells; both
    windings."""
    rng = np.random.default_rng(seed + left_handed)
    mesh = build("3-sphere", 5).primary
    index = SliceIndex(mesh)
    normal = random_unit(rng)
    depth = 0.92
    frame = frame_from_normal(normal)
    if left_handed:
        frame[[0, 1]] = frame[[1, 0]]
    section = slice_mesh(mesh, View4(frame=frame, mode="slice", slice_depth=depth), index=index)
    assert 0 < index.last_candidates < 0.25 * len(mesh.cells)
    assert_clean_closed_surface(section)
    check_against_reference(mesh, section, frame, depth)


def test_depth_slider_interval_path_matches_the_reference():
    """The same normal twice in a row builds the interval table; later depths along it (cap,
    middle, the other cap) take it and still give the reference's triangles."""
    rng = np.random.default_rng(3)
    mesh = build("3-sphere", 5).primary
    index = SliceIndex(mesh)
    normal = random_unit(rng)
    frame = frame_from_normal(normal)
    assert index.interval_rows(normal, 0.5) is None  # first sighting: nothing built
    for depth in (0.9, -0.2, 0.05, -0.93):
        assert index.interval_rows(normal, depth) is not None
        section = slice_hyperplane(mesh, normal, depth, index=index)
        assert_clean_closed_surface(section)
        check_against_reference(mesh, section, frame, depth)


def turned(normal, axis, angle):
    """`normal` rotated by `angle` toward the unit vector `axis` (orthogonalised first)."""
    u = axis - (axis @ normal) * normal
    u /= np.linalg.norm(u)
    return np.cos(angle) * normal + np.sin(angle) * u


def test_turning_normal_band_path_matches_the_reference():
    """A head turning slowly (0.05 degrees per slice, then faster, 0.5 to 2.5 degrees) after a
    slider, then a far jump, and -n: the slider's table (widened while that stays tight, then
    the band) is kept, not rebuilt for normals that do not repeat, and serves again when the
    slider's normal comes back; every step gives the reference's triangles."""
    rng = np.random.default_rng(21)
    mesh = build("3-sphere", 5).primary
    index = SliceIndex(mesh)
    normal, axis = random_unit(rng), random_unit(rng)
    slice_hyperplane(mesh, normal, 0.5, index=index)
    slice_hyperplane(mesh, normal, 0.5, index=index)  # a slider: its interval table
    table = index._intervals
    step = np.radians(0.05)
    normals = [turned(normal, axis, i * step) for i in range(1, 25)]
    normals += [turned(normals[-1], axis, 10 * i * step) for i in range(1, 6)]
    jump = random_unit(rng)
    normals += [jump, turned(jump, axis, step), -turned(jump, axis, 2 * step)]
    for i, n in enumerate(normals):
        depth = (0.88, -0.9, 0.6, 0.07)[i % 4]
        section = slice_hyperplane(mesh, n, depth, index=index)
        assert index._intervals is table  # the slider's table is kept, not rebuilt
        if abs(depth) > 0.8:  # caps: the band's few cells
            assert index.last_candidates < 0.25 * len(mesh.cells)
        assert_clean_closed_surface(section)
        check_against_reference(mesh, section, frame_from_normal(n), depth)
    # back to the slider's normal: its table serves again (the band is not asked)
    index.band_rows = None
    section = slice_hyperplane(mesh, normal, 0.88, index=index)
    assert index._intervals is table
    check_against_reference(mesh, section, frame_from_normal(normal), 0.88)


def test_still_head_jitter_takes_the_widened_table_and_stays_exact():
    """A slider's normal, then a still head's frame jittering by ~1e-5 (every slice a new
    normal, never repeated) and -n: the slider's table, widened by the tilt, serves them, and
    every slice gives the reference's triangles."""
    rng = np.random.default_rng(23)
    mesh = build("3-sphere", 5).primary
    index = SliceIndex(mesh)
    normal = random_unit(rng)
    slice_hyperplane(mesh, normal, 0.5, index=index)
    slice_hyperplane(mesh, normal, 0.5, index=index)  # the slider's table
    drifted = 0
    for i in range(24):
        n = normal + rng.normal(scale=1e-5, size=4)
        n = n / np.linalg.norm(n) * (1 if i < 18 else -1)
        depth = (0.9, -0.88, 0.3)[i % 3]
        section = slice_hyperplane(mesh, n, depth, index=index)
        drifted += index.last_finder == "drifted table"
        assert_clean_closed_surface(section)
        check_against_reference(mesh, section, frame_from_normal(n), depth)
    assert drifted >= 20


def test_widened_candidates_hold_every_cut_cell():
    """Along a slow turn (and after -n), the widened table's candidate rows include every cell
    whose corners straddle the hyperplane, at caps and in the middle, and it says so when a
    vertex may lie on the hyperplane."""
    rng = np.random.default_rng(5)
    mesh = build("3-sphere", 6).primary
    index = SliceIndex(mesh)
    normal, axis = random_unit(rng), random_unit(rng)
    seen = mirrored = 0
    index.interval_rows(normal, 0.2)
    index.interval_rows(normal, 0.2)  # the table for the walk's start
    for i in range(40):
        for j, depth in enumerate((0.93, -0.5, 0.01)):  # a new normal each call: no rebuild
            n = turned(normal, axis, np.radians(0.01 * (3 * i + j))) * (1 if i < 30 else -1)
            found = index.interval_rows(n, depth)
            s = index.verts[index.cells] @ n - depth
            cut = np.flatnonzero((s.min(axis=1) <= 0) & (s.max(axis=1) >= 0))
            if found is None or found[0] is None:
                continue
            seen += 1
            mirrored += i >= 30
            assert np.isin(cut, found[0]).all()
            assert np.allclose(found[1], index.verts @ n, rtol=0, atol=1e-15)
        vertex = index.verts[rng.integers(len(index.verts))]
        found = index.interval_rows(n, float(vertex @ n))  # through a vertex: near is said
        assert found is None or found[2]
    assert seen > 60
    assert mirrored >= 10  # -n read the table of n, mirrored


def test_widened_table_reads_the_vertices_in_its_window_exactly():
    """A still head's tilt (1e-7) widens the table's window past a vertex 5e-8 off the
    hyperplane: that vertex is read exactly, so no vertex is said to be near and the slice keeps
    the fast path, while a vertex on the hyperplane is still said (the exact path); both give
    the reference's triangles."""
    rng = np.random.default_rng(29)
    mesh = build("3-sphere", 5).primary
    index = SliceIndex(mesh)
    normal = random_unit(rng)
    index.interval_rows(normal, 0.5)
    index.interval_rows(normal, 0.5)  # the slider's table
    said = []
    for _ in range(12):
        n = normal + rng.normal(scale=1e-7, size=4)
        n /= np.linalg.norm(n)
        caps = np.flatnonzero(np.abs(index.verts @ normal) > 0.85)  # a few cells cut
        vertex = index.verts[rng.choice(caps)]
        on = float(np.einsum("j,j->", vertex, n))
        for depth in (on + 5e-8 * np.sign(on), on):
            found = index.interval_rows(n, depth)
            assert index.last_finder == "drifted table"
            said.append(found[2])
            section = slice_hyperplane(mesh, n, depth, index=index)
            assert_clean_closed_surface(section)
            if depth != on:
                check_against_reference(mesh, section, frame_from_normal(n), depth)
            else:  # through a vertex: the plain pass over every cell is the reference
                plain = slice_hyperplane(mesh, n, depth,
                                         index=SliceIndex(mesh, find_candidates=False))
                assert canonical(section.vertices[section.cells]) == canonical(
                    plain.vertices[plain.cells])
    assert said == [False, True] * 12


def test_band_and_blocks_hold_every_cut_cell():
    """For random normals (and -n) at caps, middles and just past the rim, the candidates
    include every cell whose corners straddle or touch the hyperplane: the band's rows (each
    once) where it is thin, the blocks' cells where it is thick."""
    rng = np.random.default_rng(5)
    mesh = build("3-sphere", 6).primary
    index = SliceIndex(mesh)
    thin = thick = 0
    for i in range(40):
        n = random_unit(rng) * (1 if i < 30 else -1)
        for depth in (0.93, -0.5, 0.01, 0.999, 1.0001):
            rows, dots, _ = index.band_rows(n, depth)
            assert np.allclose(dots, index.verts @ n, rtol=0, atol=1e-15)
            s = dots[index.cells] - depth
            cut = np.flatnonzero((s.min(axis=1) <= 0) & (s.max(axis=1) >= 0))
            if rows is None:
                thick += 1
                blocks = index.candidate_blocks(n, depth)
                if blocks is not None:
                    rows = (blocks[:, None] * index.block + np.arange(index.block)).ravel()
                    assert np.isin(cut, rows).all()
                continue
            thin += 1
            assert len(np.unique(rows)) == len(rows)
            assert np.isin(cut, rows).all()
    assert thin > 100 and thick > 60


def test_turning_normal_with_vertices_on_the_hyperplane():
    """Depths through vertices exactly (s == 0 for a corner) along a turning walk: the band's
    candidates go to the exact general path, which matches the plain pass over every cell
    triangle for triangle."""
    rng = np.random.default_rng(9)
    mesh = build("3-sphere", 5).primary
    index = SliceIndex(mesh)
    normal, axis = random_unit(rng), random_unit(rng)
    for i in range(12):
        n = turned(normal, axis, np.radians(0.5 * i))
        vertex = mesh.vertices[rng.integers(len(mesh.vertices))]
        depth = float(vertex @ n)  # exactly on the plane (the same product the slicer uses)
        section = slice_hyperplane(mesh, n, depth, index=index)
        plain = slice_hyperplane(mesh, n, depth, index=SliceIndex(mesh, find_candidates=False))
        assert_clean_closed_surface(section)
        assert canonical(section.vertices[section.cells]) == canonical(
            plain.vertices[plain.cells])
        assert len(section.vertices) == len(plain.vertices)
