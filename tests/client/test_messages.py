"""Protocol messages into the client's scene: meshes, frames, merging, bad and stale updates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from client.errors import ClientError
from client.messages import SceneUpdater, choose_colouring, merge_frames, mesh_object
from client.scene import ClientScene, tetrahedra_boundary, triangle_edges
from protocol.display import Frame, Mesh, decode, encode
from tests.client.displayserver import square_frame, square_mesh


def roundtrip(msg):
    return decode(encode(msg))


def test_mesh_and_frame_through_the_wire():
    scene = ClientScene()
    up = SceneUpdater(scene)
    up.mesh(roundtrip(square_mesh()))
    obj = scene.objects["square"]
    assert obj.triangles.shape == (2, 3) and obj.positions.dtype == np.float32
    np.testing.assert_allclose(obj.colors, 1.0)  # uint8 255 -> 1.0
    up.frame(roundtrip(square_frame(7, x=0.25, tracking="lost")))
    assert scene.frame_id == 7 and scene.tracking == "lost"
    np.testing.assert_allclose(obj.model()[:3, 3], [0.25, 1.5, -1.5])
    np.testing.assert_allclose(scene.eye("right", None), [0.032, 1.5, 1.0])
    assert obj.positions_version == 0  # a transform-only update uploads nothing
    up.frame(roundtrip(square_frame(8, positions=np.zeros((4, 3), np.float32))))
    assert obj.positions_version == 1 and not obj.positions.any()


def test_updates_for_unknown_or_wrong_revisions_are_counted_and_skipped():
    scene = ClientScene()
    up = SceneUpdater(scene)
    up.frame(roundtrip(square_frame(1)))
    assert up.stale_updates == 1 and not scene.objects
    up.mesh(roundtrip(square_mesh(revision=2)))
    up.frame(roundtrip(square_frame(2, revision=1)))
    assert up.stale_updates == 2
    # A right revision with a wrong vertex count is rejected, counted, and changes nothing.
    up.frame(roundtrip(square_frame(3, revision=2, positions=np.zeros((5, 3), np.float32))))
    assert up.bad_updates == 1 and scene.objects["square"].positions.any()


def test_merge_keeps_positions_of_a_skipped_frame():
    older = square_frame(1, positions=np.full((4, 3), 2.0, np.float32))
    newer = square_frame(2, x=1.0)
    merged = merge_frames(older, newer)
    assert merged.frame_id == 2
    (u,) = merged.objects
    np.testing.assert_allclose(u.positions, 2.0)
    np.testing.assert_allclose(np.asarray(u.transform)[0, 3], 1.0)


def test_cells_of_every_kind():
    pos = np.random.default_rng(1).normal(size=(5, 3)).astype(np.float32)
    tets = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    obj = mesh_object(Mesh(object_id="t", revision=1, cells=tets, positions=pos,
                           scalars={"intensity": np.linspace(0, 1, 5), "w": np.arange(5.0)}))
    # Two tets sharing a face: 8 faces, the shared one is interior.
    assert len(obj.triangles) == 6
    assert {tuple(sorted(f)) for f in obj.triangles.tolist()} == {
        (0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 4), (1, 3, 4), (2, 3, 4)}
    np.testing.assert_allclose(obj.intensity, np.linspace(0, 1, 5))
    assert "intensity" not in obj.scalars
    c = choose_colouring("w_depth", obj, legend=True)
    assert (c.mode, c.scalar, c.lo, c.hi, c.legend) == ("scalar", "w", 0.0, 4.0, True)
    assert choose_colouring("lighting", obj, True).mode == "vertex"
    assert choose_colouring("flat", obj, True).mode == "flat"
    segs = mesh_object(Mesh(object_id="s", revision=1, cells=np.array([[0, 1], [1, 2]]),
                            positions=pos))
    assert segs.segments.shape == (2, 2) and len(segs.triangles) == 0
    pts = mesh_object(Mesh(object_id="p", revision=1, cells=np.arange(5).reshape(5, 1),
                           positions=pos))
    assert pts.points.tolist() == [0, 1, 2, 3, 4]


def test_edges_and_boundary_helpers():
    edges = triangle_edges(np.array([[0, 1, 2], [0, 2, 3]]))
    assert edges.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [2, 3]]
    assert len(tetrahedra_boundary(np.array([[0, 1, 2, 3]]))) == 4


def slice_mesh(depth: float = 0.5) -> Mesh:
    """The square as a slice whose only scalar, its depth, is constant over the object."""
    m = square_mesh()
    return dataclasses.replace(m, scalars={"slice_depth": np.full(4, depth, np.float32)})


def frame_with(frame_id: int, **update) -> Frame:
    """square_frame with the square's update given these ObjectUpdate fields."""
    f = square_frame(frame_id)
    (u,) = f.objects
    return dataclasses.replace(f, objects=[dataclasses.replace(u, **update)])


