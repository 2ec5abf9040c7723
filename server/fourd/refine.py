"""Moving section vertices onto the exact object: for smooth objects given implicitly
(F(p) = 0, gradient pointing outward), a root search inside the slicing hyperplane.

A slice's vertices start O(h^2) from the object (linear interpolation along a cut edge), so a
few cheap steps suffice: one within-hyperplane gradient at the start fixes a search line, then
each step along it costs one evaluation of F (a Newton step, then a quadratic fitted to F(0),
F'(0) and the last value, which is exact for the 3-sphere, then secant steps), stopping once
every vertex is within `tol` of F = 0. The exact normals take one more gradient, at the final
points. Gradients are analytic where the implicit offers them (3-sphere, superquadric) and
forward differences along the hyperplane's three frame vectors otherwise (the graph of a
field): four evaluations of the field stacked into one call.

Cost is proportional to the section's vertices, not to the mesh. Topology, winding and scalars
are kept; normals become the exact ones (the gradient within the hyperplane). What remains is
the chord error of flat triangles between exact vertices. Where the gradient within the
hyperplane vanishes (a singular point, or a section tangent to the object), or is so small
that the first step would leave the section's bounding box, a vertex is not moved.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from server.fourd.mesh import Mesh3

# F(points (N, 4)) -> (values (N,), outward gradients (N, 4)), zero on the object
Implicit = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

_TINY = 1e-24  # a squared gradient below this is "zero": no step (no division by ~0)
_FD = float(np.sqrt(np.finfo(np.float64).eps))  # forward-difference step, relative
_STACK = 8192  # points per stacked evaluation of a field (its temporaries: 64 KiB each)
_SLOPES_MAX = _STACK // 4  # vertices up to which every step takes a gradient too


class ImplicitFunction:
    """An implicit object F(p) = 0 with an outward gradient; refine_section asks for F alone
    where a step needs only that. Points come coordinate-major, (4, ...) (rows x, y, z, w:
    every operation then runs along contiguous rows), or as (N, 4) through the call."""

    analytic = True  # False: no gradient of its own (refine takes finite differences)

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        """F at coordinate-major points (4, ...)."""
        raise NotImplementedError

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """F (N,) and its gradient (4, N) at coordinate-major points (4, N)."""
        raise NotImplementedError

    def __call__(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """F (N,) and its gradient (N, 4) at points (N, 4)."""
        value, grad = self.value_and_gradient_t(np.ascontiguousarray(np.asarray(p, float).T))
        return value, np.ascontiguousarray(grad.T)


class _Sphere(ImplicitFunction):
    def __init__(self, radius: float) -> None:
        self.r2 = float(radius) ** 2

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return pt[0] * pt[0] + pt[1] * pt[1] + pt[2] * pt[2] + pt[3] * pt[3] - self.r2

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.value_t(pt), 2 * pt


class _Superquadric(ImplicitFunction):
    def __init__(self, g: float, r: float) -> None:
        self.g, self.r = float(g), float(r)

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return np.sum(np.abs(pt) ** self.g, axis=0) - self.r

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = np.abs(pt)
        power = a ** (self.g - 1)  # the value from it too: one power, not two
        return np.sum(power * a, axis=0) - self.r, self.g * np.copysign(power, pt)


class _Graph(ImplicitFunction):
    analytic = False

    def __init__(self, field: Callable[..., np.ndarray], h: float) -> None:
        self.field, self.h = field, h

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return pt[3] - np.real(self.field(pt[0], pt[1], pt[2]))

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # central differences of step h in x, y, z, all six evaluations in one call: the full
        # 4D gradient for callers (refine_section takes forward differences in the hyperplane)
        h = self.h
        shifted = np.repeat(pt[:3, None], 7, axis=1)  # (3, 7, N)
        for axis in range(3):
            shifted[axis, 1 + 2 * axis] += h
            shifted[axis, 2 + 2 * axis] -= h
        f = np.real(self.field(shifted[0], shifted[1], shifted[2]))
        grad = np.empty_like(pt)
        for axis in range(3):
            grad[axis] = (f[2 + 2 * axis] - f[1 + 2 * axis]) / (2 * h)
        grad[3] = 1.0
        return pt[3] - f[0], grad


class _GaussianGraph(ImplicitFunction):
    """w - exp(-(x^2 + y^2 + z^2)), with its gradient in closed form (one exp per point)."""

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return pt[3] - np.exp(-(pt[0] * pt[0] + pt[1] * pt[1] + pt[2] * pt[2]))

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = np.exp(-(pt[0] * pt[0] + pt[1] * pt[1] + pt[2] * pt[2]))
        grad = np.empty_like(pt)
        np.multiply(pt[:3], 2.0 * e, out=grad[:3])
        grad[3] = 1.0
        return pt[3] - e, grad


def gaussian_graph_implicit() -> ImplicitFunction:
    """w - exp(-|x|^2), the default Gaussian graph, with an analytic gradient."""
    return _GaussianGraph()


def sphere_implicit(radius: float) -> ImplicitFunction:
    """|p|^2 - r^2."""
    return _Sphere(radius)


def superquadric_implicit(g: float, r: float) -> ImplicitFunction:
    """sum |p_i|^g - r."""
    return _Superquadric(g, r)


def graph_implicit(field: Callable[..., np.ndarray], h: float = 1e-6) -> ImplicitFunction:
    """w - f(x, y, z) (outward for an upward-facing graph: within a slice w = c it points away
    from the region f > c); its full gradient by central differences of step h, refinement by
    forward differences within the hyperplane."""
    return _Graph(field, h)


class _FlatTorusTube(ImplicitFunction):
    """hypot(|(x, y)| - r1, |(z, w)| - r2) - r: the distance to the flat torus, less the tube's
    radius (smooth off the torus and the two planes, far from a tube thinner than r1, r2)."""

    def __init__(self, r1: float, r2: float, radius: float) -> None:
        self.r1, self.r2, self.radius = float(r1), float(r2), float(radius)

    def _parts(self, pt: np.ndarray) -> tuple[np.ndarray, ...]:
        rho1, rho2 = np.hypot(pt[0], pt[1]), np.hypot(pt[2], pt[3])
        gap1, gap2 = rho1 - self.r1, rho2 - self.r2
        return rho1, rho2, gap1, gap2, np.hypot(gap1, gap2)

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return self._parts(pt)[4] - self.radius

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rho1, rho2, gap1, gap2, dist = self._parts(pt)
        safe = np.where(dist > 0, dist, 1.0)  # no gradient on the torus itself: zero there
        c1 = gap1 / (safe * np.where(rho1 > 0, rho1, 1.0))
        c2 = gap2 / (safe * np.where(rho2 > 0, rho2, 1.0))
        return dist - self.radius, np.stack([c1 * pt[0], c1 * pt[1], c2 * pt[2], c2 * pt[3]])


class _Moved(ImplicitFunction):
    """F(A^-1 p): an implicit object moved by the affine map A (its gradient A^-T grad F)."""

    def __init__(self, inner: ImplicitFunction, linear: np.ndarray, offset: np.ndarray
                 ) -> None:
        self.inner, self.analytic = inner, inner.analytic
        self.back = np.linalg.inv(np.asarray(linear, dtype=np.float64))
        self.shift = self.back @ np.asarray(offset, dtype=np.float64)

    def _inner_points(self, pt: np.ndarray) -> np.ndarray:
        flat = pt.reshape(4, -1)
        return (self.back @ flat - self.shift[:, None]).reshape(pt.shape)

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return self.inner.value_t(self._inner_points(pt))

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value, grad = self.inner.value_and_gradient_t(self._inner_points(pt))
        return value, self.back.T @ grad


def flat_torus_tube_implicit(r1: float, r2: float, radius: float) -> ImplicitFunction:
    """The tube of the given radius about the flat torus (r1 cos u, r1 sin u, r2 cos v,
    r2 sin v): its distance to the torus less the radius, with an analytic gradient."""
    return _FlatTorusTube(r1, r2, radius)


def moved_implicit(implicit: Implicit, linear: np.ndarray, offset: np.ndarray
                   ) -> ImplicitFunction:
    """`implicit` moved by p -> linear @ p + offset (the object rotated, scaled, moved)."""
    fn = implicit if isinstance(implicit, ImplicitFunction) else _Callable(implicit)
    return _Moved(fn, linear, offset)


class _Callable(ImplicitFunction):
    """Any p (N, 4) -> (F, gradient (N, 4)) seen coordinate-major."""

    def __init__(self, fn: Implicit) -> None:
        self.fn = fn

    def value_t(self, pt: np.ndarray) -> np.ndarray:
        return self.value_and_gradient_t(pt)[0]

    def value_and_gradient_t(self, pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        value, grad = self.fn(np.ascontiguousarray(pt.T))
        return np.asarray(value, float), np.asarray(grad, float).T


def _gradient_in(implicit: ImplicitFunction, pt: np.ndarray, frame: np.ndarray,
                 value: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(F, the gradient of F within the hyperplane (4, N)) at coordinate-major points (4, N).

    `value`: F there when already known (a finite-difference gradient then costs three
    evaluations, not four)."""
    if implicit.analytic:
        n = frame[3]
        f, g = implicit.value_and_gradient_t(pt)
        return f, g - np.outer(n, n @ g)
    f3 = frame[:3]
    step = _FD * max(1.0, float(np.abs(pt).max()))
    # forward differences along e1, e2, e3 (and F itself unless known), stacked into one call
    # of (4, k, N) points (x, y, z, w rows of k shifted copies): the field's per-call cost is
    # paid once; in chunks of vertices, so its temporaries stay small (fresh large arrays
    # cost a page fault per page)
    offsets = step * f3.T
    if value is None:
        offsets = np.concatenate([np.zeros((4, 1)), offsets], axis=1)
    k, n_pts = offsets.shape[1], pt.shape[1]
    values = np.empty((k, n_pts))
    for c0 in range(0, n_pts, _STACK // k):
        part = pt[:, None, c0:c0 + _STACK // k]
        values[:, c0:c0 + part.shape[2]] = implicit.value_t(part + offsets[:, :, None])
    if value is None:
        value, values = values[0], values[1:]
    values -= value
    values /= step  # (3, N): the derivatives along e1, e2, e3
    return value, f3.T @ values


def _quadratic_step(t0: np.ndarray, f0: np.ndarray, d0: np.ndarray, t1: np.ndarray,
                    f1: np.ndarray) -> np.ndarray:
    """The root next to t0 of the quadratic with value f0 and slope d0 at t0 and value f1 at
    t1 (exact where F is quadratic along the line: the 3-sphere), or t0 where it is not
    finite (no root, coincident points)."""
    u = t1 - t0
    a = f1 - f0
    a -= d0 * u
    a /= u * u
    root = d0 * d0 - 4 * a * f0
    np.sqrt(root, out=root)
    np.copysign(root, d0, out=root)
    root += d0
    step = f0 / root
    step *= 2  # the stable form of the near root: no cancellation
    out = t0 - step
    return np.where(np.isfinite(out), out, t0)


def refine_section(section: Mesh3, implicit: Implicit, frame: np.ndarray, depth: float,
                   steps: int = 3, *, tol: float = 1e-10, normals: bool = True) -> Mesh3:
    """Section vertices (frame coordinates, hyperplane n . x = depth) moved onto F = 0.

    Each vertex moves along the line of its within-hyperplane gradient, at most `steps` steps
    of one evaluation of F each, fewer once every vertex's |F| / |grad F| (its distance to
    F = 0, to first order) is at most `tol` (object units). `implicit`: an ImplicitFunction or
    any callable p (N, 4) -> (F, grad F (N, 4)). Cells, scalars and name are kept. With
    `normals`, triangles get the exact unit normals within the hyperplane (zero where the
    gradient vanishes); without, the section's own normals are kept.
    """
    if not len(section.vertices) or section.cell_size < 2:
        return section
    fn = implicit if isinstance(implicit, ImplicitFunction) else _Callable(implicit)
    frame = np.asarray(frame, dtype=np.float64)
    f3, n = frame[:3], frame[3]
    pt0 = f3.T @ section.vertices.T
    pt0 += (depth * n)[:, None]
    n_pts = pt0.shape[1]
    want_normals = normals and section.cell_size == 3
    if fn.analytic:
        def value_grad(pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return fn.value_and_gradient_t(pt)  # the full gradient: its slope along an
            # in-plane line is the same, and the normals drop its normal part
        f0, g = value_grad(pt0)
        g = g - np.outer(n, n @ g)
        slopes = True
    else:
        step = _FD * max(1.0, float(np.abs(pt0).max()))
        offsets = np.zeros((4, 4))
        offsets[:, 1:] = step * f3.T
        back = f3.T / step

        def value_grad(pt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # F and forward differences along e1, e2, e3 in one stacked call of the field
            values = fn.value_t(pt[:, None] + offsets[:, :, None])
            return values[0], back @ (values[1:] - values[0])
        # few vertices: the field's per-call cost rules, so every step takes the gradient in
        # the same call as the value (a better step, and the final one gives the normals);
        # many: value-only steps, and one more gradient at the end
        slopes = n_pts <= _SLOPES_MAX
        f0, g = value_grad(pt0) if slopes else _gradient_in(fn, pt0, frame, None)
    s = np.einsum("ij,ij->j", g, g)  # F(pt0 - t g) has slope -s at t = 0
    # a zero gradient, or one so small (a finite difference's rounding) that the first step
    # would leave the section's box: a singular point, left where it is
    reach = float(np.ptp(section.vertices, axis=0).max())
    still = (s <= _TINY) | (f0 * f0 > s * reach * reach)
    if still.any():  # a singular point: no direction to move in, so it stays where it is
        g[:, still] = 0.0
        s[still] = 1.0
    inv_len = 1.0 / np.sqrt(s)
    if still.any():
        inv_len[still] = 0.0  # never counted as unconverged
    # the line search keeps (t, F) at the last two points and the slope along the line at
    # the last one (-grad F . g) where it comes with the value, else at t = 0 only
    t_a, f_a, d_t = np.zeros(n_pts), f0, -s
    t = f0 / s  # a Newton step first
    f_t, pt, g_t = f0, pt0, None
    with np.errstate(all="ignore"):  # guarded: a step that is not finite is not taken
        for k in range(max(0, int(steps))):
            if k:
                if slopes:
                    t_next = _quadratic_step(t, f_t, d_t, t_a, f_a)
                elif k == 1:  # through F(0), its slope and F(t1)
                    t_next = _quadratic_step(t_a, f_a, d_t, t, f_t)
                else:  # secant
                    t_next = t - f_t * (t - t_a) / (f_t - f_a)
                    t_next = np.where(np.isfinite(t_next), t_next, t)
                t_a, f_a, t = t, f_t, t_next
            pt = pt0 - t * g
            if slopes:
                f_t, g_t = value_grad(pt)
            else:
                f_t = fn.value_t(pt)
            if not np.isfinite(f_t.sum()):  # outside the field's domain: back a step
                bad = ~np.isfinite(f_t)
                t = np.where(bad, t_a, t)
                pt = pt0 - t * g
                f_t = np.where(bad, f_a, f_t)
                if slopes:
                    g_t = value_grad(pt)[1]
            if slopes:
                d_t = -np.einsum("ij,ij->j", g_t, g)
            if float(np.max(np.abs(f_t) * inv_len)) <= tol:
                break
    vertices = pt.T @ f3.T
    out_normals = section.normals
    if want_normals:
        n3 = f3 @ (g_t if g_t is not None else _gradient_in(fn, pt, frame, f_t)[1])
        length = np.sqrt(np.einsum("ij,ij->j", n3, n3))
        length[length == 0] = 1.0
        out_normals = np.ascontiguousarray((n3 / length).T)
        if still.any():
            out_normals[still] = 0.0  # no direction there
    return Mesh3.trusted(vertices, section.cells, section.scalars, out_normals, section.name)
