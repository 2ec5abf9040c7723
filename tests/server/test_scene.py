"""The scene against direct calls of the geometry core, and what it sends when."""

from __future__ import annotations

import dataclasses
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import numpy as np
import pytest

from server.fourd.lighting import LightingParams, light_mesh4
from server.fourd.mesh import Mesh4
from server.fourd.projection import project
from server.fourd.shapes import registry
from server.fourd.slicing import slice_mesh
from server.fourd.transforms import rotation
from server.fourd.view import View4
from server.lod import QUICK_CELLS, QUICK_WAIT_S
from server.mapping.output import MappingOutput
from server.parts import PRESENTATION_TURN
from server.scene import Scene
from server.scene_config import SceneConfig, SceneError


def random_frame(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(4, 4)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[0] = -q[0]
    return q


def output(view: View4, *, name: str = "tesseract", rot: np.ndarray | None = None,
           trans: np.ndarray | None = None, draw_mode: str = "polygon",
           lighting: str = "diffuse") -> MappingOutput:
    return MappingOutput(
        view=view, sequence=0, time=0.0,
        object_rotation=np.eye(4) if rot is None else rot,
        object_translation=np.zeros(4) if trans is None else trans,
        object_name=name, draw_mode=draw_mode, lighting=lighting, tracking="ok", frozen=False,
        head_position_m=np.array([0.0, 1.6, 0.0]), head_quaternion_wxyz=np.array([1.0, 0, 0, 0]),
        eye_left_m=np.array([-0.032, 1.6, 0.0]), eye_right_m=np.array([0.032, 1.6, 0.0]),
        rejected=0,
    )


def sorted_rows(a: np.ndarray) -> np.ndarray:
    a = np.round(np.asarray(a, dtype=np.float64), 9)
    return a[np.lexsort(a.T[::-1])]


@pytest.mark.parametrize("seed", range(4))
def test_tesseract_projection_equals_the_core(seed):
    scene = Scene(SceneConfig())
    view = View4(frame=random_frame(seed), eye_distance=3.5)
    geometry = scene.compute(view)
    shape = registry.build("tesseract")
    assert set(geometry) == {"faces", "edges"}  # a polytope shows its faces and edges
    for part in ("faces", "edges"):
        direct = project(shape.meshes[part], view).mesh
        np.testing.assert_allclose(geometry[part].vertices, direct.vertices, atol=1e-12)
        np.testing.assert_array_equal(geometry[part].cells, direct.cells)
        np.testing.assert_allclose(geometry[part].scalars["depth"], direct.scalars["depth4"])


def test_lit_projection_equals_the_core_with_an_object_transform():
    shape = registry.build("3-sphere", 3)
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3, light_frame="world",
                              light=LightingParams()))
    rot = rotation("xw", 0.7).matrix5()[:4, :4] @ rotation("yz", -0.3).matrix5()[:4, :4]
    trans = np.array([0.1, -0.2, 0.05, 0.3])
    view = View4(frame=random_frame(7), eye_distance=4.0)
    scene.update(output(view, name="3-sphere", rot=rot, trans=trans, lighting="specular"))
    mine = scene.geometry["solid"]
    normals = shape.primary.normals  # the 3-sphere carries its exact normals: they turn along
    moved = Mesh4(shape.primary.vertices @ rot.T + trans, shape.primary.cells,
                  normals=None if normals is None else normals @ rot.T)
    lit = light_mesh4(moved, view, LightingParams())
    direct = project(lit, view).mesh
    np.testing.assert_allclose(mine.vertices, direct.vertices, atol=1e-10)
    np.testing.assert_allclose(mine.scalars["intensity"], direct.scalars["intensity"],
                               atol=1e-9)
    # Triangles: every face of the tetrahedra once (a screen draws triangles).
    assert mine.cell_size == 3 and len(mine.cells) < 4 * len(shape.primary.cells)