def test_choose_colouring_takes_range_and_map_from_an_object_update():
    obj = mesh_object(roundtrip(slice_mesh(0.5)))
    u = roundtrip(frame_with(1, coloring="scalar", color_range=np.array([0.0, 2.0]),
                             color_map="blue-yellow")).objects[0]
    c = choose_colouring(u.coloring, obj, True, u.color_range, u.color_map)
    assert (c.mode, c.scalar, c.lo, c.hi, c.legend, c.color_map) == (
        "scalar", "slice_depth", 0.0, 2.0, True, "blue-yellow")
    # Absent: the scalar's own range and the default map, as before.
    plain = roundtrip(frame_with(2, coloring="scalar")).objects[0]
    assert plain.color_range is None and plain.color_map == "hue"
    c = choose_colouring(plain.coloring, obj, False, plain.color_range, plain.color_map)
    assert (c.scalar, c.lo, c.hi, c.color_map) == ("slice_depth", 0.5, 0.5, "hue")
    # w_depth hues too, so it honours a range and map as well.
    c = choose_colouring("w_depth", obj, False, np.array([-1.0, 1.0]), "blue-yellow")
    assert (c.mode, c.lo, c.hi, c.color_map) == ("scalar", -1.0, 1.0, "blue-yellow")
    assert choose_colouring("scalar", obj, False, None, "no-such-map").color_map == "hue"
    # Colourings that hue nothing carry no range; lit3d is its own mode.
    assert choose_colouring("lit3d", obj, True, np.array([0.0, 2.0])).mode == "lit3d"
    assert choose_colouring("lighting", obj, True, np.array([0.0, 2.0])).mode == "vertex"
    with pytest.raises(ClientError, match="color_range"):
        choose_colouring("scalar", obj, True, np.array([0.0, np.inf]))


def test_a_change_of_range_alone_recolours_and_a_bad_range_is_counted():
    scene = ClientScene()
    up = SceneUpdater(scene)
    up.mesh(roundtrip(slice_mesh(0.5)))
    obj = scene.objects["square"]
    up.frame(roundtrip(frame_with(1, coloring="scalar", color_range=np.array([0.0, 2.0]))))
    assert (obj.colouring.scalar, obj.colouring.lo, obj.colouring.hi) == ("slice_depth", 0, 2)
    # Transform-only frames, same scalar, no new values: only the range (then the map) moves.
    up.frame(roundtrip(frame_with(2, coloring="scalar", color_range=np.array([0.0, 4.0]))))
    assert (obj.colouring.lo, obj.colouring.hi, obj.colouring.color_map) == (0, 4, "hue")
    up.frame(roundtrip(frame_with(3, coloring="scalar", color_range=np.array([0.0, 4.0]),
                                  color_map="blue-yellow")))
    assert obj.colouring.color_map == "blue-yellow"
    up.frame(roundtrip(frame_with(4, coloring="scalar")))  # back to the scalar's own range
    assert (obj.colouring.lo, obj.colouring.hi, obj.colouring.color_map) == (0.5, 0.5, "hue")
    up.frame(roundtrip(frame_with(5, coloring="lit3d")))
    assert obj.colouring.mode == "lit3d"
    # Not through the wire (whose decoder would refuse it): a client-side check all the same.
    up.frame(frame_with(6, coloring="scalar", color_range=np.array([np.nan, 1.0])))
    assert up.bad_updates == 1 and obj.colouring.mode == "lit3d"


def test_an_empty_section_with_scalars_gets_a_colouring():
    empty = mesh_object(Mesh(object_id="s", revision=1, cells=np.zeros((0, 3), np.uint32),
                             positions=np.zeros((0, 3), np.float32),
                             scalars={"slice_depth": np.zeros(0, np.float32)}))
    c = choose_colouring("scalar", empty, True)
    assert (c.mode, c.scalar, c.lo, c.hi) == ("scalar", "slice_depth", 0.0, 1.0)


def test_a_clip_scalar_travels_is_kept_by_a_new_revision_and_never_colours():
    scene = ClientScene()
    up = SceneUpdater(scene)
    m = square_mesh()
    up.mesh(roundtrip(dataclasses.replace(m, scalars={
        "4D facing": np.array([-1, 1, 1, -1], np.float32), "w": np.arange(4, dtype=np.float32)})))
    obj = scene.objects["square"]
    up.frame(roundtrip(frame_with(1, coloring="scalar", clip_scalar="4D facing")))
    assert obj.clip == "4D facing" and obj.colouring.scalar == "w"
    up.mesh(roundtrip(dataclasses.replace(m, revision=m.revision + 1)))
    assert scene.objects["square"].clip == "4D facing"  # until a frame says otherwise
    up.frame(roundtrip(dataclasses.replace(frame_with(2), objects=[dataclasses.replace(
        frame_with(2).objects[0], revision=m.revision + 1)])))
    assert scene.objects["square"].clip == ""
