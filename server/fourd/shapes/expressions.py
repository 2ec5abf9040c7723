"""Safe, vectorised evaluation of small formulas given as text ('exp(-(x^2+y^2+z^2))', '1/z').

Only numbers, the named variables, + - * / ** ^ (as power), unary minus and a fixed set of
numpy functions are accepted: anything else is a GeometryError naming what was refused.
"""

from __future__ import annotations

import ast
from collections.abc import Callable

import numpy as np

from server.fourd.mesh import GeometryError

FUNCTIONS: dict[str, Callable] = {
    "exp": np.exp, "log": np.log, "sqrt": np.sqrt, "sin": np.sin, "cos": np.cos,
    "tan": np.tan, "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh, "abs": np.abs,
    "conj": np.conj, "real": np.real, "imag": np.imag, "arctan": np.arctan,
}
CONSTANTS = {"pi": np.pi, "e": np.e, "i": 1j, "j": 1j}
_BINARY = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply,
           ast.Div: np.divide, ast.Pow: np.power}


def parse_expression(text: str, variables: tuple[str, ...]) -> ast.Expression:
    """The syntax tree of the formula `text`, checked to hold only what is allowed."""
    if not isinstance(text, str) or not text.strip():
        raise GeometryError("a formula must be a non-empty string")
    try:
        tree = ast.parse(text.replace("^", "**"), mode="eval")
    except SyntaxError as exc:
        raise GeometryError(f"formula {text!r} is not valid: {exc.msg}") from exc

    def check(node: ast.AST) -> None:
        if isinstance(node, ast.Expression):
            check(node.body)
        elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            check(node.left)
            check(node.right)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            check(node.operand)
        elif isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS) \
                    or node.keywords or len(node.args) != 1:
                raise GeometryError(f"formula {text!r}: only one-argument calls of "
                                    f"{', '.join(FUNCTIONS)} are allowed")
            check(node.args[0])
        elif isinstance(node, ast.Name):
            if node.id not in variables and node.id not in CONSTANTS:
                raise GeometryError(f"formula {text!r}: unknown name {node.id!r}; use "
                                    f"{', '.join(variables)}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, (int, float, complex)):
            pass
        else:
            raise GeometryError(f"formula {text!r}: {type(node).__name__} is not allowed")

    check(tree)
    return tree


def evaluate(node: ast.AST, env: dict) -> np.ndarray:
    """The value of a checked formula node, its variables taken from `env`."""
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](evaluate(node.left, env), evaluate(node.right, env))
    if isinstance(node, ast.UnaryOp):
        value = evaluate(node.operand, env)
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.Call):
        return FUNCTIONS[node.func.id](evaluate(node.args[0], env))
    if isinstance(node, ast.Name):
        return env[node.id] if node.id in env else CONSTANTS[node.id]
    return node.value


def compile_expression(text: str, variables: tuple[str, ...]) -> Callable[..., np.ndarray]:
    """A function of `variables` (numpy arrays) computing the formula `text`."""
    tree = parse_expression(text, variables)

    def function(*args: np.ndarray) -> np.ndarray:
        env = dict(zip(variables, args, strict=True))
        with np.errstate(all="ignore"):  # poles and domain errors become inf/nan, handled later
            out = evaluate(tree.body, env)
        return np.broadcast_to(out, np.broadcast(*args).shape)

    return function
