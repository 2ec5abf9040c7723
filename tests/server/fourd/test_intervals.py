"""Interval jets of formulas: the enclosures hold the true values, gradients and Hessians
(central differences at random points of random boxes), are exact where they can be, shrink
onto the true Hessian on small boxes, round outward, and say where no bound exists; for one
complex variable, rectangles holding the value and both derivatives of a holomorphic f."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from server.fourd.shapes.expressions import compile_expression, parse_expression
from server.fourd.shapes.intervals import (
    Interval,
    complex_derivative_bounds,
    complex_formula_jet,
    formula_jet,
    hessian_norm_bound,
)

XYZ = ("x", "y", "z")
FORMULAS = ["exp(-(x*x + y*y + z*z))", "sin(x)*cos(y) + z^3", "log(1 + x^2 + y^2)",
            "sqrt(3 + x)", "tanh(x*y)", "arctan(x + z)", "1/(1 + x^2)", "x^2.5", "2^x",
            "cosh(x) - sinh(y)", "tan(x/2)", "x*y + z^2", "abs(x + 3)", "e^(x*y)",
            "pi*x^-2", "(x - y)^4 / (2 + z^2)", "x^y"]
POSITIVE_X = ("x^2.5", "pi*x^-2", "x^y")  # their boxes on x > 0


def boxes(formula: str, m: int = 400, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-1.5, 1.5, size=(3, m))
    half = rng.uniform(0.01, 0.6, size=(3, m))
    lo, hi = centre - half, centre + half
    if formula in POSITIVE_X:
        lo[0] = np.abs(centre[0]) + 0.1
        hi[0] = lo[0] + 2 * half[0]
    return lo, hi


def differences(fn, p: np.ndarray, h: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference gradient (3, m) and Hessian (3, 3, m) at points p (3, m)."""
    grad = np.zeros_like(p)
    hess = np.zeros((3,) + p.shape)
    for i in range(3):
        ei = np.zeros((3, 1))
        ei[i] = h
        grad[i] = (fn(*(p + ei)) - fn(*(p - ei))) / (2 * h)
        for j in range(3):
            ej = np.zeros((3, 1))
            ej[j] = h
            hess[i, j] = (fn(*(p + ei + ej)) - fn(*(p + ei - ej)) - fn(*(p - ei + ej))
                          + fn(*(p - ei - ej))) / (4 * h * h)
    return grad, hess


@pytest.mark.parametrize("formula", FORMULAS)
def test_enclosures_hold_the_true_value_gradient_and_hessian(formula):
    lo, hi = boxes(formula)
    m = lo.shape[1]
    tree, fn = parse_expression(formula, XYZ), compile_expression(formula, XYZ)
    jet = formula_jet(tree, XYZ, lo, hi)
    value = [np.broadcast_to(a, (m,)) for a in (jet.value.lo, jet.value.hi)]
    grad = [np.broadcast_to(a, (3, m)) for a in (jet.grad.lo, jet.grad.hi)]
    hess = [np.broadcast_to(a, (3, 3, m)) for a in (jet.hess.lo, jet.hess.hi)]
    assert np.isfinite(value[0]).all()  # every box is in the formula's domain
    rng = np.random.default_rng(1)
    for _ in range(4):
        p = lo + rng.random(lo.shape) * (hi - lo)
        g, h = differences(fn, p)
        f = fn(*p)
        assert np.all((value[0] <= f) & (f <= value[1]))
        # the differences' own error (~1e-7 here) is the only slack
        assert np.all((grad[0] - 1e-5 <= g) & (g <= grad[1] + 1e-5))
        assert np.all((hess[0] - 1e-4 <= h) & (h <= hess[1] + 1e-4))
        bound = hessian_norm_bound(tree, XYZ, lo, hi)
        true = np.linalg.norm(np.moveaxis(h, 2, 0), ord=2, axis=(1, 2))
        assert np.all(bound >= true - 1e-4)


