"""`hypercave export` end to end: files any 3D tool opens, read back independently here."""

import numpy as np
import pytest

from hypercave.cli import main
from server.fourd import Mesh3
from server.fourd.export import write_obj, write_ply


def read_obj_back(path):
    v, f, lines = [], [], []
    for line in path.read_text().splitlines():
        tok = line.split()
        if tok and tok[0] == "v":
            v.append([float(t) for t in tok[1:]])
        elif tok and tok[0] == "f":
            f.append([int(t) - 1 for t in tok[1:]])
        elif tok and tok[0] == "l":
            lines.append([int(t) - 1 for t in tok[1:]])
    return np.array(v), np.array(f), np.array(lines)


def read_ply_back(path):
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode().splitlines()
    counts = {ln.split()[1]: int(ln.split()[2]) for ln in header if ln.startswith("element")}
    # the vertex element's properties, in the header's order (an edge's are ints)
    vertex = header[next(i for i, ln in enumerate(header) if ln.startswith("element vertex")) + 1:]
    vertex = vertex[:next(i for i, ln in enumerate(vertex) if not ln.startswith("property"))]
    types = {"float": "<f4", "uchar": "u1"}
    vdt = [(ln.split()[2], types[ln.split()[1]]) for ln in vertex]
    off = end
    verts = np.frombuffer(data, dtype=vdt, count=counts["vertex"], offset=off)
    off += verts.nbytes
    faces = np.frombuffer(data, dtype=[("n", "u1"), ("i", "<i4", (3,))], count=counts["face"],
                          offset=off)
    off += faces.nbytes
    edges = np.frombuffer(data, dtype="<i4", count=2 * counts.get("edge", 0), offset=off)
    assert off + edges.nbytes == len(data)
    return verts, faces, edges.reshape(-1, 2)


def volume(v, f):
    p = v[f]
    return np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6