def test_view_light_rides_with_the_walker_to_the_antipode():
    # Lit in the view frame, the side of the 3-sphere that faces the eye is lit the same at
    # home and at the antipode; a world-fixed light leaves the antipode's view dark there.
    home = View4(frame=np.eye(4), eye_distance=4.0)
    antipode = View4(frame=np.diag([1.0, -1.0, 1.0, -1.0]), eye_distance=4.0)  # n = -w
    light = LightingParams(light_dir=(0.0, 0.0, 0.0, 1.0), specular=0.0)
    facing = {}
    for frame_kind in ("view", "world"):
        for name, view in (("home", home), ("antipode", antipode)):
            scene = Scene(SceneConfig(object_name="3-sphere", resolution=3, light=light,
                                      light_frame=frame_kind))
            scene.update(output(view, name="3-sphere"))
            mesh = scene.geometry["solid"]
            nearest = np.argmax(mesh.scalars["depth"] == mesh.scalars["depth"].min())
            facing[frame_kind, name] = mesh.scalars["intensity"][nearest]
    assert facing["view", "home"] > 0.8  # the coarse mesh's vertex nearest the eye
    assert facing["view", "antipode"] == pytest.approx(facing["view", "home"], abs=1e-9)
    assert facing["world", "antipode"] == 0.0


@pytest.mark.parametrize("depth", [0.0, 0.37, -0.6])
def test_slice_equals_the_core_with_an_object_transform(depth):
    shape = registry.build("3-sphere", 3)
    rot = rotation("xy", 0.4).matrix5()[:4, :4] @ rotation("zw", 1.1).matrix5()[:4, :4]
    trans = np.array([0.0, 0.1, -0.1, 0.2])
    view = View4(frame=random_frame(3), mode="slice", slice_depth=depth)
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3))
    scene.update(output(view, name="3-sphere", rot=rot, trans=trans))
    mine = scene.geometry["solid"]
    moved = Mesh4(shape.primary.vertices @ rot.T + trans, shape.primary.cells)
    direct = slice_mesh(moved, view)
    assert len(mine.cells) == len(direct.cells) > 0
    np.testing.assert_allclose(sorted_rows(mine.vertices), sorted_rows(direct.vertices),
                               atol=1e-8)
    tri_mine = sorted_rows(np.sort(np.round(mine.vertices[mine.cells], 8).reshape(-1, 9), 1))
    tri_core = sorted_rows(np.sort(np.round(direct.vertices[direct.cells], 8).reshape(-1, 9), 1))
    np.testing.assert_allclose(tri_mine, tri_core, atol=1e-7)
    # A section of the unit 3-sphere at depth d is a 2-sphere of radius sqrt(1 - d'^2), where
    # d' is the depth of the moved sphere's centre; its lit intensity is in [0, 2].
    centre = view.frame[3] @ trans
    radius = np.sqrt(1 - (depth - centre) ** 2)
    r = np.linalg.norm(mine.vertices - view.frame[:3] @ trans, axis=1)
    assert np.all(r <= radius + 1e-9) and np.all(r >= radius - shape.error - 1e-9)
    assert np.all((mine.scalars["intensity"] >= 0) & (mine.scalars["intensity"] <= 2.0))


def test_topology_once_then_positions_only():
    scene = Scene(SceneConfig())
    first = scene.update(output(View4(frame=random_frame(1))))
    assert set(first.meshes) == {"faces", "edges"} and first.recomputed
    mesh = first.meshes["faces"]
    assert mesh.revision == 1 and mesh.cells.dtype == np.uint16
    assert all(o.positions is None for o in first.objects)  # positions came with the mesh
    second = scene.update(output(View4(frame=random_frame(2))))
    assert second.meshes == {} and second.recomputed
    faces = next(o for o in second.objects if o.object_id == "faces")
    assert faces.revision == 1 and faces.positions.shape == (16, 3)
    expected = project(registry.build("tesseract").meshes["faces"],
                       View4(frame=random_frame(2))).mesh.vertices
    np.testing.assert_allclose(faces.positions, expected.astype(np.float32))


