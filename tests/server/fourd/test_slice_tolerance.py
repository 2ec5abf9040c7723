"""The slicing tolerance: one frozen object, the snap threshold scaling with the magnitudes of
n . p and e, and what it means for a slice: a vertex within it is on the hyperplane."""

import dataclasses

import numpy as np
import pytest

from server.fourd.shapes import build
from server.fourd.slicing import TOL, Tolerance, _signed_distance, slice_hyperplane
from tests.server.fourd.checks import assert_clean_closed_surface, enclosed_volume


def test_one_frozen_tolerance_whose_multiples_derive_from_the_snap():
    assert isinstance(TOL, Tolerance)
    with pytest.raises(dataclasses.FrozenInstanceError):
        TOL.ulps = 1.0
    eps = np.finfo(np.float64).eps
    assert TOL.snap(0.0, 1.0) == pytest.approx(TOL.ulps * eps)
    assert TOL.snap(-3.0, 1.0) == pytest.approx(4 * TOL.snap(0.0, 1.0))
    assert TOL.near(2.0, 5.0) == pytest.approx(TOL.recheck * TOL.snap(2.0, 5.0))
    assert TOL.recheck > 1  # the recheck band holds the snapped ones


def test_distances_within_the_snap_are_zero_and_beyond_it_are_kept():
    n = np.array([0.0, 0.0, 0.0, 1.0])
    snap = TOL.snap(0.5, 1.0)
    offsets = np.array([0.0, 0.5, -1.0, 1.5, -3.0, 2 * TOL.recheck]) * snap
    points = np.zeros((len(offsets), 4))
    points[:, 3] = 0.5 + offsets
    s = _signed_distance(points, n, 0.5, snap)
    assert np.all(s[:3] == 0)
    assert np.all(s[3:] != 0) and np.allclose(s[3:], offsets[3:], rtol=1e-6, atol=0)


@pytest.mark.parametrize("depth", [1.0, -1.0])
def test_a_hyperplane_within_the_snap_of_a_face_cuts_through_it(depth):
    """A cube face of the tesseract a fraction of the snap off the hyperplane counts as lying
    in it: the section is that face's closed cube, as for the hyperplane through it exactly."""
    mesh = build("tesseract").primary
    nudge = 0.25 * TOL.snap(depth, 1.0)
    for d in (depth, depth + nudge, depth - nudge):
        section = slice_hyperplane(mesh, [1, 0, 0, 0], d)
        assert_clean_closed_surface(section)
        assert enclosed_volume(section) == pytest.approx(8.0)
