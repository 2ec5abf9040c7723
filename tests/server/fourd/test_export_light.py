"""`hypercave export --light`: intensities per vertex in the PLY, against closed forms."""

import numpy as np
import pytest

from hypercave.cli import main
from server.fourd.shapes import build

from .test_export import read_obj_back, read_ply_back


def eq3_plus_eq6(x: np.ndarray, normal: np.ndarray, eye: np.ndarray, light: np.ndarray,
                 i0: float = 1.0, i1: float = 1.0, k: float = 32.0) -> np.ndarray:
    """Hanson & Heng Eq. 3 + Eq. 6 with a directional light, written out from the paper."""
    lhat = light / np.linalg.norm(light)
    c = eye - x
    c /= np.linalg.norm(c, axis=1, keepdims=True)
    b = c + lhat
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    return i0 * np.maximum(0.0, normal @ lhat) + \
        i1 * np.maximum(0.0, np.einsum("ij,ij->i", b, normal)) ** k


@pytest.mark.parametrize("light, spec, k", [("0,0,0,1", None, None), ("1,-2,0.5,3", "0.7", "12")])
def test_export_4d_lit_projection_of_the_3sphere_is_eq3_plus_eq6(tmp_path, light, spec, k):
    out = tmp_path / "lit.ply"
    args = ["export", "--object", "3-sphere", "--resolution", "6", "--mode", "project",
            "--light", "4d", "--light-dir", light, "-o", str(out)]
    if spec is not None:
        args += ["--specular", spec, "--shininess", k]
    assert main(args) == 0
    verts, faces, _ = read_ply_back(out)
    # topology is kept: PLY vertex i is the registry mesh's vertex i
    x = build("3-sphere", 6).primary.vertices
    assert len(verts) == len(x)
    r = 4.0  # the default eye (0, 0, 0, 4): Eq. 2 gives x_i * 4 / (4 - w)
    image = x[:, :3] * (r / (r - x[:, 3]))[:, None]
    got = np.stack([verts["x"], verts["y"], verts["z"]], axis=1)
    assert np.abs(got - image).max() < 1e-6
    expected = eq3_plus_eq6(x, x / np.linalg.norm(x, axis=1, keepdims=True),
                            np.array([0, 0, 0, r]), np.array(light.split(","), float),
                            1.0, float(spec or 1.0), float(k or 32.0))
    assert np.abs(verts["intensity"] - expected).max() < 1e-6  # float32 in the file
    assert expected.max() > 1.0  # I_0 + I_1 exceeds 1 at the highlight: written unclipped
    grey = np.round(np.clip(expected, 0, 1) * 255)
    assert np.abs(verts["red"].astype(float) - grey).max() <= 1
    assert np.array_equal(verts["red"], verts["green"]) and np.array_equal(verts["red"],
                                                                          verts["blue"])


def test_export_4d_lit_slice_of_the_3sphere_uses_the_normal_at_each_cut_point(tmp_path):
    out = tmp_path / "section.ply"
    assert main(["export", "--object", "3-sphere", "--resolution", "6", "--mode", "slice",
                 "--depth", "0.4", "--light", "4d", "--light-dir", "1,0,0,1", "--specular", "0",
                 "-o", str(out)]) == 0
    verts, _, _ = read_ply_back(out)
    p3 = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(float)
    p4 = np.concatenate([p3, np.full((len(p3), 1), 0.4)], axis=1)
    # the 3-sphere's normal interpolated to a cut point is the direction of that point
    n = p4 / np.linalg.norm(p4, axis=1, keepdims=True)
    expected = np.maximum(0.0, n @ (np.array([1, 0, 0, 1.0]) / np.sqrt(2)))
    assert np.abs(verts["intensity"] - expected).max() < 1e-6
    assert expected.min() < 0.05 and expected.max() > 0.9