def test_a_3d_only_change_is_a_transform_and_no_geometry():
    scene = Scene(SceneConfig(size_m=0.1, center_m=(0.0, 1.2, -0.5)))
    frame = random_frame(5)
    scene.update(output(View4(frame=frame)))
    r3 = rotation("xy", 0.5).matrix5()[:3, :3]
    turned = scene.update(output(View4(frame=frame, rotation3=r3, scale=2.0)))
    assert not turned.recomputed and turned.meshes == {}
    for obj in turned.objects:
        assert obj.positions is None and not obj.scalars
        expected = np.eye(4)
        expected[:3, :3] = 0.1 * 2.0 * r3 @ PRESENTATION_TURN  # shown turned, as the papers
        expected[:3, 3] = (0.0, 1.2, -0.5)
        np.testing.assert_allclose(obj.transform, expected)
    assert scene.stats.transform_only == 1 and scene.stats.recomputed == 1


def test_a_moving_slice_sends_new_topology():
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3))
    revisions = []
    for depth in (0.0, 0.2, 0.4):
        up = scene.update(output(View4(frame=random_frame(0), mode="slice", slice_depth=depth),
                                 name="3-sphere"))
        assert set(up.meshes) == {"solid"}
        revisions.append(up.meshes["solid"].revision)
    assert revisions == [1, 2, 3]


@pytest.mark.parametrize("margin", [1.0, 1.25, 2.0])
def test_level_of_detail_is_the_coarsest_under_the_pixel_bound(margin):
    # 50 px per object unit: eye at 4, radius 1, so the magnification is 4/3.
    cfg = SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1, max_error_px=2.0,
                      lod_margin=margin)
    scene = Scene(cfg)
    view = View4(frame=np.eye(4), eye_distance=4.0)
    scene.update(output(view, name="3-sphere"))
    factor = (4.0 / 3.0) * 0.1 * 500.0
    n = scene.stats.resolution
    aim = 2.0 / margin  # the coarsest under the bound with the margin's headroom
    assert registry.error_at("3-sphere", n) * factor <= aim
    assert registry.error_at("3-sphere", n - 1) * factor > aim
    assert scene.stats.error_px == pytest.approx(registry.error_at("3-sphere", n) * factor)
    # Twice as big on the screen: finer.
    scene.update(output(View4(frame=np.eye(4), eye_distance=4.0, scale=2.0), name="3-sphere"))
    finer = scene.stats.resolution
    assert finer > n and registry.error_at("3-sphere", finer) * factor * 2 <= aim
    # Back to scale 1: the finer mesh is within the hysteresis (not 4x too fine): it stays.
    scene.update(output(view, name="3-sphere"))
    assert scene.stats.resolution == finer


#: A display rate no frame budget binds at: tests of the order of builds, not of the budget.
UNBOUND_HZ = 0.01


@pytest.fixture
def no_quick_wait(monkeypatch):
    """A quick mesh's level is ordered at once (no display to wait for)."""
    monkeypatch.setattr("server.scene.QUICK_WAIT_S", 0.0)


class HeldExecutor(Executor):
    """Runs what is submitted only when told to: a build that takes as long as a test wants."""

    def __init__(self) -> None:
        self.jobs: list[tuple[Future, object, tuple]] = []

    def submit(self, fn, /, *args, **kwargs):
        future = Future()
        self.jobs.append((future, fn, args))
        return future

    def finish(self) -> None:
        for future, fn, args in self.jobs:
            future.set_result(fn(*args))
        self.jobs = []


def held_sphere_scene(max_error_px: float = 2.0) -> tuple[Scene, HeldExecutor, int]:
    """A 3-sphere scene whose levels of detail build on a held executor, settled at its level
    for the view at scale 1; and that level's resolution."""
    cfg = SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1, display_hz=UNBOUND_HZ,
                      max_error_px=max_error_px)
    builder = HeldExecutor()
    scene = Scene(cfg, builder=builder)
    settle(scene, builder, at_scale(1.0))
    return scene, builder, scene.stats.resolution


def settle(scene: Scene, builder: HeldExecutor, out: MappingOutput) -> None:
    """Update and let the builder finish until the scene asks for no more builds."""
    scene.update(out)
    while builder.jobs:
        builder.finish()
        scene.update(out)


