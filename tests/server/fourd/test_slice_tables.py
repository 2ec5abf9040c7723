"""The slicing case tables: every sign pattern's pieces join cut edges only, use every cut
edge, come in the stated numbers, and mirror as reversed triangles; case codes read the bits."""

import itertools

import numpy as np
import pytest

from server.fourd.slice_tables import CASES, LOCAL_EDGES, case_codes


@pytest.mark.parametrize("k", [2, 3, 4])
def test_each_case_cuts_exactly_its_cut_edges(k):
    cases = CASES[k]
    width = k - 1
    for code in range(1 << k):
        pos = [(code >> i) & 1 for i in range(k)]
        cut_edges = {e for e, (a, b) in enumerate(LOCAL_EDGES[k]) if pos[a] != pos[b]}
        pieces = [cases.corners[0, code, p * width:(p + 1) * width]
                  for p in range(cases.present.shape[1]) if cases.present[code, p]]
        assert cases.count[code] == len(pieces)
        if not cut_edges:
            assert not pieces
            continue
        used = {int(e) for piece in pieces for e in piece}
        assert used == cut_edges
        expected = 1 if k < 4 or len(cut_edges) == 3 else 2
        assert len(pieces) == expected
        for piece in pieces:
            assert len(set(piece.tolist())) == width  # no repeated corner


def test_mirrored_triangles_are_the_same_triangles_reversed():
    cases = CASES[4]
    for code in range(16):
        for p in range(2):
            if cases.present[code, p]:
                a, b, c = cases.corners[0, code, 3 * p:3 * p + 3]
                assert cases.corners[1, code, 3 * p:3 * p + 3].tolist() == [a, c, b]
    for k in (2, 3):
        assert np.array_equal(CASES[k].corners[0], CASES[k].corners[1])


@pytest.mark.parametrize("k", [2, 3, 4])
def test_case_codes_read_corner_i_as_bit_i(k):
    sides = np.array(list(itertools.product([False, True], repeat=k)))
    expected = sides @ (1 << np.arange(k))
    assert np.array_equal(case_codes(np.ascontiguousarray(sides)), expected)
