"""The 4D objects of both papers, built by name: see `registry` (build, build_for_error)."""

from server.fourd.shapes.base import Shape
from server.fourd.shapes.registry import (
    SPECS,
    ShapeSpec,
    build,
    build_for_error,
    error_at,
    names,
    parse_params,
)

__all__ = ["SPECS", "Shape", "ShapeSpec", "build", "build_for_error", "error_at", "names",
           "parse_params"]