@pytest.mark.usefixtures("no_quick_wait")
def test_a_new_object_shows_a_quick_mesh_first_then_its_level_of_detail():
    """Every build runs on the builder: no frame waits for one."""
    cfg = SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1, display_hz=UNBOUND_HZ,
                      max_error_px=0.5)
    builder = HeldExecutor()
    scene = Scene(cfg, builder=builder)
    update = scene.update(at_scale(1.0))  # nothing built yet: nothing drawn, one build ordered
    assert not update.objects and not update.meshes and scene.shape is None
    assert scene.stats.building and len(builder.jobs) == 1
    builder.finish()
    update = scene.update(at_scale(1.0))  # the quick mesh, its level ordered
    quick = scene.stats.resolution
    assert scene.stats.cells <= 2 * QUICK_CELLS and "solid" in update.meshes
    assert scene.stats.building and len(builder.jobs) == 1
    builder.finish()
    scene.update(at_scale(1.0))
    level = scene.stats.resolution
    assert level > quick and scene.stats.error_px <= 0.5
    assert scene.stats.cells > QUICK_CELLS and not scene.stats.building


def test_a_quick_mesh_s_level_waits_for_the_displays_first_report():
    """With a builder beside the frames, the level of a new object is ordered once a display
    has said what it can draw (or after QUICK_WAIT_S with none): never in the dark."""
    cfg = SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1, max_error_px=0.5)
    builder = HeldExecutor()
    scene = Scene(cfg, builder=builder)
    scene.update(at_scale(1.0), now=0.0)
    builder.finish()
    scene.update(at_scale(1.0), now=0.1)  # the quick mesh is shown: no level ordered yet
    quick_cells = scene.stats.cells
    assert not builder.jobs and scene.level.quick
    scene.report_render(1, quick_cells, 12.5 * 4, now=0.2)  # a display four periods behind
    scene.update(at_scale(1.0), now=0.2)
    assert len(builder.jobs) == 1
    builder.finish()
    scene.update(at_scale(1.0), now=0.3)
    assert scene.stats.bound == "budget" and scene.stats.cells < quick_cells
    other = Scene(cfg, builder=(held := HeldExecutor()))
    other.update(at_scale(1.0), now=0.0)
    held.finish()
    other.update(at_scale(1.0), now=0.5)
    assert not held.jobs
    other.update(at_scale(1.0), now=0.5 + QUICK_WAIT_S)  # no display said anything: go on
    assert len(held.jobs) == 1


def at_scale(scale: float) -> MappingOutput:
    """The 3-sphere seen from eye distance 4 at a 3D scale (bigger on screen: finer needed)."""
    return output(View4(frame=np.eye(4), eye_distance=4.0, scale=scale), name="3-sphere")


@pytest.mark.usefixtures("no_quick_wait")
def test_a_new_level_of_detail_is_built_beside_the_mesh_in_use():
    scene, builder, n = held_sphere_scene()
    assert not builder.jobs and not scene.stats.building
    builds = scene.stats.lod_builds
    near = at_scale(2.0).view  # finer needed
    for _ in range(3):  # while it builds, frames keep the mesh in use: one build, no pile-up
        update = scene.update(at_scale(2.0))
        assert scene.stats.resolution == n and scene.stats.building
        assert not update.meshes  # same topology: nothing new to send
    assert len(builder.jobs) == 1
    coarse = registry.build("3-sphere", n).primary
    drawn = scene.geometry["solid"].vertices
    np.testing.assert_allclose(drawn, project(coarse, near).mesh.vertices, atol=1e-12)
    builder.finish()
    update = scene.update(at_scale(2.0))  # swapped in at the next frame
    finer = scene.stats.resolution
    assert finer > n and scene.stats.lod_builds == builds + 1 and not scene.stats.building
    assert registry.error_at("3-sphere", finer) * (4.0 / 3.0) * 0.1 * 500.0 * 2 <= 2.0
    assert "solid" in update.meshes  # its topology goes out once
    direct = project(registry.build("3-sphere", finer).primary, near).mesh
    np.testing.assert_allclose(scene.geometry["solid"].vertices, direct.vertices, atol=1e-12)


