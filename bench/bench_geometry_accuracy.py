"""Speed against accuracy: resolution vs geometric error vs ms per slice and per projection."""


from __future__ import annotations

import math

import numpy as np

from bench.results import results_dir, write_results
from bench.timing import best_of
from server.fourd.projection import project
from server.fourd.shapes import build
from server.fourd.shapes.expressions import compile_expression
from server.fourd.shapes.knotted_sphere import knot_arc, knot_arc_tangent
from server.fourd.shapes.steiner import steiner_point, steiner_tangents
from server.fourd.slicing import slice_hyperplane, slice_index
from server.fourd.transforms import frame_from_normal
from server.fourd.view import View4

NORMAL = np.array([0.3, 0.1, 0.5, 1.0]) / np.linalg.norm([0.3, 0.1, 0.5, 1.0])
DEPTH = 0.3


def measured_error(name: str, shape, section) -> float:
    """Largest distance of the section's points from the exact object (closed forms)."""
    if name == "gaussian":
        rho = np.linalg.norm(section.vertices, axis=1)
        return float(np.abs(rho - math.sqrt(-math.log(0.5))).max())
    p4 = section.vertices @ frame_from_normal(NORMAL)[:3] + DEPTH * NORMAL
    if name == "3-sphere":
        return float(np.abs(np.linalg.norm(p4, axis=1) - 1.0).max())
    # the distance, not the radial gap (which exceeds it where the surface is oblique to rays)
    return float(superquadric_distance(p4, shape.params["g"], shape.params["r"]).max())


def mesh_points(mesh, per_cell: int = 3) -> np.ndarray:
    """Vertices, edge midpoints, centroids and random barycentric points of every cell."""
    c = mesh.vertices[mesh.cells]
    k = c.shape[1]
    w = np.random.default_rng(7).dirichlet(np.ones(k), size=(len(c), per_cell))
    mids = [(c[:, a] + c[:, b]) / 2 for a in range(k) for b in range(a + 1, k)]
    return np.concatenate([mesh.vertices, c.mean(axis=1), *mids,
                           np.einsum("tsk,tkd->tsd", w, c).reshape(-1, c.shape[2])])


def superquadric_distance(q: np.ndarray, g: float, r: float, steps: int = 40) -> np.ndarray:
    """Distance (from above) of points inside the superquadric to it: the nearest boundary
    point visited by s <- ray projection of (q + |q - s| n(s))."""
    def onto(p: np.ndarray) -> np.ndarray:
        return p * (r / np.sum(np.abs(p) ** g, axis=1, keepdims=True)) ** (1.0 / g)

    s = onto(q)
    best = np.linalg.norm(s - q, axis=1)
    for _ in range(steps):
        grad = np.sign(s) * np.abs(s) ** (g - 1)
        s = onto(q + best[:, None] * grad / np.linalg.norm(grad, axis=1, keepdims=True))
        best = np.minimum(best, np.linalg.norm(s - q, axis=1))
    return best


def knotted_sphere_distance(p: np.ndarray, scale: float, radius: float) -> float:
    """Largest distance of points to the knotted sphere (radius 0) or its tube: the nearest
    point of a spun surface lies at the point's own spin angle, so the distance to the surface
    is that of (a, b, |(z, w)|) to the arc (from above: the nearest of 8001 points along it,
    then three Gauss-Newton steps along the arc), and to the tube |that - radius| (its radius
    below the reach)."""
    from scipy.spatial import cKDTree

    k = scale / 4.0
    s = np.linspace(0.0, 1.0, 8001)
    samples = cKDTree(knot_arc(s))
    worst = 0.0
    for c0 in range(0, len(p), 1 << 18):  # bounded temporaries
        part = p[c0:c0 + (1 << 18)]
        q = np.stack([part[:, 0], part[:, 1], np.hypot(part[:, 2], part[:, 3])], axis=1) / k
        near = s[samples.query(q)[1]]
        lo, hi = np.maximum(near - s[1], 0.0), np.minimum(near + s[1], 1.0)
        best = np.linalg.norm(knot_arc(near) - q, axis=1)
        for _ in range(3):
            d = knot_arc_tangent(near)
            near = np.clip(near + np.einsum("ij,ij->i", q - knot_arc(near), d) /
                           np.einsum("ij,ij->i", d, d), lo, hi)
            best = np.minimum(best, np.linalg.norm(knot_arc(near) - q, axis=1))
        worst = max(worst, float(np.abs(k * best - radius).max()))
    return worst