def test_a_quadratic_is_bounded_exactly():
    # x y + z^2: Hessian [[0, 1, 0], [1, 0, 0], [0, 0, 2]] everywhere, spectral norm 2
    lo, hi = boxes("x*y + z^2")
    bound = hessian_norm_bound(parse_expression("x*y + z^2", XYZ), XYZ, lo, hi)
    np.testing.assert_allclose(bound, 2.0, rtol=1e-10)


def test_small_boxes_shrink_onto_the_true_hessian():
    formula = "sin(2*x)*cos(y)*exp(-z^2) + log(2 + x*y)"
    rng = np.random.default_rng(4)
    centre = rng.uniform(-1, 1, size=(3, 300))
    fn = compile_expression(formula, XYZ)
    _, h = differences(fn, centre)
    size = np.abs(h)  # what the norm bound makes of the exact Hessian
    exact = np.minimum(np.sqrt(np.sum(size * size, axis=(0, 1))), size.sum(axis=1).max(axis=0))
    tree = parse_expression(formula, XYZ)
    widths = []
    for half in (1e-1, 1e-2, 1e-3):
        jet = formula_jet(tree, XYZ, centre - half, centre + half)
        assert np.all((jet.hess.lo - 1e-4 <= h) & (h <= jet.hess.hi + 1e-4))
        widths.append(float(np.max(jet.hess.hi - jet.hess.lo)))
        bound = hessian_norm_bound(tree, XYZ, centre - half, centre + half)
        assert np.all(bound >= exact - 1e-4)
    # linear convergence in the box's width: a tenth of the box, about a tenth of the width
    assert widths[1] < widths[0] / 5 and widths[2] < widths[1] / 5
    assert np.all(bound <= exact + 0.02)  # at half-width 1e-3: within ~20 box widths


@pytest.mark.parametrize(("formula", "box", "finite"), [
    ("abs(x)", (-1.0, 1.0), False), ("abs(x)", (1.0, 2.0), True), ("abs(x)", (-2.0, -1.0), True),
    ("log(x)", (-1.0, 1.0), False), ("log(x)", (0.5, 1.0), True),
    ("sqrt(x)", (0.0, 1.0), False), ("sqrt(x)", (0.1, 1.0), True),
    ("1/x", (-1.0, 1.0), False), ("x^-2", (-1.0, 1.0), False), ("x^-2", (0.5, 1.0), True),
    ("tan(x)", (1.0, 2.0), False), ("tan(x)", (-1.0, 1.0), True),
    ("x^0.5", (-1.0, 1.0), False), ("x^y", (-1.0, 1.0), False), ("x^3", (-1.0, 1.0), True),
])
def test_where_the_formula_is_not_twice_differentiable_there_is_no_bound(formula, box, finite):
    lo = np.array([[box[0]], [0.0], [0.0]])
    hi = np.array([[box[1]], [1.0], [1.0]])
    bound = hessian_norm_bound(parse_expression(formula, XYZ), XYZ, lo, hi)
    assert bool(np.isfinite(bound).all()) is finite
    if formula == "abs(x)" and finite:
        assert bound[0] < 1e-200  # linear on the box


def test_complex_values_are_not_covered():
    for formula in ("real(exp(i*x))", "x + 2j*y"):
        tree = parse_expression(formula, XYZ)
        assert hessian_norm_bound(tree, XYZ, -np.ones((3, 2)), np.ones((3, 2))) is None


def test_rounding_is_outward():
    # 0.1 + 0.2 rounds above the exact sum of the two doubles: the enclosure must not
    exact = Fraction(0.1) + Fraction(0.2)
    s = Interval.point(0.1) + Interval.point(0.2)
    assert Fraction(float(s.lo)) <= exact <= Fraction(float(s.hi))
    p = Interval.point(0.1) * Interval.point(3.0)
    assert Fraction(float(p.lo)) <= Fraction(0.1) * 3 <= Fraction(float(p.hi))
    assert float(s.hi - s.lo) < 1e-15  # and only by about an ulp


# -- one complex variable ------------------------------------------------------------------

