"""Rigorous bounds on a formula's second derivatives over boxes: interval arithmetic carried
through the formula's syntax tree with first and second derivatives (a second-order jet whose
every entry is an interval), vectorised over many boxes (a mesh's cells, a grid's cubes).

It turns a user's formula into a stated error bound like the closed-form ones: with M >= the
largest spectral norm of the Hessian on a cell, the linear interpolant is within (1/2) M r^2 of
the function there (r: the cell's smallest enclosing radius; see `gaussian.gaussian_bound`).

Every operation widens its result outward by a few units in the last place (numpy's + - * /
and sqrt round correctly, its exp, log, sin... are within a few ulp), so the enclosures hold in
floating point too. Where the formula is not twice differentiable on a box (abs or a pole or a
branch point inside it, a domain error), that box's enclosure is NaN; a formula the arithmetic
does not cover at all (a complex constant in a real field, a function of z that is not
holomorphic) gives None. Enclosures are valid, not tight: a variable that occurs several times
widens them (the dependency problem).

For one complex variable z (the complex graph), the same is done with complex rectangles
(`Rect`: real and imaginary Intervals) carrying f, f' and f'': for a holomorphic f the second
derivative of the map (x, y) -> f along h is f'' h^2, so |f''| plays the Hessian's part.
"""

from __future__ import annotations

import ast
import math

import numpy as np

from server.fourd.shapes.expressions import evaluate

_EPS = np.finfo(np.float64).eps
_TINY = 1e-300


