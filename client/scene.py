"""What the client draws: 3D objects (topology once, positions as they change), head and eyes.

This is the client's own state, fed from display-protocol messages by `client.messages` and read
by `client.renderer`. It holds plain numpy arrays and version counters so the renderer uploads a
buffer only when it changed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from client.errors import ClientError

#: Opacity of an object drawn in "transparent" mode whose colours carry no alpha of their own.
TRANSPARENT_OPACITY = 0.45


def triangle_edges(triangles: np.ndarray) -> np.ndarray:
    """The unique undirected edges (E, 2) of a triangle list, for wireframe drawing."""
    tri = np.asarray(triangles, np.int64).reshape(-1, 3)
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    edges.sort(axis=1)
    return np.unique(edges, axis=0) if len(edges) else edges.reshape(0, 2)


def tetrahedra_boundary(tets: np.ndarray) -> np.ndarray:
    """The triangles on the boundary of a tetrahedral mesh (faces that belong to one tet only)."""
    t = np.asarray(tets, np.int64).reshape(-1, 4)
    faces = np.concatenate([t[:, [0, 1, 2]], t[:, [0, 1, 3]], t[:, [0, 2, 3]], t[:, [1, 2, 3]]])
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.reshape(-1)] == 1]


#: Colouring modes: server-lit vertex colours, unlit ones, a hue map of a scalar, and vertex
#: colours under a two-sided 3D light computed on the screen.
COLOURING_MODES = ("vertex", "flat", "scalar", "lit3d")


@dataclass
class Colouring:
    """How an object is coloured: its per-vertex colours (lit, unlit or 3D-lit), or a hue map of
    one scalar over [lo, hi] with a named colour map (`client.colormap.COLOR_MAPS`)."""

    mode: str = "vertex"  # one of COLOURING_MODES
    scalar: str = ""  # attribute name for "scalar": e.g. "w", "depth", "field"
    lo: float = 0.0  # the scalar value at the map's low end (its own minimum, or the server's)
    hi: float = 1.0
    legend: bool = False
    color_map: str = "hue"


@dataclass
class DrawObject:
    """One 3D object: topology and attributes (per mesh revision) and its current placement."""

    object_id: str
    revision: int
    positions: np.ndarray  # (N, 3) float32, room frame after `model`
    triangles: np.ndarray  # (T, 3) uint32, possibly empty
    segments: np.ndarray  # (E, 2) uint32 explicit line cells, possibly empty
    points: np.ndarray  # (P,) uint32 explicit point cells, possibly empty
    colors: np.ndarray | None = None  # (N, 4) float32 RGBA in [0, 1]
    intensity: np.ndarray | None = None  # (N,) float32 lit intensity from the server
    scalars: dict[str, np.ndarray] = field(default_factory=dict)
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))  # object-local -> room
    draw_mode: str = "solid"
    colouring: Colouring = field(default_factory=Colouring)
    opacity: float = 1.0
    visible: bool = True
    clip: str = ""  # a scalar: nothing is drawn where it (interpolated) is below 0
    positions_version: int = 0
    attributes_version: int = 0
    _edges: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.positions = _positions(self.positions, self.object_id)
        n = len(self.positions)
        self.triangles = _indices(self.triangles, 3, n, self.object_id, "triangles")
        self.segments = _indices(self.segments, 2, n, self.object_id, "segments")
        self.points = _indices(self.points, 1, n, self.object_id, "points").reshape(-1)
        if self.colors is not None:
            self.colors = _colors(self.colors, n, self.object_id)
        if self.intensity is not None:
            self.intensity = _per_vertex(self.intensity, n, self.object_id, "intensity")
        self.scalars = {k: _per_vertex(v, n, self.object_id, f"scalar {k!r}")
                        for k, v in self.scalars.items()}

    @property
    def transparent(self) -> bool:
        """True when the object must be blended (drawn after the opaque ones, sorted)."""
        if self.opacity < 1.0 or self.draw_mode == "transparent":
            return True
        return self.colors is not None and bool(np.any(self.colors[:, 3] < 1.0))

    @property
    def effective_opacity(self) -> float:
        """The opacity the shader multiplies alpha by."""
        if self.draw_mode == "transparent" and self.opacity >= 1.0 and (
                self.colors is None or bool(np.all(self.colors[:, 3] >= 1.0))):
            return TRANSPARENT_OPACITY
        return float(self.opacity)

    @property
    def edges(self) -> np.ndarray:
        """Line cells for wireframe: the explicit segments plus every triangle edge."""
        if self._edges is None:
            parts = [self.segments.astype(np.int64)]
            if len(self.triangles):
                parts.append(triangle_edges(self.triangles))
            self._edges = np.ascontiguousarray(np.concatenate(parts).astype(np.uint32))
        return self._edges

    def model(self) -> np.ndarray:
        """4x4 model matrix (object-local to room, column vectors)."""
        return np.asarray(self.transform, np.float64)

    def set_transform(self, transform: np.ndarray) -> None:
        """Place the object in the room by a 4x4 matrix (a 3D-only change: no upload)."""
        m = np.asarray(transform, np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ClientError(f"object {self.object_id!r}: transform must be a finite 4x4 matrix")
        self.transform = m

    def set_positions(self, positions: np.ndarray) -> None:
        """New vertex positions for the same topology (N must not change)."""
        p = _positions(positions, self.object_id)
        if len(p) != len(self.positions):
            raise ClientError(f"object {self.object_id!r}: {len(p)} positions for a mesh of "
                              f"{len(self.positions)} vertices (revision {self.revision})")
        self.positions = p
        self.positions_version += 1

    def set_attribute(self, name: str, values: np.ndarray) -> None:
        """Replace per-vertex colours, intensities or a scalar with new values."""
        n = len(self.positions)
        if name == "colors":
            self.colors = _colors(values, n, self.object_id)
        elif name == "intensity":
            self.intensity = _per_vertex(values, n, self.object_id, "intensity")
        else:
            self.scalars[name] = _per_vertex(values, n, self.object_id, f"scalar {name!r}")
        self.attributes_version += 1


def _positions(p: np.ndarray, oid: str) -> np.ndarray:
    p = np.asarray(p)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ClientError(f"object {oid!r}: positions must have shape (N, 3), got {p.shape}")
    p = np.ascontiguousarray(p, dtype=np.float32)
    if not np.all(np.isfinite(p)):
        raise ClientError(f"object {oid!r}: positions contain NaN or infinity")
    return p


def _indices(a: np.ndarray, k: int, n: int, oid: str, what: str) -> np.ndarray:
    a = np.asarray(a)
    if a.size == 0:
        return np.zeros((0, k), np.uint32)
    a = a.reshape(-1, k) if a.ndim == 1 and k == 1 else a
    if a.ndim != 2 or a.shape[1] != k:
        raise ClientError(f"object {oid!r}: {what} must have shape (M, {k}), got {a.shape}")
    if a.min() < 0 or a.max() >= n:
        raise ClientError(f"object {oid!r}: {what} index out of range 0..{n - 1}")
    return np.ascontiguousarray(a, dtype=np.uint32)


def _colors(c: np.ndarray, n: int, oid: str) -> np.ndarray:
    c = np.asarray(c)
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 4):
        raise ClientError(f"object {oid!r}: colors must have shape ({n}, 3|4), got {c.shape}")
    if c.dtype == np.uint8:  # 8-bit colours on the wire
        c = c.astype(np.float32) / 255.0
    c = np.asarray(c, np.float32)
    if c.shape[1] == 3:
        c = np.concatenate([c, np.ones((n, 1), np.float32)], axis=1)
    return np.ascontiguousarray(c)


def _per_vertex(v: np.ndarray, n: int, oid: str, what: str) -> np.ndarray:
    v = np.ascontiguousarray(np.asarray(v, np.float32).reshape(-1))
    if v.shape != (n,):
        raise ClientError(f"object {oid!r}: {what} must have {n} values, got {v.shape}")
    return v


@dataclass
class ClientScene:
    """Everything one frame shows: objects, the tracked head and eyes, the status of the link."""

    objects: dict[str, DrawObject] = field(default_factory=dict)
    head_position: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.6, 0.6]))
    head_quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0, 0, 0]))
    eyes: tuple[np.ndarray, np.ndarray] | None = None  # (left, right) from the frame
    tracking: str = "ok"  # "ok" | "lost"
    connected: bool = False
    frame_id: int = -1
    sensor_time: float = 0.0
    sent_time: float = 0.0
    server_info: dict = field(default_factory=dict)

    def eye(self, which: str, separation: float | None) -> np.ndarray:
        """Position of the 'left', 'right' or 'centre' eye in the room frame.

        With a configured `separation` the eyes are placed about the tracked head; without one
        the frame's own eye positions are used (falling back to 64 mm about the head).
        """
        head = np.asarray(self.head_position, np.float64)
        if which == "centre":
            return head
        if separation is None and self.eyes is not None:
            return np.asarray(self.eyes[0 if which == "left" else 1], np.float64)
        from client.offaxis import eye_positions

        left, right = eye_positions(head, self.head_quaternion,
                                    0.064 if separation is None else separation)
        return left if which == "left" else right

    def add(self, obj: DrawObject) -> None:
        """Add or replace an object (a new revision replaces topology and attributes)."""
        self.objects[obj.object_id] = obj
