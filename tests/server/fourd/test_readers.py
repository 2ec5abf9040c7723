"""Readers: Geomview 4OFF / nOFF, Stella 4OFF with cells, OBJ; errors name the line."""

import itertools

import numpy as np
import pytest

from server.fourd.readers import MeshFileError, parse_obj, parse_off, read_off
from server.fourd.shapes import build
from server.fourd.slicing import slice_hyperplane
from tests.server.fourd.checks import assert_clean_closed_surface, enclosed_volume

SIMPLEX = np.vstack([np.zeros(4), np.eye(4)])
TRIANGLES = list(itertools.combinations(range(5), 3))


def stella_simplex() -> str:
    lines = ["4OFF", "# the 4-simplex, Stella4D style", "5 10 10 5"]
    lines += [" ".join(map(str, v)) for v in SIMPLEX]
    lines += [f"3 {a} {b} {c}" for a, b, c in TRIANGLES]
    for omit in range(5):  # each cell: the 4 faces without vertex `omit`
        faces = [i for i, t in enumerate(TRIANGLES) if omit not in t]
        lines.append("4 " + " ".join(map(str, faces)))
    return "\n".join(lines) + "\n"


def test_stella_4off_with_cells_is_a_closed_solid():
    shape = parse_off(stella_simplex(), "simplex.off")
    assert set(shape.meshes) == {"solid", "faces", "edges"}
    assert len(shape.meshes["edges"].cells) == 10
    m = slice_hyperplane(shape.meshes["solid"], [0, 0, 0, 1], 0.25)
    assert_clean_closed_surface(m)
    assert enclosed_volume(m) == pytest.approx(0.75**3 / 6)


def test_geomview_4off_and_noff(tmp_path):
    body = "\n".join(" ".join(map(str, v)) for v in SIMPLEX) + "\n"
    body += "\n".join(f"3 {a} {b} {c}  0.5 0.5 0.5" for a, b, c in TRIANGLES) + "\n"
    geomview = parse_off("4OFF\n5 10 0\n" + body)
    assert set(geomview.meshes) == {"faces", "edges"}
    assert np.allclose(geomview.meshes["faces"].vertices, SIMPLEX)
    noff = tmp_path / "s.off"
    noff.write_text("nOFF 4\n5 10 0\n" + body)
    assert np.allclose(read_off(noff).meshes["faces"].vertices, SIMPLEX)
    homogeneous = "4nOFF\n4\n5 10 0\n" + "\n".join(
        " ".join(map(str, list(2 * v) + [2.0])) for v in SIMPLEX) + "\n" + body.split("\n", 5)[5]
    assert np.allclose(parse_off(homogeneous).meshes["faces"].vertices, SIMPLEX)
    coloured = "C4OFF\n1 0 0\n1 2 3 4 0.1 0.2 0.3 1\n"
    assert np.allclose(parse_off(coloured).meshes["points"].vertices, [[1, 2, 3, 4]])


def test_file_objects_through_the_registry(tmp_path):
    path = tmp_path / "simplex.off"
    path.write_text(stella_simplex())
    shape = build(f"file:{path}")
    assert shape.meshes["solid"].kind == "tetrahedra"


@pytest.mark.parametrize("text, message", [
    ("", "empty"),
    ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", "only 4D"),
    ("FOO\n", r"<text>:1: expected an OFF header"),
    ("4OFF\n# c\n2 1\n", r"<text>:3: the counts line"),
    ("4OFF\n2 0 0\n0 0 0 0\n1 x 0 0\n", r"<text>:4: vertex 1"),
    ("4OFF\n2 0 0\n0 0 0 0\n", "ends after 1 of 2 vertices"),
    ("4OFF\n2 1 0\n0 0 0 0\n1 0 0 0\n3 0 1 7\n", r"<text>:5: face 0 uses vertex 7"),
    ("4OFF\n2 1 0 1\n0 0 0 0\n1 0 0 0\n2 0 1\n4 0 0 0 3\n", r"<text>:6: cell 0 uses face 3"),
    ("4OFF\n1 0 0\n1 2 nan 4\n", "non-finite"),
])
def test_off_errors_name_the_line(text, message):
    with pytest.raises(MeshFileError, match=message):
        parse_off(text)


def test_unreadable_files(tmp_path):
    with pytest.raises(MeshFileError, match="cannot read"):
        read_off(tmp_path / "missing.off")
    binary = tmp_path / "b.off"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(MeshFileError, match="not a text file"):
        read_off(binary)


def test_obj_reader():
    m = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\nf -4 -3 -2\n")
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 2]]
    with pytest.raises(MeshFileError, match=r"x.obj:3: face index 9"):
        parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 9\n", "x.obj")
    with pytest.raises(MeshFileError, match=r":1: vertex"):
        parse_obj("v 0 zero 0\n")