def test_export_3d_light_on_a_section_is_lambert_on_the_2_sphere(tmp_path):
    out = tmp_path / "section3d.ply"
    assert main(["export", "--object", "3-sphere", "--resolution", "8", "--mode", "slice",
                 "--light", "3d", "--light-dir", "0,0,1", "--specular", "0", "-o",
                 str(out)]) == 0
    verts, _, _ = read_ply_back(out)
    p = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(float)
    # two-sided: a normal turned from the camera (0, 0, 4) is turned toward it first, so the
    # inside of the far hemisphere is lit too
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    toward = np.einsum("ij,ij->i", n, np.array([0.0, 0.0, 4.0]) - p)
    expected = np.maximum(0.0, np.sign(toward) * n[:, 2])
    # 3D normals averaged over the section's triangles: close to the sphere's, not exact (and
    # where a normal is nearly edge-on to the camera its side may differ)
    clear = np.abs(toward) > 0.1
    assert clear.mean() > 0.9 and (~clear | (n[:, 2] < 0)).any()
    assert np.abs(verts["intensity"] - expected)[clear].max() < 0.05


def test_export_light_on_tubes_and_the_tesseract(tmp_path):
    tube = tmp_path / "torus.ply"
    assert main(["export", "--object", "flat-torus", "--resolution", "12", "--light", "4d",
                 "--light-pos", "2,2,2,2", "-o", str(tube)]) == 0
    verts, _, _ = read_ply_back(tube)
    assert len(verts) == len(build("flat-torus", 12).primary.vertices)
    assert np.all(np.isfinite(verts["intensity"])) and verts["intensity"].max() > 0.5
    bare = tmp_path / "steiner3d.obj"
    assert main(["export", "--object", "steiner", "--resolution", "12", "--light", "3d",
                 "-o", str(bare)]) == 0
    v, f, _ = read_obj_back(bare)
    # 3D light shows the bare surface (the paper's comparison), with grey vertex colours
    assert len(v) == len(build("steiner", 12, radius=0).primary.vertices) and v.shape[1] == 6
    cube = tmp_path / "tesseract.ply"
    assert main(["export", "--object", "tesseract", "--light", "4d", "--light-dir", "0,0,0,1",
                 "--specular", "0", "-o", str(cube)]) == 0
    verts, faces, edges = read_ply_back(cube)
    # the 8 cubes are drawn flat (8 vertices each, its own): only the cube w = +1 faces L = w,
    # fully (intensity 1 on all its corners); the others are at right angles or face away
    assert len(verts) == 64 and len(edges) == 0
    assert np.sort(verts["intensity"]).tolist() == [0.0] * 56 + [1.0] * 8
    lit = np.stack([verts["x"], verts["y"], verts["z"]], axis=1)[verts["intensity"] == 1]
    # that cube projects from the default eye (0, 0, 0, 4) to [-4/3, 4/3]^3
    assert np.allclose(np.abs(lit), 4 / 3)


def test_export_light_options_are_checked(tmp_path, capsys):
    out = str(tmp_path / "x.ply")
    assert main(["export", "--object", "3-sphere", "--light-dir", "0,0,0,1", "-o", out]) == 2
    assert "--light mode that lights" in capsys.readouterr().err
    assert main(["export", "--object", "3-sphere", "--light", "4d", "--light-dir", "0,0,0,0",
                 "-o", out]) == 2
    assert "zero vector" in capsys.readouterr().err
    assert main(["export", "--object", "3-sphere", "--light", "4d", "--specular", "-1",
                 "-o", out]) == 2
    assert "specular" in capsys.readouterr().err


def test_export_lights_a_slice_beyond_the_light_as_its_mirror_image(tmp_path):
    # w = -0.4, the light along (1, 0, 0, 1): the cut is lit from the hyperplane's lit side,
    # its normals mirrored across it (w -> +0.4), as the cut at w = +0.4 is lit
    for depth in ("0.4", "-0.4"):
        out = tmp_path / f"section{depth}.ply"
        assert main(["export", "--object", "3-sphere", "--resolution", "6", "--mode", "slice",
                     "--depth", depth, "--light", "diffuse", "--light-dir", "1,0,0,1",
                     "-o", str(out)]) == 0
        verts, _, _ = read_ply_back(out)
        p3 = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(float)
        n = np.concatenate([p3, np.full((len(p3), 1), 0.4)], axis=1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        expected = np.maximum(0.0, n @ (np.array([1, 0, 0, 1.0]) / np.sqrt(2)))
        assert np.abs(verts["intensity"] - expected).max() < 1e-6
        assert expected.max() > 0.9