def test_export_slice_of_tesseract_to_ply(tmp_path, capsys):
    out = tmp_path / "octahedron.ply"
    assert main(["export", "--object", "tesseract", "--mode", "slice", "--normal", "2,2,2,2",
                 "--depth", "0", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    verts, faces, edges = read_ply_back(out)
    v = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(float)
    assert np.all(faces["n"] == 3)
    assert volume(v, faces["i"]) == pytest.approx(32 / 3, rel=1e-6)  # the regular octahedron
    assert len(edges) > 0  # the section of the 24 squares: the wireframe


def test_export_projection_of_tesseract_to_obj(tmp_path):
    out = tmp_path / "t.obj"
    assert main(["export", "--object", "tesseract", "--mode", "project", "--eye", "0,0,0,3",
                 "-o", str(out)]) == 0
    v, f, lines = read_obj_back(out)
    assert len(v) == 32 and len(f) == 48 and len(lines) == 32
    # eye at w = 3, image hyperplane w = 0: the w = -1 cube at 3/4, the w = 1 cube at 3/2
    assert sorted(set(np.round(np.abs(v).max(axis=1), 9))) == [0.75, 1.5]


def test_export_rotation_resolution_and_errors(tmp_path, capsys):
    out = tmp_path / "s.obj"
    assert main(["export", "--object", "3-sphere", "--param", "radius=2", "--mode", "slice",
                 "--rotate", "xw=30,yz=10", "--depth", "1", "--max-error", "0.05",
                 "-o", str(out)]) == 0
    v, f, _ = read_obj_back(out)
    assert np.linalg.norm(v, axis=1).max() <= np.sqrt(3) + 1e-9
    assert volume(v, f) > 0
    for bad in (["--object", "nope"], ["--object", "3-sphere", "--param", "radius"],
                ["--object", "3-sphere", "--normal", "1,2"],
                ["--object", "3-sphere", "--param", "colour=3"]):
        assert main(["export", *bad, "-o", str(tmp_path / "x.obj")]) == 2
        assert "hypercave export:" in capsys.readouterr().err
    assert main(["export", "--object", "3-sphere", "-o", str(tmp_path / "x.stl")]) == 2


def test_writers_carry_intensity(tmp_path):
    tri = Mesh3(np.eye(3), [[0, 1, 2]], {"intensity": np.array([0.0, 0.5, 1.0])})
    line = Mesh3(np.eye(3) * 2, [[0, 1], [1, 2]])
    write_ply(tmp_path / "l.ply", [tri, line])
    verts, faces, edges = read_ply_back(tmp_path / "l.ply")
    assert np.allclose(verts["intensity"], [0, 0.5, 1, 1, 1, 1])
    assert list(verts["red"][:3]) == [0, 128, 255]
    assert edges.tolist() == [[3, 4], [4, 5]]
    write_obj(tmp_path / "l.obj", [tri], intensity=[np.array([0.25, 0.25, 0.25])])
    v, f, _ = read_obj_back(tmp_path / "l.obj")
    assert v.shape == (3, 6) and np.allclose(v[:, 3:], 0.25)


def frame_points(v, normal, depth):
    """A slice's 3D output back in 4D (its frame, frame_from_normal of the unit normal)."""
    from server.fourd.transforms import frame_from_normal

    n = np.asarray(normal, float) / np.linalg.norm(normal)
    f = frame_from_normal(n)
    return v @ f[:3] + depth * f[3]


def test_export_exact_moves_a_rotated_section_onto_the_object(tmp_path):
    from server.fourd.transforms import parse_rotations

    normal, depth = [0.2, 0.1, 0.3, 1.0], 0.2
    args = ["export", "--object", "superquadric", "--param", "g=4", "--mode", "slice",
            "--rotate", "xw=30,yz=10", "--normal", "0.2,0.1,0.3,1", "--depth", str(depth),
            "--resolution", "4"]
    gaps = {}
    for flag in ([], ["--exact"]):
        out = tmp_path / f"s{len(flag)}.obj"
        assert main([*args, *flag, "-o", str(out)]) == 0
        v, f, _ = read_obj_back(out)
        # back in the object's own coordinates: |x|^4 + |y|^4 + |z|^4 + |w|^4 = 1 exactly
        q = parse_rotations("xw=30,yz=10").inverse().apply(frame_points(v, normal, depth))
        gaps[len(flag)] = (np.abs(np.sum(q**4, axis=1) - 1).max(), len(f))
    assert gaps[0][0] > 1e-2 and gaps[1][0] < 1e-7  # the file keeps 9 digits
    assert gaps[0][1] == gaps[1][1]  # the same triangles: only the vertices moved


def test_export_exact_on_the_flat_torus_tube_and_with_4d_light():
    from server.fourd.export import export_object
    from server.fourd.lighting import INTENSITY, LightingParams, shade
    from server.fourd.transforms import frame_from_normal

    normal, depth = np.array([0.2, 0.1, 0.3, 1.0]), 0.05
    (section,) = export_object("flat-torus", {"r1": "1", "r2": "0.5", "radius": "0.1"},
                               "slice", normal=normal, depth=depth, resolution=16, exact=True)
    p = frame_points(section.vertices, normal, depth)
    d = np.hypot(np.hypot(p[:, 0], p[:, 1]) - 1.0, np.hypot(p[:, 2], p[:, 3]) - 0.5)
    assert np.abs(d - 0.1).max() < 1e-9
    # 4D light at the moved points, with the exact normal there (radial on the 3-sphere)
    light = LightingParams(mode="4d")
    (lit,) = export_object("3-sphere", {}, "slice", normal=normal, depth=depth, resolution=3,
                           light=light, exact=True)
    p = frame_points(lit.vertices, normal, depth)
    assert np.abs(np.linalg.norm(p, axis=1) - 1.0).max() < 1e-9
    eye = 4.0 * frame_from_normal(normal / np.linalg.norm(normal))[3]
    expected = shade(p, p / np.linalg.norm(p, axis=1, keepdims=True), eye, light)
    assert np.allclose(lit.scalars[INTENSITY], expected, atol=1e-9)


def test_export_exact_needs_a_slice_of_an_object_with_an_exact_form(tmp_path, capsys):
    for bad in (["--object", "3-sphere", "--mode", "project"],
                ["--object", "tesseract", "--mode", "slice"],
                ["--object", "flat-torus", "--param", "radius=0", "--mode", "slice"]):
        assert main(["export", *bad, "--exact", "-o", str(tmp_path / "x.obj")]) == 2
        err = capsys.readouterr().err
        assert "hypercave export:" in err and ("--exact" in err or "exact form" in err)
