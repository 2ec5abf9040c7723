"""`hypercave export --color` and the five `--light` modes, against independent computations."""

import colorsys

import numpy as np
import pytest

from hypercave.cli import main
from server.fourd.shapes import build

from .test_export import read_ply_back
from .test_export_light import eq3_plus_eq6


def _export(tmp_path, *args: str):
    out = tmp_path / "out.ply"
    assert main(["export", *args, "-o", str(out)]) == 0
    verts, faces, _ = read_ply_back(out)
    rgb = np.stack([verts["red"], verts["green"], verts["blue"]], axis=1).astype(float) / 255
    return verts, faces, rgb


def _hues(rgb: np.ndarray) -> np.ndarray:
    """HSV hue in degrees of each colour (the standard library's conversion, not ours)."""
    return np.array([360.0 * colorsys.rgb_to_hsv(*c)[0] for c in rgb])


def _expected_hue(t: np.ndarray, low: float, high: float) -> np.ndarray:
    return low + (high - low) * np.clip(t, 0, 1)


def _projected(x: np.ndarray) -> np.ndarray:
    """The default eye (0, 0, 0, 4): Eq. 2, x_i 4 / (4 - w)."""
    return x[:, :3] * (4.0 / (4.0 - x[:, 3]))[:, None]


@pytest.mark.parametrize("depth", [-1.2, 0.0, 0.9])
def test_a_slice_is_hued_by_its_depth_over_the_object_and_lit_in_brightness(tmp_path, depth):
    normal = np.ones(4) / 2
    _, _, rgb = _export(tmp_path, "--object", "tesseract", "--mode", "slice", "--normal",
                        "1,1,1,1", "--depth", str(depth), "--color", "cue", "--light",
                        "diffuse")
    # the tesseract [-1, 1]^4 reaches +-2 along (1, 1, 1, 1) / 2: t = (d + 2) / 4
    corners = np.array(np.meshgrid(*[[-1, 1]] * 4)).reshape(4, -1).T @ normal
    t = (depth - corners.min()) / (corners.max() - corners.min())
    lit = rgb.max(axis=1) > 0.02  # the faces turned from the light are black: no hue to read
    assert lit.mean() > 0.25
    np.testing.assert_allclose(_hues(rgb[lit]), _expected_hue(t, 240, 0), atol=1.5)
    # brightness from the light: some faces lit more than others, none above 1
    assert np.ptp(rgb.max(axis=1)) > 0.2


def test_the_gaussian_graph_is_hued_by_w(tmp_path):
    verts, _, rgb = _export(tmp_path, "--object", "gaussian", "--resolution", "12", "--color",
                            "cue")
    x = build("gaussian", 12).primary.vertices
    np.testing.assert_allclose(np.stack([verts["x"], verts["y"], verts["z"]], 1),
                               _projected(x), atol=1e-5)
    w = x[:, 3]  # the graph's height, from the vertex itself
    np.testing.assert_allclose(_hues(rgb), _expected_hue((w - w.min()) / np.ptp(w), 240, 0),
                               atol=1.5)


def test_1_over_z_runs_blue_into_yellow_as_x_changes(tmp_path):
    from server.fourd.export import COLOR_SCALARS, export_object

    # The pole's spike crosses the eye's hyperplane and is clipped there (new vertices), so
    # the parts' own x, carried through the projection, gives each written vertex its x.
    parts = export_object("complex", {}, "project", resolution=12, color="cue")
    x = np.concatenate([m.scalars["x"] for m in parts])
    rgb = np.concatenate([np.stack([m.scalars[k] for k in COLOR_SCALARS], 1) for m in parts])
    re_z = build("complex", 12).primary.vertices[:, 0]  # x = Re z over the whole object
    t = (re_z.max() - x) / np.ptp(re_z)  # blue (240) at the largest x, yellow (60) at the least
    np.testing.assert_allclose(_hues(rgb), _expected_hue(t, 240, 60), atol=1.5)
    assert _hues(rgb).min() >= 60 - 1.5  # never red