@pytest.mark.usefixtures("no_quick_wait")
def test_a_level_of_detail_built_for_a_view_that_moved_on_is_not_used():
    scene, builder, n = held_sphere_scene(max_error_px=8.0)
    builds = scene.stats.lod_builds
    scene.update(at_scale(16.0))
    scene.update(at_scale(2.0))
    builder.finish()  # built for scale 16: far finer than scale 2 needs (past the hysteresis)
    scene.update(at_scale(2.0))
    assert scene.stats.resolution == n and scene.stats.lod_builds == builds
    assert len(builder.jobs) == 1  # asked again, for the view as it is now
    builder.finish()
    scene.update(at_scale(2.0))
    assert scene.stats.resolution > n and scene.stats.lod_builds == builds + 1


@pytest.mark.usefixtures("no_quick_wait")
def test_a_failed_background_build_keeps_the_mesh_in_use():
    scene, builder, n = held_sphere_scene()
    near = at_scale(2.0)
    scene.update(near)
    future, _, _ = builder.jobs.pop()
    future.set_exception(MemoryError("no room for the finer mesh"))
    update = scene.update(near)  # reported up once; the frame goes on with the mesh in use
    assert "no room for the finer mesh" in update.level_failed and update.objects
    for _ in range(3):  # then frames go on with the mesh in use, asking for no other build
        assert scene.update(near).level_failed is None
        assert scene.stats.resolution == n
    assert not builder.jobs


@pytest.mark.usefixtures("no_quick_wait")
def test_level_of_detail_on_a_real_builder_thread():
    cfg = SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1, display_hz=UNBOUND_HZ,
                      max_error_px=2.0)
    with ThreadPoolExecutor(1) as pool:
        scene = Scene(cfg, builder=pool)
        view = View4(frame=np.eye(4), eye_distance=4.0)
        for _ in range(3):  # the quick mesh, then its level
            scene.update(output(view, name="3-sphere"))
            assert scene.wait_for_builds(timeout=60)
        scene.update(output(view, name="3-sphere"))
        assert not scene.stats.building
        n, builds = scene.stats.resolution, scene.stats.lod_builds
        near = View4(frame=np.eye(4), eye_distance=4.0, scale=2.0)
        scene.update(output(near, name="3-sphere"))
        assert scene.wait_for_builds(timeout=60)
        scene.update(output(near, name="3-sphere"))
        assert scene.stats.resolution > n and scene.stats.lod_builds == builds + 1


def test_a_finer_mesh_is_started_before_the_bound_is_crossed():
    """Stepping closer a little at a time: the mesh in use is replaced while its error is
    still under the bound (at bound / sqrt(margin)), never after crossing it."""
    cfg = SceneConfig(object_name="3-sphere", px_per_m=500.0, size_m=0.1, max_error_px=2.0)
    scene = Scene(cfg)
    worst = 0.0
    for scale in np.linspace(1.0, 3.0, 60):
        scene.update(output(View4(frame=np.eye(4), eye_distance=4.0, scale=float(scale)),
                            name="3-sphere"))
        worst = max(worst, scene.stats.error_px)
    assert scene.stats.resolution > 3
    assert worst <= 2.0 / np.sqrt(cfg.lod_margin) + 1e-12


def test_the_level_of_detail_search_builds_no_mesh_twice(monkeypatch):
    built: list[tuple[str, int | None]] = []
    real_build = registry.build

    def counting_build(name, resolution=None, **params):
        built.append((name, resolution))
        return real_build(name, resolution, **params)

    monkeypatch.setattr(registry, "build", counting_build)
    cfg = SceneConfig(object_name="superquadric", px_per_m=500.0, size_m=0.1, max_error_px=2.0)
    scene = Scene(cfg)
    for scale in (1.0, 2.0, 3.0):  # a first level, then two finer ones
        scene.update(output(View4(frame=np.eye(4), eye_distance=4.0, scale=scale),
                            name="superquadric"))
    assert len(set(built)) >= 3
    assert len(built) == len(set(built)), built  # each (object, resolution) built once


def test_cell_budget_caps_the_level_of_detail():
    cfg = SceneConfig(object_name="3-sphere", px_per_m=1e6, max_cells=3000)
    scene = Scene(cfg)
    scene.update(output(View4(), name="3-sphere"))
    assert scene.stats.cells <= 3000
    assert scene.stats.error_px > cfg.max_error_px  # reported honestly, above the bound


