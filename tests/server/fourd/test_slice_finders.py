"""Each candidate finder (a slider's table, the drifted table, the band, the blocks, every cell)
answers with one `Candidates`: rows holding every cell the brute-force sign test finds cut
(each once), every vertex's n . p, and whether a vertex may lie on the hyperplane."""

import numpy as np
import pytest

from server.fourd.shapes import build
from server.fourd.slicing import TOL, Candidates, SliceIndex


def brute_force_cut(index: SliceIndex, normal: np.ndarray, depth: float) -> np.ndarray:
    """Rows of the cells with corners on both sides of the hyperplane, or on it."""
    s = index.verts[index.cells] @ normal - depth
    return np.flatnonzero((s.min(axis=1) <= 0) & (s.max(axis=1) >= 0))


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def check(index: SliceIndex, found: Candidates, normal: np.ndarray, depth: float) -> None:
    assert isinstance(found, Candidates)
    assert np.allclose(found.dots, index.verts @ normal, rtol=0, atol=1e-15)
    cut = brute_force_cut(index, normal, depth)
    if found.rows is not None:
        assert len(np.unique(found.rows)) == len(found.rows)
        assert np.isin(cut, found.rows).all()
    on_plane = np.abs(index.verts @ normal - depth).min() <= TOL.snap(depth, index.scale)
    if on_plane:
        assert found.near


@pytest.fixture(scope="module")
def mesh():
    return build("3-sphere", 8).primary


def test_every_finder_answers_with_the_cut_cells(mesh):
    rng = np.random.default_rng(2)
    seen = set()
    for _ in range(6):
        index = SliceIndex(mesh)
        normal = unit(rng.normal(size=4))
        for depth in (0.95, 0.8, 0.1):  # a cap (the band), a thick band (blocks), a middle
            found = index.candidates(normal, depth)
            seen.add(index.last_finder)
            check(index, found, normal, depth)
            normal = unit(normal + rng.normal(scale=0.3, size=4))  # a new normal each time
        index.candidates(normal, 0.9)
        for depth in (0.9, -0.85, 0.5):  # the same normal again: its table
            found = index.candidates(normal, depth)
            seen.add(index.last_finder)
            check(index, found, normal, depth)
        tilted = unit(normal + rng.normal(scale=1e-6, size=4))  # nearby: the drifted table
        found = index.candidates(tilted, 0.9)
        seen.add(index.last_finder)
        check(index, found, tilted, 0.9)
    assert seen == {"table", "drifted table", "band", "blocks", "every cell"}


def test_finders_say_when_a_vertex_lies_on_the_hyperplane(mesh):
    rng = np.random.default_rng(6)
    index = SliceIndex(mesh)
    plain = SliceIndex(mesh, find_candidates=False)
    normal = unit(rng.normal(size=4))
    index.candidates(normal, 0.5)
    caps = np.flatnonzero(np.abs(index.verts @ normal) > 0.9)
    for _ in range(8):
        vertex = index.verts[rng.choice(caps)]
        depth = float(np.einsum("j,j->", vertex, normal))
        for ix in (index, plain):  # the table (from the second call on), every cell
            found = ix.candidates(normal, depth)
            assert found.near
            check(ix, found, normal, depth)
        other = unit(rng.normal(size=4))  # the band
        found = SliceIndex(mesh).candidates(other, float(np.einsum("j,j->", vertex, other)))
        assert found.near
