"""The normals 4D light uses: averaged over cells (what the scene had) against `lit_part`
(the closed form where the shape has one, a polytope's facets flat), per vertex of each
tetrahedron, as angle to the exact normal and as error of Eq. 3 + 6 under random lights; with
the time each takes to compute."""

from __future__ import annotations

import numpy as np

from bench.results import write_results
from bench.timing import best_of
from server.fourd.lighting import LightingParams, shade
from server.fourd.mesh import Mesh4
from server.fourd.normals import lit_part, mesh_normals, superquadric_normals
from server.fourd.shapes import build

EYE = np.array([0.0, 0.0, 0.0, 4.0])
LIGHTS = np.random.default_rng(11).normal(size=(16, 4))


def _errors(points: np.ndarray, normals: np.ndarray, exact: np.ndarray) -> tuple[float, float]:
    """(largest angle in degrees, largest intensity error over LIGHTS) of normals vs exact."""
    cos = np.clip(np.einsum("ij,ij->i", normals, exact), -1.0, 1.0)
    angle = float(np.degrees(np.arccos(cos)).max())
    worst = 0.0
    for light in LIGHTS:
        p = LightingParams(light_dir=tuple(light))
        worst = max(worst, float(np.abs(shade(points, normals, EYE, p)
                                        - shade(points, exact, EYE, p)).max()))
    return angle, worst


def _superquadric_rows(g: float, resolution: int) -> list[list]:
    shape = build("superquadric", resolution, g=g)
    mesh = shape.primary
    exact = superquadric_normals(mesh.vertices, g)
    rows = []
    # a fresh mesh per call: a mesh keeps the normals it computed once
    for method, fn in (("averaged", lambda: mesh_normals(Mesh4(mesh.vertices, mesh.cells))),
                       ("lit_part", lambda: lit_part(shape, "solid")[1])):
        t = best_of(fn)
        rows.append([f"superquadric g={g:g}", resolution, method, t * 1e3,
                     *_errors(mesh.vertices, fn(), exact)])
    return rows


def _tesseract_rows(resolution: int) -> list[list]:
    shape = build("tesseract", resolution)
    mesh = shape.primary
    # per corner of each tetrahedron: its cube's outward axis, the coordinate at +-1 that all
    # four corners share
    p = mesh.vertices[mesh.cells]
    on = np.all(np.abs(np.abs(p) - 1.0) < 1e-12, axis=1) & np.all(p == p[:, :1], axis=1)
    axis = np.argmax(on, axis=1)
    cube = np.zeros((len(p), 4))
    cube[np.arange(len(p)), axis] = np.sign(p[np.arange(len(p)), 0, axis])
    exact = np.repeat(cube, 4, axis=0)
    points = p.reshape(-1, 4)
    rows = []
    t = best_of(lambda: mesh_normals(Mesh4(mesh.vertices, mesh.cells)))
    averaged = mesh_normals(Mesh4(mesh.vertices, mesh.cells))[mesh.cells].reshape(-1, 4)
    rows.append(["tesseract", resolution, "averaged", t * 1e3,
                 *_errors(points, averaged, exact)])
    t = best_of(lambda: lit_part(shape, "solid"))
    lit, normals = lit_part(shape, "solid")  # split per cube: each corner its cube's normal
    rows.append(["tesseract", resolution, "lit_part", t * 1e3,
                 *_errors(lit.vertices[lit.cells].reshape(-1, 4),
                          normals[lit.cells].reshape(-1, 4), np.repeat(cube, 4, axis=0))])
    return rows


def run(quick: bool) -> None:
    """Write bench/results/normals.{json,md}."""
    rows = []
    for g in (3.0, 10.0):
        rows += _superquadric_rows(g, 6 if quick else 12)
    rows += _tesseract_rows(1) + ([] if quick else _tesseract_rows(4))
    write_results(
        "normals", ["case", "resolution", "normals", "ms", "max angle deg", "max intensity err"],
        rows, title="4D light's normals: averaged against exact (lit_part)",
        notes=["angle and intensity error against the exact normal at each corner of each "
               "tetrahedron (superquadric: its normalised gradient; tesseract: its cube's "
               "axis); intensity: Eq. 3 + Eq. 6, I0 = I1 = 1, k = 32, 16 random directional "
               "lights, eye (0, 0, 0, 4)", "ms: best of 3, numpy, one core"])
