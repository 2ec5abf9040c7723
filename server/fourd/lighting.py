"""4D light (Hanson & Heng): Lambert diffuse (Eq. 3) and Phong specular (Eq. 6), per vertex.

    I = ambient + I_0 max(0, n . L) + I_1 max(0, B . n)^k,    B = (C + L) / |C + L|

n the unit 4D normal, L the unit vector toward the light (a point light or a directional one),
C the unit vector toward the 4D camera. The intensity is stored in `Mesh4.scalars['intensity']`,
so projection and slicing, which interpolate scalars, carry it to the screens. The paper's
comparison (the 3D projection lit with 3D light, Figs. 8-10) is `light_mesh3`: the same formula
in 3D with the normals of the projected 3D mesh.

How the scene / export use it::

    params = LightingParams.from_cli("4d", light_dir="1,1,1,1", specular=1, shininess=32)
    mesh4 = thicken(mesh4)                # surfaces, curves, points -> 3-manifold (thicken.py)
    if params.mode == "4d":
        mesh4 = light_mesh4(mesh4, view, params)        # before projecting / slicing
    mesh3 = projection.project(mesh4, view).mesh      # or slicing.slice_mesh: both carry it
    if params.mode == "3d":
        mesh3 = light_mesh3(mesh3, view, params)        # after projecting (3D normals)

For '3d', project the *unthickened* surface (the paper's comparison shows the plain surface);
projected tetrahedra are replaced by their outline (fold contour).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.normals import fold_contour, mesh_normals
from server.fourd.products import matmul_rows
from server.fourd.view import View4

LightMode = Literal["4d", "3d", "none"]
INTENSITY = "intensity"


class LightingError(GeometryError):
    """Lighting parameters or a mesh the lighting cannot use; the message says what to change."""


def _vector(value, name: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    if isinstance(value, str):
        try:
            value = [float(x) for x in value.replace(" ", "").split(",") if x != ""]
        except ValueError as exc:
            raise LightingError(f"{name} must be comma-separated numbers, got {value!r}") from exc
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size not in (3, 4) or not np.all(np.isfinite(arr)):
        raise LightingError(f"{name} must be 3 or 4 finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class LightingParams:
    """What lights an object: mode, one light, and the coefficients of Eqs. 3 and 6.

    `light_dir` points toward the light (a directional light at infinity); `light_pos`, when
    given, is a point light and wins over `light_dir`. Both are 4-vectors for 4D light and
    3-vectors for 3D light (`in_view3` converts). Defaults are the export defaults: I_0 = 1,
    I_1 = 1, no ambient, so the intensity is exactly Eq. 3 + Eq. 6.
    """

    mode: LightMode = "4d"
    light_dir: tuple[float, ...] | None = (1.0, 1.0, 1.0, 1.0)
    light_pos: tuple[float, ...] | None = None
    diffuse: float = 1.0  # I_0
    specular: float = 1.0  # I_1
    shininess: float = 32.0  # k
    ambient: float = 0.0
    two_sided: bool = False  # flip normals that face away from the camera before lighting

    def __post_init__(self) -> None:
        if self.mode not in ("4d", "3d", "none"):
            raise LightingError(f"light mode must be '4d', '3d' or 'none', got {self.mode!r}")
        object.__setattr__(self, "light_dir", _vector(self.light_dir, "light direction"))
        object.__setattr__(self, "light_pos", _vector(self.light_pos, "light position"))
        if self.light_pos is None:
            if self.light_dir is None:
                raise LightingError("give a light direction or a light position")
            if np.linalg.norm(self.light_dir) == 0.0:
                raise LightingError("the light direction must not be the zero vector")
        for name in ("diffuse", "specular", "shininess", "ambient"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise LightingError(f"{name} must be a finite number >= 0, got {value!r}")

    @classmethod
    def from_cli(
        cls,
        mode: str = "4d",
        light_dir: str | None = None,
        light_pos: str | None = None,
        specular: float = 1.0,
        shininess: float = 32.0,
        **extra,
    ) -> LightingParams:
        """Build from the command-line strings `--light-dir a,b,c,d` / `--light-pos a,b,c,d`."""
        if light_dir is None and light_pos is None:
            light_dir = "1,1,1,1" if mode != "3d" else "1,1,1"
        return cls(
            mode=mode, light_dir=light_dir, light_pos=light_pos, specular=specular,
            shininess=shininess, **extra,
        )

    @property
    def dim(self) -> int:
        """3 or 4: the dimension the light lives in."""
        return len(self.light_pos if self.light_pos is not None else self.light_dir)

    def in_view3(self, view: View4) -> LightingParams:
        """The same light in the 3D image axes e1, e2, e3 (for the 3D comparison mode).

        A 4D light is expressed in the view frame: a direction keeps its e1, e2, e3 part,
        renormalised; a position is projected like the object (perspective from the 4D eye,
        as in Eq. 2 onto the hyperplane through the origin), or keeps its e1, e2, e3
        coordinates when it lies behind the eye or the view is a slice. 3D lights pass through.
        """
        if self.dim == 3:
            return self
        frame = np.asarray(view.frame, dtype=float)
        if self.light_pos is not None:
            pos = frame @ np.asarray(self.light_pos)
            depth = float(view.eye_distance) - pos[3]
            if view.mode == "projection" and depth > 1e-9:
                pos3 = pos[:3] * float(view.eye_distance) / depth
            else:
                pos3 = pos[:3]
            return replace(self, light_pos=tuple(pos3))
        frame = frame[:3]
        d3 = frame @ np.asarray(self.light_dir)
        if np.linalg.norm(d3) < 1e-12:
            # Light straight along the 4D view axis: it lights the 3D image head-on.
            d3 = np.array([0.0, 0.0, 1.0])
        return replace(self, light_dir=tuple(d3 / np.linalg.norm(d3)))


def _inverse_sqrt(sq: np.ndarray, zero: float) -> np.ndarray:
    """1 / sqrt(sq) per value, 0 where sq <= zero (a point at the eye or at the light gets no
    term). In place on `sq`; masks multiply in (np.where costs several passes)."""
    ok = sq > zero
    np.maximum(sq, zero if zero > 0 else 1e-300, out=sq)
    np.sqrt(sq, out=sq)
    np.divide(ok, sq, out=sq)
    return sq


@dataclass(frozen=True, eq=False)
class ShadingPoints:
    """Points with unit normals, prepared for shading from eyes and lights that move.

    Every term of Eq. 3 and 6 is a dot product of n, x, the eye E and the light: expanded,
    n . (E - x) = n . E - n . x and |E - x|^2 = E . E - 2 x . E + x . x, so what depends on the
    points alone (n . x, x . x) is computed once here, and a frame costs two (N, d) x (d, 2)
    products plus a few passes over N values instead of row-wise products of (N, d) arrays.
    """

    points: np.ndarray
    normals: np.ndarray
    n_dot_x: np.ndarray
    x_sq: np.ndarray
    scale_sq: float  # largest x . x: the rounding floor of the expanded squared lengths

    @classmethod
    def of(cls, points: np.ndarray, normals: np.ndarray) -> ShadingPoints:
        """Prepare (N, d) points and their (N, d) unit normals (d = 3 or 4)."""
        x = np.ascontiguousarray(points, dtype=np.float64)
        n = np.ascontiguousarray(normals, dtype=np.float64)
        if n.shape != x.shape or x.ndim != 2:
            raise LightingError(f"normals shape {n.shape} does not match points {x.shape}")
        x_sq = np.einsum("ij,ij->i", x, x)
        return cls(x, n, np.einsum("ij,ij->i", n, x), x_sq, float(x_sq.max(initial=0.0)))


def shade(
    points: np.ndarray,
    normals: np.ndarray,
    eye: np.ndarray,
    params: LightingParams,
    return_terms: bool = False,
):
    """Eq. 3 + Eq. 6 at points with unit normals, in any dimension (3 or 4), vectorised.

    Returns intensities (N,), or (diffuse, specular) terms without I_0, I_1 and ambient when
    `return_terms` is set. Shading the same points again (a moving eye): `shade_points`.
    """
    return shade_points(ShadingPoints.of(points, normals), eye, params, return_terms)


def shade_points(prepared: ShadingPoints, eye: np.ndarray, params: LightingParams,
                 return_terms: bool = False):
    """`shade` of prepared points (see `ShadingPoints`)."""
    dim = prepared.points.shape[1]
    if params.dim != dim:
        raise LightingError(
            f"a {params.dim}D light cannot light {dim}D points (LightingParams.in_view3 "
            "turns a 4D light into the 3D image's)"
        )
    eye = np.asarray(eye, dtype=float).reshape(-1)
    if eye.shape != (dim,) or not np.all(np.isfinite(eye)):
        raise LightingError(f"the camera must be a finite {dim}-vector, got {eye!r}")
    point_light = params.light_pos is not None
    if point_light:
        target = np.asarray(params.light_pos, dtype=float)
    else:
        target = np.asarray(params.light_dir, dtype=float) / np.linalg.norm(params.light_dir)
    # Dot products only, never the unit vectors themselves: with C = E / |E| (E = eye - x) and
    # L = V / |V|, B . n = (n . C + n . L) / |C + L| and |C + L|^2 = 2 + 2 C . L.
    columns = np.stack([eye, target], axis=1)
    x_at = matmul_rows(prepared.points, columns)  # x . eye, x . target
    n_at = matmul_rows(prepared.normals, columns)  # n . eye, n . target
    x_sq, n_x = prepared.x_sq, prepared.n_dot_x
    eye_sq = float(eye @ eye)
    # the expansion loses ~1e-16 of the largest squared length: below that a point is "at" it
    floor = 1e-13 * (eye_sq + prepared.scale_sq)
    inv_e = _inverse_sqrt(eye_sq - 2.0 * x_at[:, 0] + x_sq, floor)
    n_c = (n_at[:, 0] - n_x) * inv_e
    if point_light:
        t_sq = float(target @ target)
        inv_l = _inverse_sqrt(t_sq - 2.0 * x_at[:, 1] + x_sq,
                              1e-13 * (t_sq + prepared.scale_sq))
        n_l = (n_at[:, 1] - n_x) * inv_l
        e_dot_v = float(eye @ target) - x_at[:, 0] - x_at[:, 1] + x_sq
        c_l = e_dot_v * (inv_e * inv_l)
    else:
        n_l = n_at[:, 1]
        c_l = (float(eye @ target) - x_at[:, 1]) * inv_e
    if params.two_sided:
        # Normals facing away from the camera are turned toward it.
        sign = 1.0 - 2.0 * (n_c < 0)
        n_c, n_l = n_c * sign, n_l * sign
    diffuse = np.maximum(0.0, n_l)
    # |C + L| = 0 (camera and light opposite) leaves no half vector: no highlight, not NaN.
    c_l *= 2.0
    c_l += 2.0
    b_n = n_c + n_l
    b_n *= _inverse_sqrt(c_l, 1e-24)
    np.maximum(b_n, 0.0, out=b_n)
    specular = b_n ** params.shininess
    if return_terms:
        return diffuse, specular
    return params.ambient + params.diffuse * diffuse + params.specular * specular


def toward_light_across(points: np.ndarray, normals: np.ndarray, plane_normal: np.ndarray,
                        params: LightingParams) -> np.ndarray:
    """A section's 4D normals, each mirrored across the slicing hyperplane where it points to
    the side away from the light.

    A slice shows the solid's cut from both sides of its hyperplane, so, like a surface seen
    from both sides (Hanson & Heng: "the absolute value may be used"), it is lit from the side
    the light is on: slices at depths d and -d of a symmetric solid look alike, and a slice on
    the far side of the light is not left in the ambient alone.
    """
    u = np.asarray(plane_normal, dtype=np.float64)
    if params.light_pos is not None:
        side = (np.asarray(params.light_pos, dtype=np.float64) - points) @ u
    else:
        side = float(np.asarray(params.light_dir, dtype=np.float64) @ u)
    along = normals @ u
    away = along * side < 0
    if not np.any(away):
        return normals
    out = normals.copy()
    out[away] -= 2.0 * along[away, None] * u
    return out


def light_4d(mesh: Mesh4, eye_4d: np.ndarray, params: LightingParams) -> np.ndarray:
    """Per-vertex 4D intensities of a 3-manifold (tetrahedra, or any mesh carrying normals)."""
    if not isinstance(mesh, Mesh4):
        raise LightingError(f"light_4d needs a Mesh4, got {type(mesh).__name__}")
    return shade(mesh.vertices, mesh_normals(mesh), eye_4d, params)


def light_3d(mesh3: Mesh3, eye3: np.ndarray, params: LightingParams) -> np.ndarray:
    """Per-vertex 3D intensities of a projected triangle mesh from its own 3D normals."""
    if not isinstance(mesh3, Mesh3):
        raise LightingError(f"light_3d needs a Mesh3, got {type(mesh3).__name__}")
    if mesh3.normals is None and mesh3.cell_size != 3:
        raise LightingError(
            f"3D lighting needs triangles (a projected surface or an isosurface), got "
            f"{mesh3.kind}"
        )
    return shade(mesh3.vertices, mesh_normals(mesh3), eye3, params)


def _with_intensity(mesh, intensity: np.ndarray, normals: np.ndarray | None):
    scalars = dict(mesh.scalars)
    scalars[INTENSITY] = intensity
    return type(mesh)(mesh.vertices, mesh.cells, scalars, normals, mesh.name)


def light_mesh4(mesh: Mesh4, view: View4, params: LightingParams) -> Mesh4:
    """The Mesh4 with normals and an 'intensity' scalar from 4D light seen from view.eye_4d.

    Modes '3d' and 'none' return the mesh unchanged (3D light happens after projection).
    """
    if params.mode != "4d":
        return mesh
    normals = mesh_normals(mesh)
    intensity = shade(mesh.vertices, normals, view.eye_4d, params)
    return _with_intensity(mesh, intensity, normals)


def default_eye3(view: View4) -> np.ndarray:
    """The 3D camera the comparison lighting assumes: on +e3 at the 4D eye distance."""
    return np.array([0.0, 0.0, float(view.eye_distance)])


def light_mesh3(
    mesh3: Mesh3, view: View4, params: LightingParams, eye3: np.ndarray | None = None
) -> Mesh3:
    """The projected Mesh3 with an 'intensity' scalar from 3D light (the paper's comparison).

    Mode '3d' only; other modes return the mesh unchanged. The light is carried into the image
    axes by `LightingParams.in_view3`; the camera is `eye3` or `default_eye3(view)`. Projected
    tetrahedra (a 3-manifold) are replaced by their fold contour (`normals.fold_contour`), the
    outline surface of the projected volume, which is what 3D light can shade.
    """
    if params.mode != "3d":
        return mesh3
    if mesh3.cell_size == 4 and mesh3.normals is None:
        mesh3 = fold_contour(mesh3)  # a projected 3-manifold shows its outline surface
    p3 = params.in_view3(view)
    normals = mesh_normals(mesh3)
    eye = default_eye3(view) if eye3 is None else np.asarray(eye3, dtype=float)
    intensity = shade(mesh3.vertices, normals, eye, p3)
    return _with_intensity(mesh3, intensity, normals)
