"""What the screens hold: each object's topology revision, sent once, and parts to hide.

A screen keeps each object's cells (a `mesh` message) until a new revision replaces them; a
frame's `ObjectUpdate` then carries positions and scalars only when the topology changed, and
its transform every frame. An object that leaves the scene (another object, another mode) is
told "invisible" for a while, so that a screen which skipped frames still hides it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from protocol.display import Mesh, ObjectUpdate
from server.fourd.mesh import Mesh3
from server.parts import Look

#: Frames a part that left the scene keeps being told "invisible".
HIDE_FRAMES = 160


class Revisions:
    """Per object id: the cells the screens hold and their revision; see the module docstring."""

    def __init__(self, positions_dtype: str = "float32") -> None:
        self._dtype = np.float16 if positions_dtype == "float16" else np.float32
        self._revision: dict[str, int] = {}
        self._cells: dict[str, np.ndarray] = {}
        self._hidden: dict[str, int] = {}  # object id -> frames left to send "invisible"
        self._objects: list[ObjectUpdate] = []
        self.topology_sent = 0

    def publish(self, geometry: dict[str, Mesh3], looks: dict[str, Look]) -> dict[str, Mesh]:
        """Recomputed geometry in: the `mesh` messages screens need first (new topology); the
        objects' updates are kept for `frame`."""
        meshes: dict[str, Mesh] = {}
        objects: list[ObjectUpdate] = []
        for oid, mesh3 in geometry.items():
            look = looks[oid]
            positions = mesh3.vertices.astype(self._dtype)
            held = self._cells.get(oid)
            same = held is not None and (held is mesh3.cells or (
                held.shape == mesh3.cells.shape and np.array_equal(held, mesh3.cells)))
            revision = self._revision.get(oid, 0)
            if not same:
                revision += 1
                self._revision[oid] = revision
                self._cells[oid] = mesh3.cells
                index_dtype = np.uint16 if len(positions) < 65536 else np.uint32
                meshes[oid] = Mesh(object_id=oid, revision=revision,
                                   cells=mesh3.cells.astype(index_dtype), positions=positions,
                                   colors=look.colors, scalars=look.scalars, name=mesh3.name)
                self.topology_sent += 1
            objects.append(ObjectUpdate(
                object_id=oid, revision=revision,
                positions=positions if same else None,
                colors=look.colors if same else None,
                scalars=look.scalars if same else {},
                draw_mode=look.draw_mode, coloring=look.coloring, color_map=look.color_map,
                color_range=None if look.color_range is None else np.asarray(look.color_range,
                                                                             float),
                clip_scalar=look.clip_scalar,
            ))
            self._hidden.pop(oid, None)
        for oid in list(self._cells):
            if oid not in geometry:
                self._hidden[oid] = HIDE_FRAMES
                del self._cells[oid]
        self._objects = objects
        return meshes

    def frame(self, transform: np.ndarray, recomputed: bool) -> list[ObjectUpdate]:
        """This frame's object updates: the published ones (in full after a recompute, else
        their style alone) under `transform`, then the parts still to hide."""
        objects = [replace(o, transform=transform) if recomputed else ObjectUpdate(
            o.object_id, o.revision, transform=transform, draw_mode=o.draw_mode,
            coloring=o.coloring, color_range=o.color_range, color_map=o.color_map,
            clip_scalar=o.clip_scalar) for o in self._objects]
        for oid in list(self._hidden):
            objects.append(ObjectUpdate(oid, self._revision.get(oid, 0), visible=False))
            self._hidden[oid] -= 1
            if self._hidden[oid] <= 0:
                del self._hidden[oid]
        return objects