def steiner_distance(p: np.ndarray, scale: float, radius: float) -> float:
    """Largest distance of points to the Steiner surface (radius 0) or its tube (from above
    for the surface and outside the tube: the nearest of 400 x 400 parameter samples, then six
    Gauss-Newton steps in (u, v), each at most 0.02; inside the tube, |that - radius| is at
    most the true distance)."""
    from scipy.spatial import cKDTree

    grid = np.linspace(0.0, np.pi, 400, endpoint=False)
    uu, vv = (g.ravel() for g in np.meshgrid(grid, grid, indexing="ij"))
    samples = cKDTree(steiner_point(uu, vv, scale))
    worst = 0.0
    for c0 in range(0, len(p), 1 << 17):  # bounded temporaries
        x = p[c0:c0 + (1 << 17)]
        i = samples.query(x)[1]
        u, v = uu[i], vv[i]
        best = np.linalg.norm(steiner_point(u, v, scale) - x, axis=1)
        for _ in range(6):
            jac = steiner_tangents(u, v, scale)  # (N, 2, 4); singular on the pole v = pi/2
            normal = np.einsum("nik,njk->nij", jac, jac) + 1e-12 * np.eye(2)
            rhs = np.einsum("nik,nk->ni", jac, x - steiner_point(u, v, scale))
            step = np.clip(np.linalg.solve(normal, rhs[..., None])[..., 0], -0.02, 0.02)
            u, v = u + step[:, 0], v + step[:, 1]
            best = np.minimum(best, np.linalg.norm(steiner_point(u, v, scale) - x, axis=1))
        worst = max(worst, float(np.abs(best - radius).max()))
    return worst


def measured_mesh_error(name: str, shape) -> float:
    """Largest distance of many mesh points from the exact object (closed forms; for graphs
    the vertical gap, which is at least the distance)."""
    if name == "3-sphere":
        return float(np.abs(np.linalg.norm(mesh_points(shape.primary), axis=1) - 1.0).max())
    if name == "superquadric":
        p = mesh_points(shape.primary, 2)
        return float(superquadric_distance(p, shape.params["g"], shape.params["r"]).max())
    if name == "gaussian":
        p = mesh_points(shape.primary)
        field = compile_expression(shape.params["f"], ("x", "y", "z"))
        return float(np.abs(p[:, 3] - field(p[:, 0], p[:, 1], p[:, 2])).max())
    if name == "complex":
        p = mesh_points(shape.primary, 8)
        fn = compile_expression(shape.params["f"], ("z",))
        return float(np.abs(fn(p[:, 0] + 1j * p[:, 1]) - (p[:, 2] + 1j * p[:, 3])).max())
    if name == "steiner":
        return steiner_distance(mesh_points(shape.primary, 1), shape.params["scale"],
                                shape.params["radius"])
    if name == "knotted-sphere":
        return knotted_sphere_distance(mesh_points(shape.primary, 2), shape.params["scale"],
                                       shape.params["radius"])
    # flat torus (r1 = r2 = 1) and its tube: distances to the two circles in closed form
    p = mesh_points(shape.primary, 2)
    d = np.hypot(np.hypot(p[:, 0], p[:, 1]) - 1.0, np.hypot(p[:, 2], p[:, 3]) - 1.0)
    return float(np.abs(d - shape.params["radius"]).max())


def error_bound_rows(quick: bool) -> list[list]:
    """Stated error, its kind and the measured mesh error per object and resolution."""
    plans = [("3-sphere", {}, (3, 8)), ("superquadric", {"g": 4.0}, (3, 8)),
             ("superquadric", {"g": 1.5}, (4, 8)), ("gaussian", {}, (8, 16) if quick else
                                                     (8, 16, 32)),
             # a user's field: bound by interval enclosures of its Hessian
             ("gaussian", {"f": "sin(2*x)*cos(y)*exp(-z^2)"}, (8, 16) if quick else (8, 16, 32)),
             ("complex", {}, (64, 256) if quick else (64, 256, 1024)),
             # a user's function with poles: bound by interval enclosures of f', f''
             ("complex", {"f": "tan(z)"}, (256, 512) if quick else (256, 512, 1024)),
             ("flat-torus", {"radius": 0.0}, (16, 64)), ("flat-torus", {"radius": 0.1}, (12, 32)),
             ("knotted-sphere", {"radius": 0.0}, (8, 32)),
             ("knotted-sphere", {"radius": 0.04}, (16, 64)),
             ("steiner", {"radius": 0.05}, (16, 64))]
    rows = []
    for name, params, resolutions in plans:
        for n in resolutions:
            shape = build(name, n, **params)
            measured = measured_mesh_error(name, shape)
            label = name + "".join(f" {k}={v:g}" if isinstance(v, float) else f" {k}={v}"
                                   for k, v in params.items())
            rows.append([label, n, shape.error, shape.error_kind, measured,
                         shape.error / measured])
    return rows


