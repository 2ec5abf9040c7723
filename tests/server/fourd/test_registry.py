"""The object registry: names, parameters, and choosing a resolution from an error bound."""

import numpy as np
import pytest

from server.fourd import GeometryError
from server.fourd.shapes import build, build_for_error, error_at, names


def test_names_are_those_of_the_issue():
    expected = {"tesseract", "3-sphere", "superquadric", "gaussian", "complex", "timeseries",
                "steiner", "flat-torus", "knotted-sphere"}
    assert expected <= set(names())


def test_build_for_error_picks_the_coarsest_mesh_under_the_bound():
    shape = build_for_error("3-sphere", 0.02, radius=1.0)
    assert shape.error <= 0.02
    assert error_at("3-sphere", shape.resolution - 1) > 0.02
    # the stated bound is honest: every vertex on the sphere, every cell within the bound
    v = shape.primary.vertices
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    centroids = v[shape.primary.cells].mean(axis=1)
    assert np.all(1 - np.linalg.norm(centroids, axis=1) <= shape.error + 1e-15)


def test_superquadric_error_shrinks_and_g2_is_the_3sphere():
    assert error_at("superquadric", 8, g=4) < error_at("superquadric", 4, g=4)
    sq = build("superquadric", 4, g=2.0, r=1.0).primary
    assert np.allclose(np.linalg.norm(sq.vertices, axis=1), 1.0)
    big = build("superquadric", 4, g=40.0, r=1.0).primary
    assert np.abs(big.vertices).max(axis=1).min() > 0.9  # close to the tesseract's boundary


def test_bad_names_and_parameters():
    with pytest.raises(GeometryError, match="unknown object"):
        build("hypercube")
    with pytest.raises(GeometryError, match="no parameter"):
        build("3-sphere", radus=2)
    with pytest.raises(GeometryError, match="must be"):
        build("3-sphere", radius="big")
    with pytest.raises(GeometryError):
        build("3-sphere", 0)
    with pytest.raises(GeometryError):
        build_for_error("3-sphere", -1)
