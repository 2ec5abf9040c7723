"""Mesh4 / Mesh3 validation: bad meshes are refused with a message that says what is wrong."""

import numpy as np
import pytest

from server.fourd import GeometryError, Mesh3, Mesh4


def test_mesh4_kinds_and_dtypes():
    m = Mesh4(np.eye(4, dtype=np.float32), [[0, 1, 2, 3]])
    assert m.kind == "tetrahedra" and m.cell_size == 4
    assert m.vertices.dtype == np.float64 and m.cells.dtype == np.int64
    assert Mesh4(np.eye(4), [0, 1, 2]).kind == "points"


@pytest.mark.parametrize(
    "vertices, cells, message",
    [
        (np.zeros((3, 3)), [[0, 1, 2]], r"shape \(N, 4\)"),
        (np.zeros((3, 4)), [[0, 1, 3]], "out of range"),
        (np.zeros((3, 4)), [[0, -1, 2]], "out of range"),
        (np.array([[0, 0, 0, np.nan]] * 3), [[0, 1, 2]], "non-finite"),
        (np.zeros((3, 4)), np.zeros((1, 5), int), "cells must have shape"),
    ],
)
def test_mesh4_refuses_bad_input(vertices, cells, message):
    with pytest.raises(GeometryError, match=message):
        Mesh4(vertices, cells)


def test_scalars_and_normals_must_match_vertices():
    with pytest.raises(GeometryError, match="scalar 'w'"):
        Mesh4(np.zeros((3, 4)), [[0, 1, 2]], scalars={"w": np.zeros(2)})
    with pytest.raises(GeometryError, match="normals"):
        Mesh3(np.zeros((3, 3)), [[0, 1, 2]], normals=np.zeros((3, 4)))


def test_with_vertices_keeps_topology():
    m = Mesh3(np.zeros((3, 3)), [[0, 1, 2]], scalars={"w": np.arange(3.0)}, name="t")
    moved = m.with_vertices(np.ones((3, 3)))
    assert isinstance(moved, Mesh3) and moved.name == "t"
    assert np.array_equal(moved.cells, m.cells) and np.array_equal(moved.scalars["w"], [0, 1, 2])