COMPLEX_FORMULAS = ["1/z", "z^2", "exp(z)", "sin(z)", "z*cos(z)", "tan(z)", "sinh(z)",
                    "cosh(z)", "tanh(z)", "log(z + 3)", "sqrt(z + 3)", "1/(z^2 + 1)", "z^-3",
                    "exp(i*z)", "(z + 3)^z", "2^z", "z^3 - 2*z + 1", "(z + 3)^2.5"]


def rectangles(m: int = 600, seed: int = 2) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-1.8, 1.8, size=(2, m))
    half = rng.uniform(0.01, 0.3, size=(2, m))
    return centre - half, centre + half


def holds(rect, z: np.ndarray, slack: float | np.ndarray = 0.0) -> np.ndarray:
    return (rect.re.lo - slack <= z.real) & (z.real <= rect.re.hi + slack) & \
        (rect.im.lo - slack <= z.imag) & (z.imag <= rect.im.hi + slack)


@pytest.mark.parametrize("formula", COMPLEX_FORMULAS)
def test_complex_enclosures_hold_the_value_and_both_derivatives(formula):
    lo, hi = rectangles()
    tree, fn = parse_expression(formula, ("z",)), compile_expression(formula, ("z",))
    jet = complex_formula_jet(tree, "z", lo, hi)
    top, least, most, second = complex_derivative_bounds(tree, "z", lo, hi)
    known = np.isfinite(second)
    assert known.mean() > 0.4  # most rectangles are away from poles and cuts
    rng = np.random.default_rng(3)
    for _ in range(4):
        p = lo + rng.random(lo.shape) * (hi - lo)
        z = p[0] + 1j * p[1]
        h = 1e-4
        value = fn(z)
        d1 = (fn(z + h) - fn(z - h)) / (2 * h)
        d2 = (fn(z + h) - 2 * value + fn(z - h)) / h ** 2
        tol = 1e-4 * (1 + np.abs(d2))
        assert np.all(holds(jet.value, value)[known])
        assert np.all(holds(jet.d1, d1, 1e-5)[known])
        assert np.all(holds(jet.d2, d2, tol)[known])
        assert np.all((np.abs(value) <= top)[known])
        assert np.all(((least - 1e-5 <= np.abs(d1)) & (np.abs(d1) <= most + 1e-5))[known])
        assert np.all((np.abs(d2) <= second + tol)[known])


def test_the_reciprocal_of_a_rectangle_is_its_image_bounding_box():
    lo, hi = rectangles(300, seed=5)
    tree = parse_expression("1/z", ("z",))
    rect = complex_formula_jet(tree, "z", lo, hi).value
    ok = np.isfinite(rect.re.lo)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    edges = [lo[0] + t * (hi[0] - lo[0]) + 1j * lo[1], lo[0] + t * (hi[0] - lo[0]) + 1j * hi[1],
             lo[0] + 1j * (lo[1] + t * (hi[1] - lo[1])), hi[0] + 1j * (lo[1] + t * (hi[1] - lo[1]))]
    z = np.concatenate(edges)
    # per component (complex division errs relative to |1/z|, not to each part)
    mod2 = z.real ** 2 + z.imag ** 2
    for ends, sampled in (((rect.re.lo, rect.re.hi), z.real / mod2),
                          ((rect.im.lo, rect.im.hi), -z.imag / mod2)):
        scale = 1 + np.abs(sampled).max(axis=0)
        slack = 1e-15 * np.abs(sampled).max(axis=0)  # the samples' own rounding
        assert np.all((ends[0] <= sampled.min(axis=0) + slack) | ~ok)
        assert np.all((sampled.max(axis=0) - slack <= ends[1]) | ~ok)
        # exact: the sampled boundary reaches the box's sides (the extremes lie on edges)
        assert np.all((np.abs(sampled.min(axis=0) - ends[0]) < 1e-5 * scale ** 2) | ~ok)
        assert np.all((np.abs(sampled.max(axis=0) - ends[1]) < 1e-5 * scale ** 2) | ~ok)
    # a rectangle holding 0 has no reciprocal
    around = complex_formula_jet(tree, "z", np.array([[-0.1], [-0.1]]), np.array([[0.1], [0.2]]))
    assert np.isnan(around.value.re.lo).all()


