"""The 4D geometry core: shapes, transforms, projection, slicing, lighting. No sockets, no time."""

from server.fourd.mesh import GeometryError, Mesh3, Mesh4
from server.fourd.view import View4

__all__ = ["GeometryError", "Mesh3", "Mesh4", "View4"]