def run(quick: bool) -> None:
    """Measure, tabulate and chart."""
    write_results(
        "geometry_error_bounds",
        ["object", "resolution", "stated error", "kind", "measured mesh error",
         "stated / measured"],
        error_bound_rows(quick),
        title="Stated geometric error against the measured distance of mesh points",
        notes=["measured: largest distance from the exact object over vertices, edge midpoints, "
               "cell centroids and random barycentric points (graphs: the vertical gap, at "
               "least the distance; superquadric: distance from above, along a walk on the "
               "surface; knotted sphere: to points along the spun arc; Steiner: to points of "
               "the surface found by Gauss-Newton)",
               "bound: rigorous (measured <= stated must hold; a user's f: from interval "
               "enclosures of its second derivatives; the flat torus's tube: from the "
               "second derivatives of its parametrisation, cell by cell, component by "
               "component); estimate: sampled or first-order (the Steiner surface's and the "
               "knotted sphere's tubes: their surface's bound plus r (1 - cos(pi / k + "
               "turn / 2)), k circle samples, turn the normal plane's largest turn along a "
               "surface edge; the chord error alone, turn 0, under-stated the Steiner tube "
               "at 64)"])
    plans = {
        "3-sphere": ({}, (3, 6) if quick else (3, 6, 10, 16, 24)),
        "superquadric": ({"g": 4.0}, (3, 6) if quick else (3, 6, 10, 16, 24)),
        "gaussian": ({}, (8, 16) if quick else (8, 16, 24, 32, 48, 64)),
    }
    repeats = 3 if quick else 7
    view = View4(frame=frame_from_normal([0.2, -0.4, 0.3, 1.0]), eye_distance=4.0)
    rows = []
    series: dict[str, list[tuple[int, float, float, float]]] = {}
    for name, (params, resolutions) in plans.items():
        for n in resolutions:
            shape = build(name, n, **params)
            mesh = shape.primary
            slice_index(mesh)  # built once per mesh, as the server does
            if name == "gaussian":
                normal, depth = np.array([0.0, 0, 0, 1]), 0.5
            else:
                normal, depth = NORMAL, DEPTH
            section = slice_hyperplane(mesh, normal, depth)
            slice_ms = 1e3 * best_of(lambda m=mesh, a=normal, d=depth: slice_hyperplane(m, a, d),
                                     repeats)
            proj_ms = 1e3 * best_of(lambda m=mesh: project(m, view), repeats)
            err = measured_error(name, shape, section)
            rows.append([name, n, len(mesh.cells), shape.error, shape.error_kind, err,
                         slice_ms, proj_ms, len(section.cells)])
            series.setdefault(name, []).append((n, err, slice_ms, proj_ms))
    write_results(
        "geometry_accuracy",
        ["object", "resolution", "tetrahedra", "stated error", "kind", "measured slice error",
         "ms/slice", "ms/projection", "section triangles"],
        rows,
        title="Geometric error against time per slice and per projection",
        notes=["stated error: the registry's error for the mesh (bound = rigorous, estimate = "
               "sampled or first-order; see the error-bounds table)",
               "measured: largest distance of section points from the exact object "
               "(3-sphere, superquadric |x|^4+..=1: in 4D at depth 0.3 along (.3,.1,.5,1); "
               "Gaussian: radius error of the slice w = 0.5 against sqrt(ln 2))",
               "ms/slice with the per-mesh index already built; best of repeats"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for name, pts in series.items():
        res, err, sl, pr = zip(*pts, strict=True)
        for ax, ms in zip(axes, (sl, pr), strict=True):
            ax.loglog(ms, err, "o-", label=name)
            for n, x, y in zip(res, ms, err, strict=True):
                ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(3, 3),
                            fontsize=7)
    axes[0].set_xlabel("ms per slice")
    axes[1].set_xlabel("ms per projection")
    for ax in axes:
        ax.set_ylabel("max geometric error of the section")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle("hypercave fourd: accuracy against speed (labels: resolution)")
    fig.tight_layout()
    fig.savefig(results_dir() / "geometry_accuracy.png", dpi=110)
    plt.close(fig)