@pytest.mark.parametrize(("formula", "lo", "hi"), [
    ("log(z)", (-1.0, -0.5), (-0.5, 0.5)),  # across the negative real axis: the branch cut
    ("sqrt(z)", (-1.0, -0.5), (-0.5, 0.5)),
    ("1/z", (-0.5, -0.5), (0.5, 0.5)),
])
def test_poles_and_branch_cuts_give_no_bound(formula, lo, hi):
    bounds = complex_derivative_bounds(parse_expression(formula, ("z",)), "z",
                                       np.array(lo)[:, None], np.array(hi)[:, None])
    assert np.isnan(bounds[3]).all()


def test_functions_that_are_not_holomorphic_are_not_covered():
    for formula in ("conj(z)", "abs(z)", "real(z) + z", "imag(z)"):
        tree = parse_expression(formula, ("z",))
        assert complex_derivative_bounds(tree, "z", -np.ones((2, 3)), np.ones((2, 3))) is None


def random_formula(rng, depth: int, names: tuple[str, ...]) -> str:
    atoms = list(names) + ["1", "2.5", "pi", "e", "0"]
    functions = ["exp", "log", "sqrt", "sin", "cos", "tan", "sinh", "cosh", "tanh", "abs",
                 "arctan", "real", "imag", "conj"]
    if depth == 0 or rng.random() < 0.3:
        return str(rng.choice(atoms))
    if rng.random() < 0.4:
        return f"{rng.choice(functions)}({random_formula(rng, depth - 1, names)})"
    return (f"({random_formula(rng, depth - 1, names)}){rng.choice(list('+-*/^'))}"
            f"({random_formula(rng, depth - 1, names)})")


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_any_formula_builds_with_a_finite_stated_error_or_is_refused():
    # poles, overflow, domain errors, kinks, complex constants: a bound, an estimate or a
    # GeometryError naming the formula, and no numpy warning escapes
    from server.fourd.mesh import GeometryError
    from server.fourd.shapes import build

    rng = np.random.default_rng(8)
    kinds = set()
    for _ in range(120):
        for name, variables, n in (("gaussian", XYZ, 4), ("complex", ("z",), 12)):
            f = random_formula(rng, 4, variables)
            try:
                shape = build(name, n, f=f)
            except GeometryError as exc:
                assert f in str(exc)  # the message names the formula
                continue
            assert np.isfinite(shape.error) and shape.error >= 0
            kinds.add((name, shape.error_kind))
    assert {("gaussian", "bound"), ("gaussian", "estimate"), ("complex", "bound"),
            ("complex", "estimate")} <= kinds


@pytest.mark.parametrize(("formula", "gain"), [("1/(z^2 + 1)", 0.8), ("tan(z)", 0.8),
                                               ("z*cos(z)", 0.97)])
def test_cut_rectangles_give_tighter_bounds_that_still_hold(formula, gain):
    lo, hi = rectangles(300, seed=6)
    tree, fn = parse_expression(formula, ("z",)), compile_expression(formula, ("z",))
    whole = complex_derivative_bounds(tree, "z", lo, hi)
    cut = complex_derivative_bounds(tree, "z", lo, hi, split=4)
    both = np.isfinite(whole[3]) & np.isfinite(cut[3])
    assert np.all(np.isfinite(cut[3])[np.isfinite(whole[3])])  # a bound is never lost
    assert np.all((cut[3] <= whole[3] * (1 + 1e-12))[both])
    assert np.all((cut[0] <= whole[0] * (1 + 1e-12))[both])
    assert np.all((cut[1] >= whole[1] * (1 - 1e-12))[both])
    assert np.median(cut[3][both] / whole[3][both]) < gain  # and tighter for most
    rng = np.random.default_rng(7)
    p = lo + rng.random(lo.shape) * (hi - lo)
    z, h = p[0] + 1j * p[1], 1e-4
    d2 = (fn(z + h) - 2 * fn(z) + fn(z - h)) / h ** 2
    assert np.all((np.abs(d2) <= cut[3] + 1e-4 * (1 + np.abs(d2)))[np.isfinite(cut[3])])