def test_switching_object_hides_the_parts_that_went():
    scene = Scene(SceneConfig(resolution=2))
    scene.update(output(View4(), name="tesseract"))
    up = scene.update(output(View4(), name="3-sphere"))
    hidden = {o.object_id for o in up.objects if not o.visible}
    assert hidden == {"faces", "edges"}
    assert set(up.meshes) == {"solid"}


def test_unknown_object_and_bad_settings_are_scene_errors():
    with pytest.raises(SceneError):
        Scene(SceneConfig(object_name="no-such")).update(output(View4(), name="no-such"))
    with pytest.raises(SceneError):
        SceneConfig(max_error_px=0)
    with pytest.raises(SceneError):
        SceneConfig(positions_dtype="float64")


def test_float16_positions_stay_within_their_rounding():
    view = View4(frame=random_frame(9))
    a = Scene(SceneConfig(positions_dtype="float16"))
    a.update(output(View4(frame=random_frame(8))))
    up = a.update(output(view))
    faces = next(o for o in up.objects if o.object_id == "faces")
    assert faces.positions.dtype == np.float16
    exact = a.geometry["faces"].vertices
    # float16 keeps 11 significant bits: relative error at most 2^-11.
    assert np.all(np.abs(faces.positions - exact) <= np.abs(exact) * 2.0**-11 + 1e-7)


def test_a_polytope_part_sends_only_the_vertices_its_cells_use():
    # At res 3 the tesseract's faces and edges share the solid's vertices, most of them inside.
    shape = registry.build("tesseract", 3)
    view = View4(frame=random_frame(4), eye_distance=3.5)
    scene = Scene(SceneConfig(resolution=3))
    up = scene.update(output(view))
    for part in ("faces", "edges"):
        mine = scene.geometry[part]
        full = shape.meshes[part]
        assert len(mine.vertices) == len(np.unique(full.cells)) < len(full.vertices)
        np.testing.assert_array_equal(np.unique(mine.cells), np.arange(len(mine.vertices)))
        # The same cells, in the same order, at the same places as the core's projection.
        direct = project(full, view).mesh
        np.testing.assert_allclose(mine.vertices[mine.cells], direct.vertices[direct.cells],
                                   atol=1e-12)
        assert len(up.meshes[part].positions) == len(mine.vertices)


def test_lit_projection_with_a_light_position_equals_the_core():
    # A point light: the scene lights the base mesh with eye and light moved into object space.
    shape = registry.build("3-sphere", 3)
    light = LightingParams(light_pos=(2.0, 1.0, -1.0, 3.0), shininess=8.0)
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3, light=light,
                              light_frame="world"))
    rot = rotation("xz", 0.9).matrix5()[:4, :4] @ rotation("yw", 0.4).matrix5()[:4, :4]
    trans = np.array([0.3, 0.0, -0.2, 0.1])
    view = View4(frame=random_frame(6), eye_distance=4.5)
    scene.update(output(view, name="3-sphere", rot=rot, trans=trans, lighting="specular"))
    mine = scene.geometry["solid"]
    moved = Mesh4(shape.primary.vertices @ rot.T + trans, shape.primary.cells,
                  normals=shape.primary.normals @ rot.T)
    direct = project(light_mesh4(moved, view, light), view).mesh
    np.testing.assert_allclose(mine.vertices, direct.vertices, atol=1e-10)
    np.testing.assert_allclose(mine.scalars["intensity"], direct.scalars["intensity"],
                               atol=1e-9)
    assert np.ptp(mine.scalars["intensity"]) > 0.1  # the light does vary over the sphere



def _lit(scene, view, mode, name="3-sphere"):
    """The update, and each object as a screen holds it: the update with the mesh's
    attributes where the mesh brought them (a new topology)."""
    update = scene.update(output(view, name=name, lighting=mode))
    objects = {}
    for o in update.objects:
        mesh = update.meshes.get(o.object_id)
        if mesh is not None:
            o = dataclasses.replace(o, scalars=mesh.scalars, colors=mesh.colors)
        objects[o.object_id] = o
    return update, objects