def test_every_light_mode_reaches_the_file(tmp_path):
    base = ["--object", "3-sphere", "--resolution", "6", "--light-dir", "1,-2,0.5,3"]
    x = build("3-sphere", 6).primary.vertices
    n = x / np.linalg.norm(x, axis=1, keepdims=True)
    eye, light = np.array([0, 0, 0, 4.0]), np.array([1, -2, 0.5, 3.0])
    got = {}
    for mode in ("diffuse", "specular", "4d"):
        verts, _, _ = _export(tmp_path, *base, "--light", mode)
        got[mode] = verts["intensity"]
    np.testing.assert_allclose(got["diffuse"], eq3_plus_eq6(x, n, eye, light, i1=0.0),
                               atol=1e-6)
    np.testing.assert_allclose(got["specular"], eq3_plus_eq6(x, n, eye, light), atol=1e-6)
    np.testing.assert_array_equal(got["4d"], got["specular"])
    assert (got["specular"] - got["diffuse"]).max() > 0.5  # the highlight
    for off in ("off", "none"):
        out = tmp_path / "plain.ply"
        assert main(["export", "--object", "3-sphere", "--resolution", "6", "--light", off,
                     "-o", str(out)]) == 0
        assert "intensity" not in read_ply_back(out)[0].dtype.names


def test_shadows_add_the_shadow_on_its_hyperplane_along_the_light(tmp_path):
    light = np.array([1.0, 1.0, 1.0, 1.0])
    verts, _, rgb = _export(tmp_path, "--object", "3-sphere", "--resolution", "6",
                            "--light", "shadows", "--color", "cue")
    x = build("3-sphere", 6).primary.vertices
    got = np.stack([verts["x"], verts["y"], verts["z"]], 1)
    # Eq. 2 from the paper for a light at infinity: each point slides along -L onto the
    # hyperplane facing the light one object radius (1) behind the origin, L . s = -|L|
    lhat = light / np.linalg.norm(light)
    s = x - ((x @ lhat) + 1.0)[:, None] * lhat
    np.testing.assert_allclose(s @ lhat, -1.0, atol=1e-12)
    shadow = _projected(s)
    assert len(got) == 2 * len(x)
    np.testing.assert_allclose(got[:len(x)], _projected(x), atol=1e-5)
    np.testing.assert_allclose(got[len(x):], shadow, atol=1e-5)
    # the object lit by Eq. 3 alone, the shadow in the walls' grey film colour
    np.testing.assert_allclose(verts["intensity"][:len(x)],
                               eq3_plus_eq6(x, x, np.array([0, 0, 0, 4.0]), light, i1=0.0),
                               atol=1e-6)
    np.testing.assert_allclose(rgb[len(x):], np.tile([120, 120, 136], (len(x), 1)) / 255,
                               atol=1 / 255)


def test_3d_light_is_two_sided_so_the_one_sided_steiner_surface_has_no_black_seam(tmp_path):
    # A light beside the camera: every face a viewer sees is lit, whichever way its normal
    # points (one-sided light left a third of the vertices black, a seam across the surface).
    lamp = ["--object", "steiner", "--light-dir", "0,0,1", "--specular", "0"]
    verts, _, _ = _export(tmp_path, *lamp, "--light", "3d")
    assert len(verts) > 500 and (verts["intensity"] <= 1e-9).mean() < 0.05  # the outline
    from server.fourd.export import export_object
    from server.fourd.lighting import LightingParams

    one_sided = export_object("steiner", {}, "project", light=LightingParams(
        mode="3d", light_dir=(0.0, 0.0, 1.0), specular=0.0))
    dark = np.concatenate([m.scalars["intensity"] for m in one_sided]) <= 1e-9
    assert dark.mean() > 0.2


def test_color_and_shadow_options_are_checked(tmp_path, capsys):
    out = str(tmp_path / "x.ply")
    assert main(["export", "--object", "3-sphere", "--mode", "slice", "--light", "shadows",
                 "-o", out]) == 2
    assert "shadows" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["export", "--object", "3-sphere", "--color", "rainbow", "-o", out])