class Interval:
    """Arrays of lower and upper ends, broadcasting like numpy arrays (NaN ends: no bound)."""

    __slots__ = ("lo", "hi")

    def __init__(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.lo, self.hi = lo, hi

    @staticmethod
    def point(value: float | np.ndarray) -> Interval:
        """The exact value(s) as zero-width intervals."""
        value = np.asarray(value, dtype=np.float64)
        return Interval(value, value)

    def __add__(self, other: Interval) -> Interval:
        return _outward(self.lo + other.lo, self.hi + other.hi)

    def __sub__(self, other: Interval) -> Interval:
        return _outward(self.lo - other.hi, self.hi - other.lo)

    def __neg__(self) -> Interval:
        return Interval(-self.hi, -self.lo)

    def __mul__(self, other: Interval) -> Interval:
        if other.lo is other.hi:  # times exact numbers (a variable's gradient, a constant)
            a, b = self.lo * other.lo, self.hi * other.lo
            return _outward(np.minimum(a, b), np.maximum(a, b))
        if self.lo is self.hi:
            return other * self
        a, b = self.lo * other.lo, self.lo * other.hi
        c, d = self.hi * other.lo, self.hi * other.hi
        return _outward(np.minimum(np.minimum(a, b), np.minimum(c, d)),
                        np.maximum(np.maximum(a, b), np.maximum(c, d)))

    def scale(self, k: float) -> Interval:
        """k times the interval, for a float k."""
        lo, hi = self.lo * k, self.hi * k
        return _outward(lo, hi) if k >= 0 else _outward(hi, lo)

    def square(self) -> Interval:
        """x^2 (tighter than x * x: never below 0)."""
        a, b = self.lo * self.lo, self.hi * self.hi
        spans = (self.lo < 0) & (self.hi > 0)
        return _outward(np.where(spans, 0.0, np.minimum(a, b)), np.maximum(a, b))

    def reciprocal(self) -> Interval:
        """1 / x, NaN where the interval holds 0."""
        ok = (self.lo > 0) | (self.hi < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lo, hi = 1.0 / self.hi, 1.0 / self.lo
        return _outward(np.where(ok, lo, np.nan), np.where(ok, hi, np.nan))

    def magnitude(self) -> np.ndarray:
        """The largest |x| on the interval."""
        return np.maximum(np.abs(self.lo), np.abs(self.hi))


def _outward(lo: np.ndarray, hi: np.ndarray, ulps: float = 1.0) -> Interval:
    """[lo, hi] widened by `ulps` units in the last place (and a tiny absolute amount, for
    results that underflow)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    return Interval(lo - (ulps * _EPS * np.abs(lo) + _TINY),
                    hi + (ulps * _EPS * np.abs(hi) + _TINY))


def _monotone(fn, x: Interval, increasing: bool = True) -> Interval:
    """fn's image of x for a monotone fn computed within a few ulp."""
    a, b = fn(x.lo), fn(x.hi)
    return _outward(a, b, 8.0) if increasing else _outward(b, a, 8.0)


def _periodic(x: Interval, fn, peak: float) -> Interval:
    """sin or cos image of x: fn has maxima 1 at peak + 2 pi k and minima -1 half a period on."""
    a, b = fn(x.lo), fn(x.hi)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    turn = 2 * math.pi
    # a slightly widened search, so an extremum just outside counts (harmless: it only widens)
    x0, x1 = x.lo - 1e-12 * (1 + np.abs(x.lo)), x.hi + 1e-12 * (1 + np.abs(x.hi))
    has_max = np.ceil((x0 - peak) / turn) <= np.floor((x1 - peak) / turn)
    has_min = np.ceil((x0 - peak - math.pi) / turn) <= np.floor((x1 - peak - math.pi) / turn)
    out = _outward(np.where(has_min, -1.0, lo), np.where(has_max, 1.0, hi), 8.0)
    return Interval(np.maximum(out.lo, -1.0), np.minimum(out.hi, 1.0))


def _sin(x: Interval) -> Interval:
    return _periodic(x, np.sin, math.pi / 2)


def _cos(x: Interval) -> Interval:
    return _periodic(x, np.cos, 0.0)


def cos_sin(lo: np.ndarray, hi: np.ndarray) -> tuple[Interval, Interval]:
    """Enclosures (rounded outward) of cos t and sin t over the intervals [lo, hi] (arrays)."""
    t = Interval(np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64))
    return _cos(t), _sin(t)


def _cosh(x: Interval) -> Interval:
    a, b = np.cosh(x.lo), np.cosh(x.hi)
    spans = (x.lo < 0) & (x.hi > 0)
    return _outward(np.where(spans, 1.0, np.minimum(a, b)), np.maximum(a, b), 8.0)


def _nan_where(x: Interval, bad: np.ndarray) -> Interval:
    return Interval(np.where(bad, np.nan, x.lo), np.where(bad, np.nan, x.hi))


def _int_power(x: Interval, n: int) -> Interval:
    """x^n for an integer n (NaN where n < 0 and the interval holds 0)."""
    if n == 0:
        return Interval.point(np.ones_like(x.lo))
    if n < 0:
        return _int_power(x, -n).reciprocal()
    if n % 2 == 0:
        return _int_power(x.square(), n // 2)
    return _outward(x.lo ** n, x.hi ** n, 2.0 * n)  # odd: increasing


def _positive(x: Interval) -> Interval:
    """x where it lies in x > 0, NaN where it reaches 0 or below (log, sqrt, real powers)."""
    return _nan_where(x, x.lo <= 0)


def _real_power(x: Interval, c: float) -> Interval:
    """x^c for a non-integer c on x > 0 (NaN elsewhere)."""
    x = _positive(x)
    with np.errstate(invalid="ignore", divide="ignore"):
        a, b = np.power(x.lo, c), np.power(x.hi, c)
    return _outward(np.minimum(a, b), np.maximum(a, b), 8.0)


class _Taylor:
    """Enclosures of a function's value and first and second derivatives (parts that add,
    subtract and negate part by part; products and compositions are the subclasses')."""

    __slots__ = ("value", "d1", "d2")

    def __init__(self, value, d1, d2) -> None:
        self.value, self.d1, self.d2 = value, d1, d2

    def __add__(self, other):
        return type(self)(self.value + other.value, self.d1 + other.d1, self.d2 + other.d2)

    def __sub__(self, other):
        return type(self)(self.value - other.value, self.d1 - other.d1, self.d2 - other.d2)

    def __neg__(self):
        return type(self)(-self.value, -self.d1, -self.d2)


class Jet(_Taylor):
    """A function of d variables on a box: intervals holding its value, gradient (d, ...) and
    Hessian (d, d, ...) everywhere on the box."""

    __slots__ = ()

    @property
    def grad(self) -> Interval:
        """The gradient's enclosure (d, ...)."""
        return self.d1

    @property
    def hess(self) -> Interval:
        """The Hessian's enclosure (d, d, ...)."""
        return self.d2

    def chain(self, value: Interval, d1: Interval, d2: Interval) -> Jet:
        """phi(self), given phi's image `value` and its first and second derivatives' images
        d1, d2 on self.value: (phi u)'' = phi'(u) u'' + phi''(u) u' u'^T."""
        grad = _lift(d1, 1) * self.grad
        outer = _outer(self.grad, self.grad)
        return Jet(value, grad, _lift(d1, 2) * self.hess + _lift(d2, 2) * outer)

    def __mul__(self, other: Jet) -> Jet:
        u, v = self, other
        grad = _lift(u.value, 1) * v.grad + _lift(v.value, 1) * u.grad
        cross = _outer(u.grad, v.grad)
        hess = _lift(u.value, 2) * v.hess + _lift(v.value, 2) * u.hess + cross + \
            Interval(np.swapaxes(cross.lo, 0, 1), np.swapaxes(cross.hi, 0, 1))
        return Jet(u.value * v.value, grad, hess)


def _lift(x: Interval, dims: int) -> Interval:
    """A per-box interval broadcast against (d, ...) or (d, d, ...) entries."""
    index = (None,) * dims
    return Interval(np.asarray(x.lo)[index], np.asarray(x.hi)[index])


def _outer(a: Interval, b: Interval) -> Interval:
    """a_i b_j for gradients a, b (d, ...): (d, d, ...), the diagonal squared when a is b."""
    out = Interval(a.lo[:, None], a.hi[:, None]) * Interval(b.lo[None], b.hi[None])
    if a is b:
        sq = a.square()
        d = len(a.lo)
        out.lo[range(d), range(d)] = sq.lo
        out.hi[range(d), range(d)] = sq.hi
    return out


class Unsupported(Exception):
    """The formula uses what the interval arithmetic does not cover."""


def _unary(name: str, u: Jet) -> Jet:
    x = u.value
    if name == "exp":
        e = _monotone(np.exp, x)
        return u.chain(e, e, e)
    if name == "log":
        safe = _positive(x)
        with np.errstate(invalid="ignore", divide="ignore"):
            value = _monotone(np.log, safe)
        inv = safe.reciprocal()
        return u.chain(value, inv, -inv.square())
    if name == "sqrt":
        safe = _positive(x)
        with np.errstate(invalid="ignore"):
            s = _monotone(np.sqrt, safe)
        inv = s.reciprocal()
        return u.chain(s, inv.scale(0.5), (s * safe).reciprocal().scale(-0.25))
    if name == "sin":
        s, c = _sin(x), _cos(x)
        return u.chain(s, c, -s)
    if name == "cos":
        s, c = _sin(x), _cos(x)
        return u.chain(c, -s, -c)
    if name == "tan":
        # no pole (pi/2 + k pi) in the interval and less than a period wide
        k0 = np.floor((x.lo - math.pi / 2) / math.pi)
        k1 = np.floor((x.hi - math.pi / 2) / math.pi)
        bad = (k0 != k1) | (x.hi - x.lo >= math.pi)
        t = _nan_where(_monotone(np.tan, x), bad)
        sec2 = Interval.point(1.0) + t.square()
        return u.chain(t, sec2, (t * sec2).scale(2.0))
    if name == "sinh":
        s = _monotone(np.sinh, x)
        return u.chain(s, _cosh(x), s)
    if name == "cosh":
        c = _cosh(x)
        return u.chain(c, _monotone(np.sinh, x), c)
    if name == "tanh":
        t = _monotone(np.tanh, x)
        t = Interval(np.maximum(t.lo, -1.0), np.minimum(t.hi, 1.0))
        sech2 = Interval.point(1.0) - t.square()
        return u.chain(t, sech2, (t * sech2).scale(-2.0))
    if name == "arctan":
        q = (Interval.point(1.0) + x.square()).reciprocal()
        return u.chain(_monotone(np.arctan, x), q, (x * q.square()).scale(-2.0))
    if name == "abs":
        sign = np.where(x.lo > 0, 1.0, np.where(x.hi < 0, -1.0, np.nan))
        value = Interval(np.where(sign > 0, x.lo, -x.hi), np.where(sign > 0, x.hi, -x.lo))
        zero = Interval.point(np.zeros_like(sign))
        value = _nan_where(value, np.isnan(sign))
        return u.chain(value, _nan_where(Interval.point(sign), np.isnan(sign)), zero)
    if name in ("real", "conj"):  # of a real value: itself
        return u
    if name == "imag":
        return _constant(0.0, u)
    raise Unsupported(name)


def _constant(value: float, like: Jet) -> Jet:
    """A number as a jet shaped like `like` (no gradient, no Hessian)."""
    return Jet(Interval.point(value), Interval.point(np.zeros_like(like.grad.lo[..., :1])),
               Interval.point(np.zeros_like(like.hess.lo[..., :1])))


def _power(u: Jet, c: float) -> Jet:
    """u^c for a number c: integer powers anywhere (negative ones off 0), others on u > 0."""
    x = u.value
    if c == round(c) and abs(c) <= 64:
        n = int(round(c))
        if n == 0:
            return _constant(1.0, u)
        if n == 1:
            return u
        d2 = _int_power(x, n - 2).scale(n * (n - 1))
        return u.chain(_int_power(x, n), _int_power(x, n - 1).scale(n), d2)
    return u.chain(_real_power(x, c), _real_power(x, c - 1).scale(c),
                   _real_power(x, c - 2).scale(c * (c - 1)))


def _divide(u: Jet, v: Jet) -> Jet:
    r = v.value.reciprocal()
    inv = v.chain(r, -r.square(), _int_power(r, 3).scale(2.0))
    return u * inv


def _walk(tree: ast.Expression, leaves: dict, number, constant, power, unary, divide):
    """A formula tree's jet from its leaves' (name -> jet): constant parts become
    constant(number(node)) (their value, exactly), u^c for a number c power(u, c), u^v
    exp(v log u); unary(name, u) applies a function and divide(u, v) divides."""
    def fixed(node: ast.AST) -> bool:
        return not any(isinstance(n, ast.Name) and n.id in leaves for n in ast.walk(node))

    def walk(node: ast.AST):
        if fixed(node):
            return constant(number(node))
        if isinstance(node, ast.BinOp):
            op = type(node.op)
            if op is ast.Pow:
                if fixed(node.right):
                    return power(walk(node.left), number(node.right))
                return unary("exp", walk(node.right) * unary("log", walk(node.left)))
            left, right = walk(node.left), walk(node.right)
            if op is ast.Add:
                return left + right
            if op is ast.Sub:
                return left - right
            if op is ast.Mult:
                return left * right
            return divide(left, right)
        if isinstance(node, ast.UnaryOp):
            value = walk(node.operand)
            return -value if isinstance(node.op, ast.USub) else value
        if isinstance(node, ast.Call):
            return unary(node.func.id, walk(node.args[0]))
        return leaves[node.id]

    return walk(tree.body)


def formula_jet(tree: ast.Expression, variables: tuple[str, ...], lo: np.ndarray,
                hi: np.ndarray) -> Jet:
    """The jet of a validated formula tree (expressions.parse_expression) over the boxes
    [lo, hi] (arrays (d, m)), the i-th variable being the box's i-th coordinate (u^v on
    u > 0)."""
    d = len(variables)
    trailing = (1,) * (lo.ndim - 1)
    eye = np.eye(d).reshape((d, d) + trailing)
    zero_h = np.zeros((d, d) + trailing)
    leaves = {name: Jet(Interval(lo[i], hi[i]), Interval.point(eye[i]), Interval.point(zero_h))
              for i, name in enumerate(variables)}
    like = next(iter(leaves.values()))

    def number(node: ast.AST) -> float:
        value = complex(evaluate(node, {}))
        if value.imag:
            raise Unsupported("a complex constant")
        return value.real

    return _walk(tree, leaves, number, lambda c: _constant(c, like), _power, _unary, _divide)


def hessian_norm_bound(tree: ast.Expression, variables: tuple[str, ...], lo: np.ndarray,
                       hi: np.ndarray) -> np.ndarray | None:
    """Per box [lo, hi] (arrays (d, m)) an upper bound on the spectral norm of the formula's
    Hessian anywhere in it (NaN where none is known), or None where the formula is not
    covered. The norm is bounded by the smaller of the Frobenius norm and the largest
    absolute row sum of the entries' largest magnitudes."""
    with np.errstate(all="ignore"):  # overflow and poles become inf or NaN: no bound there
        try:
            jet = formula_jet(tree, variables, lo, hi)
        except Unsupported:
            return None
        size = jet.hess.magnitude()  # (d, d, m)
        shape = (len(variables), len(variables)) + lo.shape[1:]
        size = np.broadcast_to(size, shape)
        frobenius = np.sqrt(np.sum(size * size, axis=(0, 1)))
        rows = np.max(np.sum(size, axis=1), axis=0)
        bound = np.minimum(frobenius, rows)
        # finite values and derivatives only: an infinite or NaN enclosure means no bound
        finite = np.isfinite(bound) & np.isfinite(np.broadcast_to(jet.value.lo, bound.shape)) \
            & np.isfinite(np.broadcast_to(jet.value.hi, bound.shape))
        return np.where(finite, bound * (1 + 1e-12), np.nan)


# -- one complex variable: rectangles and holomorphic jets --------------------------------

class Rect:
    """Complex rectangles re + i im (Intervals): enclosures of complex values."""

    __slots__ = ("re", "im")

    def __init__(self, re: Interval, im: Interval) -> None:
        self.re, self.im = re, im

    @staticmethod
    def point(value: complex) -> Rect:
        """The exact complex number as a zero-width rectangle."""
        return Rect(Interval.point(value.real), Interval.point(value.imag))

    def __add__(self, other: Rect) -> Rect:
        return Rect(self.re + other.re, self.im + other.im)

    def __sub__(self, other: Rect) -> Rect:
        return Rect(self.re - other.re, self.im - other.im)

    def __neg__(self) -> Rect:
        return Rect(-self.re, -self.im)

    def __mul__(self, other: Rect) -> Rect:
        a, b, c, d = self.re, self.im, other.re, other.im
        return Rect(a * c - b * d, a * d + b * c)

    def scale(self, k: float) -> Rect:
        """k times the rectangle, for a float k."""
        return Rect(self.re.scale(k), self.im.scale(k))

    def square(self) -> Rect:
        """z^2, tighter than z * z."""
        return Rect(self.re.square() - self.im.square(), (self.re * self.im).scale(2.0))

    def reciprocal(self) -> Rect:
        """1 / z, the exact bounding rectangle of its image (NaN where the rectangle holds 0).

        Re 1/z = x / |z|^2 and Im 1/z = -y / |z|^2 are harmonic, so their extremes lie on the
        edges: at corners or where x = +-y or x = 0 on a horizontal edge, y = +-x or y = 0 on a
        vertical one (a candidate off its edge is clipped onto it: one more edge point)."""
        a0, a1, b0, b1 = self.re.lo, self.re.hi, self.im.lo, self.im.hi
        zero = np.zeros_like(a0 + b0)
        xs, ys = [], []
        for y in (b0, b1):
            for x in (a0, a1, y, -y, zero):
                xs.append(np.clip(x, a0, a1))
                ys.append(y + zero)
        for x in (a0, a1):
            for y in (x, -x, zero):
                xs.append(x + zero)
                ys.append(np.clip(y, b0, b1))
        x, y = np.stack(xs), np.stack(ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = x * x + y * y
            u, v = x / d, -y / d
        holds = (a0 <= 0) & (a1 >= 0) & (b0 <= 0) & (b1 >= 0)
        re = _outward(u.min(axis=0), u.max(axis=0), 4.0)
        im = _outward(v.min(axis=0), v.max(axis=0), 4.0)
        return Rect(_nan_where(re, holds), _nan_where(im, holds))

    def magnitude(self) -> np.ndarray:
        """An upper bound on |z| over the rectangle."""
        return np.hypot(self.re.magnitude(), self.im.magnitude()) * (1 + 4 * _EPS)

    def least_magnitude(self) -> np.ndarray:
        """A lower bound on |z| over the rectangle."""
        def gap(x: Interval) -> np.ndarray:
            return np.where((x.lo <= 0) & (x.hi >= 0), 0.0,
                            np.minimum(np.abs(x.lo), np.abs(x.hi)))
        return np.hypot(gap(self.re), gap(self.im)) * (1 - 4 * _EPS)


def _power_rect(z: Rect, n: int) -> Rect:
    """z^n for an integer n (NaN where n < 0 and the rectangle holds 0)."""
    if n < 0:
        return _power_rect(z, -n).reciprocal()
    out = Rect.point(1.0)
    base = z
    while n:  # binary powering: squarings and products of enclosures
        if n & 1:
            out = out * base
        n >>= 1
        if n:
            base = base.square()
    return out


def _log_rect(z: Rect) -> Rect:
    """Principal log z: log |z| + i arg z, NaN where the rectangle meets (-inf, 0]. Off the
    cut, arg is continuous and monotone along each edge, so its extremes are at corners."""
    ok = (z.re.lo > 0) | (z.im.lo > 0) | (z.im.hi < 0)
    mod2 = z.re.square() + z.im.square()
    with np.errstate(divide="ignore", invalid="ignore"):
        log_mod = _monotone(np.log, mod2).scale(0.5)
    args = [np.arctan2(y, x) for x in (z.re.lo, z.re.hi) for y in (z.im.lo, z.im.hi)]
    arg = _outward(np.minimum.reduce(args), np.maximum.reduce(args), 8.0)
    return Rect(_nan_where(log_mod, ~ok), _nan_where(arg, ~ok))


def _exp_rect(z: Rect) -> Rect:
    """exp(a + i b) = e^a (cos b + i sin b)."""
    e = _monotone(np.exp, z.re)
    return Rect(e * _cos(z.im), e * _sin(z.im))


class ComplexJet(_Taylor):
    """A holomorphic function of z on a rectangle: rectangles holding its value, first and
    second derivative everywhere on it."""

    __slots__ = ()

    def chain(self, value: Rect, d1: Rect, d2: Rect) -> ComplexJet:
        """phi(self) from phi's value and derivatives' images on self.value:
        (phi u)' = phi'(u) u', (phi u)'' = phi''(u) u'^2 + phi'(u) u''."""
        return ComplexJet(value, d1 * self.d1, d2 * self.d1.square() + d1 * self.d2)

    def __mul__(self, other: ComplexJet) -> ComplexJet:
        u, v = self, other
        cross = u.d1 * v.d1
        return ComplexJet(u.value * v.value, u.d1 * v.value + u.value * v.d1,
                          u.d2 * v.value + cross + cross + u.value * v.d2)


def _complex_unary(name: str, u: ComplexJet) -> ComplexJet:
    z = u.value
    one = Rect.point(1.0)
    if name == "exp":
        value = _exp_rect(z)
        return u.chain(value, value, value)
    if name == "log":
        inv = z.reciprocal()
        return u.chain(_log_rect(z), inv, -inv.square())
    if name == "sqrt":  # the principal root, exp(log(z) / 2)
        root = _exp_rect(_log_rect(z).scale(0.5))
        return u.chain(root, root.reciprocal().scale(0.5), (root * z).reciprocal().scale(-0.25))
    if name in ("sin", "cos", "tan"):
        cos_a, sin_a = _cos(z.re), _sin(z.re)
        cosh_b, sinh_b = _cosh(z.im), _monotone(np.sinh, z.im)
        sin = Rect(sin_a * cosh_b, cos_a * sinh_b)
        cos = Rect(cos_a * cosh_b, -(sin_a * sinh_b))
        if name == "sin":
            return u.chain(sin, cos, -sin)
        if name == "cos":
            return u.chain(cos, -sin, -cos)
        tan = sin * cos.reciprocal()
        sec2 = one + tan.square()
        return u.chain(tan, sec2, (tan * sec2).scale(2.0))
    if name in ("sinh", "cosh", "tanh"):
        sinh_a, cosh_a = _monotone(np.sinh, z.re), _cosh(z.re)
        cos_b, sin_b = _cos(z.im), _sin(z.im)
        sinh = Rect(sinh_a * cos_b, cosh_a * sin_b)
        cosh = Rect(cosh_a * cos_b, sinh_a * sin_b)
        if name == "sinh":
            return u.chain(sinh, cosh, sinh)
        if name == "cosh":
            return u.chain(cosh, sinh, cosh)
        tanh = sinh * cosh.reciprocal()
        sech2 = one - tanh.square()
        return u.chain(tanh, sech2, (tanh * sech2).scale(-2.0))
    raise Unsupported(f"{name} of a complex value (not holomorphic, or not covered)")


def _complex_constant(value: complex) -> ComplexJet:
    zero = Rect.point(0.0)
    return ComplexJet(Rect.point(value), zero, zero)


def _complex_power(u: ComplexJet, c: complex) -> ComplexJet:
    """u^c for a number c: integer powers by products, others as exp(c log u) (principal)."""
    if c.imag == 0 and c.real == round(c.real) and abs(c.real) <= 64:
        n = int(round(c.real))
        if n == 0:
            return _complex_constant(1.0)
        if n == 1:
            return u
        return u.chain(_power_rect(u.value, n), _power_rect(u.value, n - 1).scale(n),
                       _power_rect(u.value, n - 2).scale(n * (n - 1)))
    return _complex_unary("exp", _complex_constant(c) * _complex_unary("log", u))


def _complex_divide(u: ComplexJet, v: ComplexJet) -> ComplexJet:
    r = v.value.reciprocal()
    return u * v.chain(r, -r.square(), _power_rect(r, 3).scale(2.0))


def complex_formula_jet(tree: ast.Expression, variable: str, lo: np.ndarray,
                        hi: np.ndarray) -> ComplexJet:
    """The jet of a validated formula of one complex variable over the rectangles [lo, hi]
    (arrays (2, m): real and imaginary parts)."""
    leaf = ComplexJet(Rect(Interval(lo[0], hi[0]), Interval(lo[1], hi[1])), Rect.point(1.0),
                      Rect.point(0.0))
    return _walk(tree, {variable: leaf}, lambda node: complex(evaluate(node, {})),
                 _complex_constant, _complex_power, _complex_unary, _complex_divide)


def complex_derivative_bounds(tree: ast.Expression, variable: str, lo: np.ndarray,
                              hi: np.ndarray, split: int = 1) -> tuple[np.ndarray, ...] | None:
    """Per rectangle [lo, hi] (arrays (2, m)): upper bounds on |f| and |f''|, and lower and
    upper bounds on |f'|, anywhere in it (NaN where none is known); None where the formula is
    not covered (a function that is not holomorphic: abs, conj, real, imag). With `split` > 1
    each rectangle is cut into split x split pieces first, whose bounds combine (tighter where
    a variable occurs several times, or near a pole)."""
    m = lo.shape[1]
    if split > 1:
        lo, hi = _pieces(lo, hi, split)
    with np.errstate(all="ignore"):  # overflow and poles become inf or NaN: no bound there
        try:
            jet = complex_formula_jet(tree, variable, lo, hi)
        except Unsupported:
            return None
        shape = lo.shape[1:]
        out = [np.broadcast_to(values, shape) for values in (
            jet.value.magnitude(), jet.d1.least_magnitude(), jet.d1.magnitude(),
            jet.d2.magnitude())]
        finite = np.logical_and.reduce([np.isfinite(v) for v in out])
        out = [np.where(finite, v, np.nan).reshape(-1, m) for v in out]
        # a piece without a bound leaves its rectangle without one (NaN propagates)
        return (out[0].max(axis=0), out[1].min(axis=0), out[2].max(axis=0),
                out[3].max(axis=0))


def _pieces(lo: np.ndarray, hi: np.ndarray, split: int) -> tuple[np.ndarray, np.ndarray]:
    """Rectangles (2, m) cut into split x split pieces (2, split^2 m), piece-major; neighbours
    share their cut exactly and the outer sides are the rectangle's own, so they cover it."""
    t = np.linspace(0.0, 1.0, split + 1)[:, None]
    cuts = [lo[i] + t * (hi[i] - lo[i]) for i in range(2)]  # (split + 1, m) per axis
    for i, c in enumerate(cuts):
        c[0], c[-1] = lo[i], hi[i]
    ix, iy = np.meshgrid(np.arange(split), np.arange(split), indexing="ij")
    ix, iy = ix.ravel(), iy.ravel()
    return (np.stack([cuts[0][ix], cuts[1][iy]]).reshape(2, -1),
            np.stack([cuts[0][ix + 1], cuts[1][iy + 1]]).reshape(2, -1))