def test_the_light_modes_differ_as_hanson_defines_them():
    shape = registry.build("3-sphere", 3)
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3, light_frame="world",
                              light=LightingParams()))
    view = View4(frame=random_frame(4), eye_distance=4.0)
    got = {}
    for mode in ("off", "diffuse", "specular", "shadows", "3d"):
        _, objects = _lit(scene, view, mode)
        got[mode] = (scene.geometry, objects)
    lit = {m: project(light_mesh4(shape.primary, view, p), view).mesh.scalars["intensity"]
           for m, p in (("diffuse", LightingParams(specular=0.0)),
                        ("specular", LightingParams()))}
    for mode in ("diffuse", "specular"):  # Eq. 3; Eq. 3 + Eq. 6
        np.testing.assert_allclose(got[mode][0]["solid"].scalars["intensity"], lit[mode],
                                   atol=1e-9)
    assert np.abs(lit["specular"] - lit["diffuse"]).max() > 0.05
    assert "intensity" not in got["off"][0]["solid"].scalars
    assert got["off"][1]["solid"].coloring == "w_depth"
    assert got["3d"][1]["solid"].coloring == "lit3d"
    # shadows: diffuse light, and the shadow as its own grey, semi-transparent object
    shadows = got["shadows"][1]
    assert set(shadows) == {"solid", "solid-shadow"}
    np.testing.assert_allclose(got["shadows"][0]["solid"].scalars["intensity"], lit["diffuse"],
                               atol=1e-9)
    film = shadows["solid-shadow"]
    assert film.coloring == "flat" and film.draw_mode == "transparent"
    assert film.colors is not None and film.colors[:, 3].max() < 255


def test_the_shadow_lies_on_its_hyperplane_along_the_lights_rays():
    from server.fourd.shadows import SHADOW_DISTANCE, ShadowPlane, cast_points

    light = LightingParams(light_dir=(1.0, 0.5, -0.5, 2.0))
    scene = Scene(SceneConfig(object_name="tesseract", light=light, light_frame="world"))
    view = View4(frame=random_frame(9), eye_distance=5.0)
    scene.update(output(view, lighting="shadows"))
    shape = registry.build("tesseract")
    d = np.asarray(light.light_dir) / np.linalg.norm(light.light_dir)
    plane = ShadowPlane(tuple(d), -SHADOW_DISTANCE * 2.0)  # the tesseract's radius is 2
    images, cast = cast_points(shape.meshes["faces"].vertices, plane, light_dir=d)
    assert cast.all()
    assert np.allclose(images @ d, -SHADOW_DISTANCE * 2.0)  # on the hyperplane
    along = images - shape.meshes["faces"].vertices  # each image moved along the light's ray
    assert np.allclose(np.cross(along[:, :3], d[:3]), 0, atol=1e-9) or np.allclose(
        along / np.linalg.norm(along, axis=1, keepdims=True), -d, atol=1e-9)
    expected = project(Mesh4(images, shape.meshes["faces"].cells), view).mesh.vertices
    got = scene.geometry["faces-shadow"].vertices
    # the same set of projected points (the scene keeps only the vertices its cells use)
    assert len(got) == len(expected)
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(expected, axis=0), atol=1e-9)


def test_a_slice_is_hued_by_its_depth_over_the_sweep_and_lit():
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3,
                              slice_depth_range=(-0.8, 0.8)))
    for depth in (-0.5, 0.0, 0.4):
        view = View4(frame=random_frame(2), mode="slice", slice_depth=depth)
        _, objects = _lit(scene, view, "diffuse")
        solid = objects["solid"]
        assert solid.coloring == "scalar" and solid.color_map == "hue"
        np.testing.assert_allclose(solid.color_range, (-0.8, 0.8))
        assert np.all(solid.scalars["slice depth"] == np.float32(depth))
        assert "intensity" in solid.scalars  # hue from depth, brightness from light


