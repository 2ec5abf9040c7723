"""Object registry: name -> builder with typed parameters, and level-of-detail by error bound.

`build(name, resolution=None, **params)` builds one object; `resolution_for_error(name,
max_error)` is the one level-of-detail search: the coarsest resolution whose stated geometric
error (`Shape.error`, in object units) is at most `max_error`, within a finest resolution
(`finest_within` turns a cell budget into one, `build_within` holds a mesh to it);
`build_for_error` builds it; `error_at(name,
resolution)` is that error (cached; built, and kept a while in `build_cached`, where the shape
states no cheaper `error_of`). `name` may also be `file:PATH` (Geomview 4OFF / nOFF, Stella
4OFF; see `readers`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

from server.fourd.mesh import GeometryError
from server.fourd.shapes.base import Shape


@dataclass(frozen=True)
class ShapeSpec:
    """One registered object: its builder, parameters with defaults, and resolution range."""

    name: str
    builder: Callable[..., Shape]
    params: dict = field(default_factory=dict)
    smooth: bool = True
    min_resolution: int = 1
    max_resolution: int = 64
    order: float = 2.0  # error ~ resolution^-order, for the first guess of build_for_error
    help: str = ""
    # (resolution, **all params) -> the stated error without building the whole object (the
    # tubes: their surface's error plus the circle's chord error); None: build and read it
    error_of: Callable[..., float] | None = None


def _specs() -> dict[str, ShapeSpec]:
    from server.fourd.shapes.complex_graph import build_complex
    from server.fourd.shapes.flat_torus import build_flat_torus, flat_torus_error_of
    from server.fourd.shapes.gaussian import DEFAULT_FIELD, build_gaussian, gaussian_error_of
    from server.fourd.shapes.hypersphere import build_3sphere
    from server.fourd.shapes.knotted_sphere import build_knotted_sphere
    from server.fourd.shapes.steiner import build_steiner
    from server.fourd.shapes.superquadric import build_superquadric
    from server.fourd.shapes.tesseract import build_tesseract
    from server.fourd.shapes.timeseries import build_timeseries
    from server.fourd.shapes.tube import tube_error_of

    specs = [
        ShapeSpec("tesseract", build_tesseract, {"size": 2.0}, smooth=False, max_resolution=64,
                  help="[-1, 1]^4: 8 cubic cells as tetrahedra, 24 squares, 32 edges"),
        ShapeSpec("3-sphere", build_3sphere, {"radius": 1.0}, min_resolution=1,
                  help="S^3 of the given radius, 48 n^3 near-uniform tetrahedra"),
        ShapeSpec("superquadric", build_superquadric, {"g": 4.0, "r": 1.0},
                  help="|x|^g + |y|^g + |z|^g + |w|^g = r (g = 2: 3-sphere; large: tesseract)"),
        ShapeSpec("gaussian", build_gaussian, {"f": DEFAULT_FIELD, "extent": 2.0},
                  max_resolution=128, help="graph w = f(x, y, z) over [-extent, extent]^3",
                  error_of=gaussian_error_of),
        ShapeSpec("complex", build_complex, {"f": "1/z", "cut": 4.0, "extent": 2.0},
                  min_resolution=2, max_resolution=2048,
                  help="graph (z, w) = f(x + iy), cut where |f| > cut"),
        ShapeSpec("timeseries", build_timeseries, {"frames": 24, "duration": 2.0, "files": ""},
                  smooth=False, help="3D time series, time as w: walking figure or OBJ files"),
        ShapeSpec("steiner", build_steiner, {"scale": 1.0, "radius": 0.05, "segments": 0},
                  min_resolution=4, max_resolution=1024,
                  help="Steiner surface (projective plane in 4D) as a tube of the given radius "
                       "(radius=0: the bare surface)",
                  error_of=tube_error_of(build_steiner)),
        ShapeSpec("flat-torus", build_flat_torus,
                  {"r1": 1.0, "r2": 1.0, "radius": 0.1, "segments": 0}, min_resolution=3,
                  max_resolution=2048,
                  help="flat torus (r1 cos u, r1 sin u, r2 cos v, r2 sin v) as a tube of the "
                       "given radius (radius=0: the bare surface)",
                  error_of=flat_torus_error_of),
        ShapeSpec("knotted-sphere", build_knotted_sphere,
                  {"scale": 1.0, "radius": 0.04, "segments": 0}, min_resolution=4,
                  max_resolution=1024,
                  help="spun trefoil, a knotted 2-sphere in 4D, as a tube of the given radius "
                       "(radius=0: the bare surface)",
                  error_of=tube_error_of(build_knotted_sphere)),
    ]
    return {s.name: s for s in specs}


SPECS: dict[str, ShapeSpec] = _specs()


def names() -> list[str]:
    """Registered object names (plus 'file:PATH' for mesh files)."""
    return list(SPECS)


def _spec(name: str) -> ShapeSpec:
    try:
        return SPECS[name]
    except KeyError:
        raise GeometryError(f"unknown object {name!r}; known: {', '.join(SPECS)}, file:PATH"
                            ) from None


def parse_params(name: str, params: dict) -> dict:
    """Parameters checked against the object's own, strings converted to the default's type."""
    if name.startswith("file:"):
        return dict(params)
    spec = _spec(name)
    out = {}
    for key, value in params.items():
        if key not in spec.params:
            known = ", ".join(spec.params) or "none"
            raise GeometryError(f"object {name!r} has no parameter {key!r}; it takes: {known}")
        default = spec.params[key]
        if isinstance(value, str) and not isinstance(default, str):
            try:
                value = type(default)(value) if default is not None else value
            except ValueError as exc:
                raise GeometryError(f"parameter {key}={value!r} of {name!r} must be a "
                                    f"{type(default).__name__}") from exc
        out[key] = value
    return out


def build(name: str, resolution: int | None = None, **params: object) -> Shape:
    """Build an object by name at a resolution (None: its default)."""
    if name.startswith("file:"):
        from server.fourd.readers import read_shape

        return read_shape(name[len("file:"):])
    spec = _spec(name)
    return spec.builder(resolution, **parse_params(name, params))


def _frozen(name: str, params: dict) -> tuple:
    return tuple(sorted(parse_params(name, params).items()))


@lru_cache(maxsize=4)
def _built(name: str, resolution: int | None, frozen: tuple) -> Shape:
    return build(name, resolution, **dict(frozen))


def build_cached(name: str, resolution: int | None = None, **params: object) -> Shape:
    """`build`, keeping the four newest shapes: a level-of-detail search reads the error of the
    mesh it then shows, and a view that comes back shows a mesh built before."""
    if name.startswith("file:"):
        return build(name)
    return _built(name, resolution, _frozen(name, params))


@lru_cache(maxsize=256)
def _error_cached(name: str, resolution: int, frozen: tuple) -> float:
    spec = SPECS.get(name)
    if spec is not None and spec.error_of is not None:
        return spec.error_of(resolution, **{**spec.params, **dict(frozen)})
    return _built(name, resolution, frozen).error


def error_at(name: str, resolution: int, **params: object) -> float:
    """The stated geometric error of `name` at `resolution` (cached per parameters)."""
    return _error_cached(name, int(resolution), _frozen(name, params))


@lru_cache(maxsize=64)
def _reference(name: str, frozen: tuple) -> tuple[int, int, float]:
    """(default resolution, its cells, its stated error): the yardstick the search and the cell
    budget extrapolate from."""
    shape = _built(name, None, frozen)
    return max(shape.resolution, 1), max(shape.cells, 1), shape.error


@lru_cache(maxsize=64)
def _cell_exponent(name: str, frozen: tuple) -> float:
    """d in cells ~ resolution^d, measured between the default resolution and half of it: 3 for
    a volume, 2 for a surface or a tube (a mesh of it, with the circle's segments fixed)."""
    n0, cells0, _ = _reference(name, frozen)
    n1 = max(_spec(name).min_resolution, n0 // 2)
    if n1 >= n0:
        return 3.0
    cells1 = max(build(name, n1, **dict(frozen)).cells, 1)  # once: not one of the kept shapes
    return min(max(math.log(cells0 / cells1) / math.log(n0 / n1), 1.0), 4.0)


def finest_within(name: str, max_cells: int, **params: object) -> int:
    """The finest resolution of about `max_cells` cells, extrapolated from the default
    resolution's count as n^d (d measured: `_cell_exponent`); `build_within` holds a mesh to
    the count itself."""
    spec = _spec(name)
    frozen = _frozen(name, params)
    n0, cells0, _ = _reference(name, frozen)
    n = int(n0 * (max(max_cells, 1) / cells0) ** (1.0 / _cell_exponent(name, frozen)))
    return max(spec.min_resolution, min(spec.max_resolution, n))


def build_within(name: str, resolution: int, max_cells: int, **params: object) -> Shape:
    """`build_cached` at `resolution`, or at the finest coarser one whose mesh has at most
    `max_cells` cells where it has more: a cell budget is a promise to the displays, and
    `finest_within` only extrapolates (a mesh at the smallest resolution is what it is)."""
    spec = _spec(name)
    exponent = _cell_exponent(name, _frozen(name, params))
    shape = build_cached(name, resolution, **params)
    while shape.cells > max_cells and resolution > spec.min_resolution:
        shrink = (max(max_cells, 1) / shape.cells) ** (1.0 / exponent)
        resolution = max(spec.min_resolution, min(resolution - 1, int(resolution * shrink)))
        shape = build_cached(name, resolution, **params)
    return shape


def resolution_for_error(name: str, max_error: float, *, finest: int | None = None,
                         **params: object) -> int:
    """The coarsest resolution whose stated error is <= max_error, up to `finest` (default: the
    object's finest); `finest` itself when none is.

    The first guess extrapolates the default resolution's error (error ~ n^-order); the search
    then gallops from it and bisects on the (monotone) stated error, so a good guess costs two
    reads of the error, and a poor one a few more.
    """
    _check_error(max_error)
    spec = _spec(name)
    lo_limit = spec.min_resolution
    hi_limit = spec.max_resolution if finest is None else max(lo_limit, min(finest,
                                                                           spec.max_resolution))
    if not spec.smooth:
        return lo_limit
    n0, _, error0 = _reference(name, _frozen(name, params))
    if error0 <= 0:
        return lo_limit
    # an infinite error (a mesh cell spanning a pole) gives no guess: start at the default
    guess = math.ceil(n0 * (error0 / max_error) ** (1.0 / spec.order)) \
        if math.isfinite(error0) else n0
    n = max(lo_limit, min(hi_limit, guess))

    def ok(resolution: int) -> bool:
        return error_at(name, resolution, **params) <= max_error

    step = 1
    if ok(n):  # gallop down to a resolution above the bound (or below the range)
        hi, lo = n, n - 1
        while lo >= lo_limit and ok(lo):
            hi, step = lo, step * 2
            lo = max(hi - step, lo_limit - 1)
    else:  # gallop up to one under the bound
        lo, hi = n, n + 1
        while hi <= hi_limit and not ok(hi):
            lo, step = hi, step * 2
            hi = lo + step
        if hi > hi_limit:
            if lo == hi_limit or not ok(hi_limit):
                return hi_limit
            hi = hi_limit
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _check_error(max_error: object) -> None:
    if not (isinstance(max_error, (int, float)) and math.isfinite(max_error) and max_error > 0):
        raise GeometryError(f"max_error must be a finite positive number, got {max_error!r}")


def build_for_error(name: str, max_error: float, **params: object) -> Shape:
    """The coarsest mesh whose stated error is <= max_error (GeometryError if out of reach)."""
    _check_error(max_error)
    if name.startswith("file:"):
        return build(name)
    n = resolution_for_error(name, max_error, **params)
    if _spec(name).smooth and error_at(name, n, **params) > max_error:
        raise GeometryError(f"{name}: error {error_at(name, n, **params):.3g} at the finest "
                            f"resolution {n} is still above {max_error:.3g}")
    return build_cached(name, n, **params)
