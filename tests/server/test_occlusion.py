"""4D occlusion of projected solids: the scene's FACING cut against the voxel w-buffer."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from server.fourd.mesh import Mesh4
from server.fourd.normals import lit_part
from server.fourd.shapes import registry
from server.fourd.view import View4
from server.fourd.wbuffer import wbuffer_render
from server.parts import FACING
from server.scene import Scene
from server.scene_config import SceneConfig
from tests.server.test_scene import output, random_frame

VOXELS = 48


def _sheets(name: str, resolution: int, view: View4, **params):
    """The object's solid as the scene holds it, and the scene's FACING of each vertex."""
    shape = registry.build(name, resolution, **params)
    mesh, normals = lit_part(shape, "solid")
    used = np.unique(mesh.cells)  # the scene keeps only the vertices the cells use, in order
    mesh = Mesh4(mesh.vertices[used], np.searchsorted(used, mesh.cells), normals=normals[used])
    scene = Scene(SceneConfig(object_name=name, resolution=resolution, params=params))
    geometry = scene.compute(view, light="diffuse", occlusion=True)
    facing = geometry["solid"].scalars[FACING]
    assert len(facing) == len(mesh.vertices)  # one value per vertex of the solid, in order
    return mesh, facing


def _render(mesh: Mesh4, cells: np.ndarray, view: View4, bounds):
    # the solid's own normals, so a subset of its cells is lit as the whole is
    return wbuffer_render(Mesh4(mesh.vertices, cells, normals=mesh.normals), view,
                          resolution=VOXELS, bounds=bounds)


def _bounds(mesh: Mesh4, view: View4):
    from server.fourd.wbuffer import project_to_view_volume

    p3, _ = project_to_view_volume(mesh.vertices, view)
    lo, hi = p3.min(axis=0), p3.max(axis=0)
    voxel = float((hi - lo).max()) * 1.02 / VOXELS
    return lo - 0.01 * (hi - lo), voxel


@pytest.mark.parametrize(("name", "resolution", "params", "seed"), [
    ("3-sphere", 6, {}, 1), ("superquadric", 8, {"g": 3.0}, 2), ("superquadric", 8,
                                                                 {"g": 10.0}, 3),
    ("flat-torus", 12, {}, 4), ("knotted-sphere", 24, {}, 5), ("steiner", 24, {}, 10)])
def test_the_cut_sheet_is_hidden_behind_a_nearer_one_on_every_voxel(name, resolution, params,
                                                                   seed):
    # A closed solid: a line of sight leaves it through the sheet turned away from the eye, so
    # what FACING < 0 cuts is never the w-buffer's nearest sample.
    view = View4(frame=random_frame(seed), eye_distance=4.0)
    mesh, facing = _sheets(name, resolution, view, **params)
    cut = mesh.cells[(facing[mesh.cells] < 0).all(axis=1)]
    assert len(cut) > 0.3 * len(mesh.cells)
    bounds = _bounds(mesh, view)
    full = _render(mesh, mesh.cells, view, bounds)
    back = _render(mesh, cut, view, bounds)
    seen = back.occupied
    assert seen.sum() > 5000
    # Only where a line of sight grazes the fold contour, within a voxel of it, may a cut cell
    # tie with the nearest sample: a few voxels in 10^4 (the vertex normals are not the cells').
    hidden = full.depth[seen] < back.depth[seen]
    assert hidden.mean() > 1 - 1e-4


@pytest.mark.parametrize(("name", "params", "seed"), [
    ("3-sphere", {}, 6), ("superquadric", {"g": 3.0}, 7), ("superquadric", {"g": 10.0}, 8)])
def test_on_a_convex_solid_the_kept_sheet_is_the_wbuffer_image(name, params, seed):
    # Convex: every line of sight meets the solid twice, entering on the sheet FACING keeps,
    # so the kept sheet alone gives the w-buffer's image: the same voxels, depths and light.
    view = View4(frame=random_frame(seed), eye_distance=4.0)
    mesh, facing = _sheets(name, 8, view, **params)
    kept = mesh.cells[(facing[mesh.cells] > 0).any(axis=1)]  # the fold's cells belong to both
    bounds = _bounds(mesh, view)
    full = _render(mesh, mesh.cells, view, bounds)
    front = _render(mesh, kept, view, bounds)
    assert full.occupied.sum() > 20000
    assert (front.occupied != full.occupied).mean() < 1e-4  # a voxel or two on the fold
    same = front.occupied & full.occupied
    assert (front.depth[same] == full.depth[same]).mean() > 1 - 1e-4
    agree = np.isclose(front.intensity, full.intensity, atol=1e-6)
    assert agree.mean() > 1 - 1e-4


def test_occlusion_reaches_the_screens_as_a_clip_and_turns_off():
    view = View4(frame=random_frame(9), eye_distance=4.0)
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=4))
    on = scene.update(output(view, name="3-sphere"))
    solid = next(o for o in on.objects if o.object_id == "solid")
    assert solid.clip_scalar == FACING and FACING in on.meshes["solid"].scalars
    values = on.meshes["solid"].scalars[FACING]
    assert values.min() < -0.5 and values.max() > 0.5
    off = scene.update(dataclasses.replace(output(view, name="3-sphere"), occlusion=False))
    solid = next(o for o in off.objects if o.object_id == "solid")
    assert solid.clip_scalar is None and FACING not in solid.scalars
    # a transform-only frame keeps the cut
    again = scene.update(output(view, name="3-sphere"))
    turned = scene.update(dataclasses.replace(output(view, name="3-sphere"),
                                              lighting="off"))
    assert next(o for o in again.objects if o.object_id == "solid").clip_scalar == FACING
    assert next(o for o in turned.objects if o.object_id == "solid").clip_scalar == FACING
    # a slice has no farther sheet: nothing to cut
    sliced = scene.update(output(View4(frame=random_frame(9), mode="slice"), name="3-sphere"))
    assert all(o.clip_scalar is None for o in sliced.objects)