def test_the_gaussian_is_hued_by_w_and_one_over_z_blue_to_yellow_by_x():
    scene = Scene(SceneConfig(object_name="gaussian", resolution=6))
    view = View4(frame=np.eye(4), eye_distance=5.0)
    _, objects = _lit(scene, view, "off", name="gaussian")
    solid = objects["solid"]
    assert solid.coloring == "scalar" and "w" in solid.scalars
    base = registry.build("gaussian", 6).meshes["solid"].scalars["value"]
    np.testing.assert_allclose(solid.color_range, (base.min(), base.max()))
    scene = Scene(SceneConfig(object_name="complex"))
    _, objects = _lit(scene, view, "off", name="complex")
    surface = objects["surface"]
    assert (surface.coloring, surface.color_map) == ("scalar", "blue-yellow")
    # "from blue into yellow as the value x changes from positive to negative"
    assert surface.color_range[0] > 0 > surface.color_range[1]
    # hue order follows x: the scalar sent is the shape's x at each vertex
    x = registry.build("complex").meshes["surface"].scalars["x"]
    assert surface.scalars["x"].min() == pytest.approx(x.min(), abs=1e-6)
    assert surface.scalars["x"].max() == pytest.approx(x.max(), abs=1e-6)


def test_an_object_that_cannot_be_built_is_reported_once_and_the_last_one_stays():
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=3))
    view = View4(frame=random_frame(4))
    first = scene.update(output(view, name="3-sphere"))
    assert first.refused is None and scene.object_name == "3-sphere"
    asked = scene.update(output(view, name="no-such-object"))
    assert asked.refused is not None and asked.refused[0] == "no-such-object"
    assert "unknown object" in asked.refused[1]
    assert scene.object_name == "3-sphere" and set(scene.geometry) == {"solid"}
    again = scene.update(output(view, name="no-such-object"))  # said once, not every frame
    assert again.refused is None and scene.object_name == "3-sphere"
    assert scene.update(output(view, name="tesseract")).refused is None
    assert scene.object_name == "tesseract"
    with pytest.raises(SceneError, match="unknown object"):  # nothing to fall back to
        Scene(SceneConfig(object_name="no-such-object")).update(
            output(view, name="no-such-object"))


def test_a_thickened_surface_casts_its_bare_surfaces_shadow_as_one_film():
    from server.parts import SHADOW_CLOUD_ALPHA, SHADOW_FILM_ALPHA

    scene = Scene(SceneConfig(object_name="steiner", resolution=12))
    view = View4(frame=random_frame(3), eye_distance=5.0)
    update = scene.update(output(view, name="steiner", lighting="shadows"))
    surface = registry.build("steiner", 12).surface
    film = scene.geometry["solid-shadow"]
    assert film.cell_size == 3 and len(film.cells) == len(surface.cells)  # not the tube's
    assert np.all(update.meshes["solid-shadow"].colors[:, 3] == SHADOW_FILM_ALPHA)
    # a solid without a surface casts the faint stacked cloud
    sphere = Scene(SceneConfig(object_name="3-sphere", resolution=3))
    cloud = sphere.update(output(view, name="3-sphere", lighting="shadows"))
    assert np.all(cloud.meshes["solid-shadow"].colors[:, 3] == SHADOW_CLOUD_ALPHA)


@pytest.mark.parametrize("depth", [0.5, -0.5])
def test_a_slice_is_lit_from_the_side_of_its_hyperplane_the_light_is_on(depth):
    # The unit 3-sphere cut at w = d: every cut point's normal has w-component d, so a light
    # along +w gives Eq. 3 = d on the near side; the far side's cut, seen from both sides like
    # any section, is lit as its mirror image (|d|), not left in the dark.
    light = LightingParams(light_dir=(0.0, 0.0, 0.0, 1.0), specular=0.0)
    scene = Scene(SceneConfig(object_name="3-sphere", resolution=6, light=light,
                              light_frame="world"))
    scene.update(output(View4(frame=np.eye(4), mode="slice", slice_depth=depth),
                        name="3-sphere"))
    intensity = scene.geometry["solid"].scalars["intensity"]
    assert len(intensity) > 50
    np.testing.assert_allclose(intensity, abs(depth), atol=0.02)
