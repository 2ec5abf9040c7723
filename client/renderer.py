"""The moderngl renderer: objects with Gouraud colour and server-lit intensities, lines, points,
sorted transparent geometry, colour maps, a two-sided 3D light, a floor grid and text overlays.

Per frame only changed vertex buffers are written; topology (index) buffers are created once
per mesh revision. The renderer draws one eye into one viewport of a framebuffer; stereo
composition is `client.stereo`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import moderngl
import numpy as np

from client.colormap import GLSL_HUE, hue_range
from client.offaxis import Wall, off_axis
from client.scene import ClientScene, DrawObject
from client.text import legend_image, text_image
from protocol.config import Flag, Number, Vector, setting
from protocol.motionstar.frames import matrix_from_quat

log = logging.getLogger(__name__)

MESH_VS = """
#version 330
#define VARIANT_%(variant)s
uniform mat4 mvp;
uniform float point_size;
uniform int colour_mode;      // 0 lit vertex colour, 1 hue map of the scalar, 2 flat (unlit)
in vec3 in_pos;
in vec4 in_color;
in float in_intensity;
in float in_scalar;
in float in_clip;
out vec4 v_color;             // lit colour; for the hue map, the light in rgb
out float v_scalar;
out float v_clip;             // the server's cut: nothing is drawn where it is below 0
#if defined(VARIANT_LIT3D)
uniform mat4 model;
out vec3 v_room;              // room position: the 3D light's normal and direction
#endif
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    gl_PointSize = point_size;
    float light = colour_mode == 2 ? 1.0 : in_intensity;
    v_color = colour_mode == 1 ? vec4(vec3(light), in_color.a)
                               : vec4(in_color.rgb * light, in_color.a);
    v_scalar = in_scalar;
    v_clip = in_clip;
#if defined(VARIANT_LIT3D)
    v_room = (model * vec4(in_pos, 1.0)).xyz;
#endif
}
"""

# The colour map is applied per fragment to the interpolated scalar, so a triangle spanning
# several hues shows them all rather than a blend of its corners' colours. Lighting is folded
# into one interpolated colour, and each colouring gets its own compiled program: on a software
# rasteriser every varying and every per-fragment branch costs time on each pixel.
#
# LIT3D shades on the screen: the facet normal is the cross product of the room position's
# screen derivatives, which needs no normals from the server, no per-frame normal computation
# when the 4D projection moves every vertex, and is well defined on one-sided and
# self-intersecting surfaces (the Steiner surface) where averaged vertex normals are not. Its
# sign depends on the winding and the view, so the light is two-sided: |N.L|. Lines and points
# have no facet (the two derivatives are parallel or zero) and keep their vertex colour.
MESH_FS = """
#version 330
#define VARIANT_%(variant)s
uniform vec2 scalar_range;
uniform float opacity;
uniform vec4 flat_colour;
uniform bool clipping;
in vec4 v_color;
in float v_scalar;
in float v_clip;
out vec4 f_color;
#if defined(VARIANT_LIT3D)
uniform vec3 light_pos;       // room position of the headlight
uniform float ambient;
in vec3 v_room;
#endif
%(hue)s
void main() {
#if defined(VARIANT_GRID)
    f_color = flat_colour;
#elif defined(VARIANT_HUE)
    float span = scalar_range.y - scalar_range.x;
    float t = span != 0.0 ? (v_scalar - scalar_range.x) / span : 0.5;
    f_color = vec4(v_color.rgb * hue_map(t), v_color.a * opacity);
#elif defined(VARIANT_LIT3D)
    vec3 dx = dFdx(v_room);
    vec3 dy = dFdy(v_room);
    vec3 n = cross(dx, dy);
    float nn = dot(n, n);
    float light = 1.0;
    // Relative test: |dx x dy|^2 against |dx|^2 |dy|^2 is sin^2 of their angle, so the scale
    // of the scene (metres per pixel) does not matter.
    if (nn > 1e-8 * dot(dx, dx) * dot(dy, dy)) {
        vec3 l = normalize(light_pos - v_room);
        light = ambient + (1.0 - ambient) * abs(dot(n, l)) * inversesqrt(nn);
    }
    f_color = vec4(v_color.rgb * flat_colour.rgb * light, v_color.a * opacity);
#else
    f_color = vec4(v_color.rgb, v_color.a * opacity);
#endif
    // last, so the derivatives above are taken with every fragment of the quad alive
    if (clipping && v_clip < 0.0) discard;
}
"""
VARIANTS = ("LIT", "HUE", "GRID", "LIT3D")

#: Where the "lit3d" light sits relative to the tracked head (metres, head frame: +x right,
#: +y up): above and to the left like a miner's lamp, so faces turned toward the viewer are
#: lit but not uniformly, and every wall and both eyes see the same shading.
HEADLIGHT_OFFSET = (-0.4, 0.5, 0.0)
#: The "lit3d" light on a face edge-on to it, so shape shows without black regions.
LIT3D_AMBIENT = 0.25
#: The base colour of a "lit3d" object that has no vertex colours.
LIT3D_GREY = (0.8, 0.8, 0.8, 1.0)


def mesh_vertex_shader(variant: str) -> str:
    """The vertex shader of one colouring variant (LIT, HUE, GRID or LIT3D)."""
    return MESH_VS.replace("%(variant)s", variant)


def mesh_fragment_shader(variant: str) -> str:
    """The fragment shader of one colouring variant (LIT, HUE, GRID or LIT3D)."""
    return MESH_FS.replace("%(variant)s", variant).replace("%(hue)s", GLSL_HUE)


def headlight(head_position: np.ndarray, head_quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Room position of the "lit3d" light: `HEADLIGHT_OFFSET` in the tracked head's frame."""
    q = np.asarray(head_quaternion_wxyz, np.float64).reshape(4)
    if not np.all(np.isfinite(q)):
        q = np.array([1.0, 0.0, 0.0, 0.0])
    # a broken tracker's zero quaternion turns into the identity: the light stays, unrotated
    rot = matrix_from_quat(q)
    return np.asarray(head_position, np.float64).reshape(3) + rot @ np.asarray(HEADLIGHT_OFFSET)


OVERLAY_VS = """
#version 330
uniform vec4 rect;   // x0, y0, x1, y1 in normalised device coordinates
in vec2 in_uv;
out vec2 v_uv;
void main() {
    gl_Position = vec4(mix(rect.xy, rect.zw, in_uv), 0.0, 1.0);
    v_uv = vec2(in_uv.x, 1.0 - in_uv.y);  // image rows run top to bottom
}
"""

OVERLAY_FS = """
#version 330
uniform sampler2D tex;
in vec2 v_uv;
out vec4 f_color;
void main() { f_color = texture(tex, v_uv); }
"""

# Above this many triangles a transparent object is drawn in object order only: sorting every
# triangle per eye would cost more than the blending error it removes.
SORT_TRIANGLE_LIMIT = 200_000


@dataclass
class RenderOptions:
    """Look of the picture: background, floor grid, legend, point size, clip planes."""

    background: tuple[float, float, float] = setting(
        Vector(3, lo=0.0), (0.05, 0.05, 0.08), "the clear colour, red, green, blue")
    floor_grid: bool = setting(Flag(), False, "a grid on the floor (y = 0)")
    grid_extent: float = setting(Number(0.1, 100.0), 3.0, "the grid's half-width", unit="m")
    grid_step: float = setting(Number(0.01, 10.0), 0.5, "its spacing", unit="m")
    grid_colour: tuple[float, float, float, float] = (0.35, 0.35, 0.4, 1.0)
    legend: bool = setting(Flag(), True, "the colour legend in a corner")
    point_size: float = setting(Number(1.0, 64.0), 4.0, "points' size", unit="px")
    near: float = setting(Number(1e-4, 10.0), 0.05, "the near clip plane", unit="m")
    far: float = setting(Number(0.1, 1e5), 100.0, "the far clip plane (above near)", unit="m")


class _GpuObject:
    """Buffers and vertex arrays of one object revision."""

    def __init__(self, ctx: moderngl.Context, obj: DrawObject) -> None:
        n = len(obj.positions)
        self.source = obj  # a new mesh (even of the same id and revision) gets new buffers
        self.ctx = ctx
        self.pos = ctx.buffer(obj.positions.tobytes(), dynamic=True)
        colors = obj.colors if obj.colors is not None else np.ones((n, 4), np.float32)
        self.col = ctx.buffer(np.ascontiguousarray(colors, np.float32).tobytes(), dynamic=True)
        inten = obj.intensity if obj.intensity is not None else np.ones(n, np.float32)
        self.inten = ctx.buffer(inten.tobytes(), dynamic=True)
        self.scal = ctx.buffer(np.zeros(n, np.float32).tobytes(), dynamic=True)
        self.scalar_name = ""
        self.clipv = ctx.buffer(np.ones(n, np.float32).tobytes(), dynamic=True)
        self.clip_name = ""
        self.positions_version = obj.positions_version
        self.attributes_version = obj.attributes_version
        self.index: dict[str, tuple[moderngl.Buffer | None, int]] = {}
        for kind, idx in (("triangles", obj.triangles), ("edges", obj.edges),
                          ("segments", obj.segments), ("points", obj.points)):
            if len(idx):
                ibo = ctx.buffer(np.ascontiguousarray(idx, np.uint32).tobytes(),
                                 dynamic=kind == "triangles" and obj.transparent)
                self.index[kind] = (ibo, idx.size)
        # Points mode on a mesh without point cells draws every vertex.
        self.index["all_points"] = (None, n)
        self.vaos: dict[tuple[str, str], moderngl.VertexArray] = {}

    def has(self, kind: str) -> bool:
        """Whether the object has cells of this kind."""
        return kind in self.index

    def vao(self, kind: str, prog: moderngl.Program, variant: str) -> moderngl.VertexArray:
        """The vertex array of `kind` cells for one program (made on first use)."""
        key = (kind, variant)
        vao = self.vaos.get(key)
        if vao is None:
            # The compiler drops attributes a variant does not read; bind only what it keeps.
            content = [(buf, fmt, name) for buf, fmt, name in (
                (self.pos, "3f", "in_pos"), (self.col, "4f", "in_color"),
                (self.inten, "1f", "in_intensity"), (self.scal, "1f", "in_scalar"),
                (self.clipv, "1f", "in_clip"))
                if name in prog]
            ibo, _ = self.index[kind]
            vao = (self.ctx.vertex_array(prog, content, index_buffer=ibo, index_element_size=4)
                   if ibo is not None else self.ctx.vertex_array(prog, content))
            self.vaos[key] = vao
        return vao

    def sync(self, obj: DrawObject) -> int:
        """Write the buffers whose data changed since the last sync; return bytes written."""
        written = 0
        if obj.positions_version != self.positions_version:
            self.pos.write(obj.positions.tobytes())
            self.positions_version = obj.positions_version
            written += obj.positions.nbytes
        want = obj.colouring.scalar if obj.colouring.mode == "scalar" else ""
        clip = obj.clip if obj.clip in obj.scalars else ""
        if (obj.attributes_version != self.attributes_version or want != self.scalar_name
                or clip != self.clip_name):
            n = len(obj.positions)
            if obj.colors is not None:
                self.col.write(obj.colors.tobytes())
            inten = obj.intensity if obj.intensity is not None else np.ones(n, np.float32)
            self.inten.write(inten.tobytes())
            if want and want in obj.scalars:
                self.scal.write(obj.scalars[want].tobytes())
            self.scalar_name = want
            if clip:
                self.clipv.write(obj.scalars[clip].tobytes())
                written += n * 4
            self.clip_name = clip
            self.attributes_version = obj.attributes_version
            written += n * 24
        return written

    def release(self) -> None:
        """Free the GL objects."""
        for vao in self.vaos.values():
            vao.release()
        ibos = [ibo for ibo, _ in self.index.values() if ibo is not None]
        for b in (self.pos, self.col, self.inten, self.scal, self.clipv, *ibos):
            b.release()


class Renderer:
    """Draws a `ClientScene` for one eye and one wall into a viewport of a framebuffer."""

    def __init__(self, ctx: moderngl.Context, options: RenderOptions | None = None) -> None:
        self.ctx = ctx
        self.options = options or RenderOptions()
        self.progs = {v: ctx.program(vertex_shader=mesh_vertex_shader(v),
                                     fragment_shader=mesh_fragment_shader(v)) for v in VARIANTS}
        self.overlay_prog = ctx.program(vertex_shader=OVERLAY_VS, fragment_shader=OVERLAY_FS)
        quad = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
        self._quad_buf = ctx.buffer(quad.tobytes())
        self._quad = ctx.vertex_array(self.overlay_prog, [(self._quad_buf, "2f", "in_uv")])
        self._gpu: dict[str, _GpuObject] = {}
        self._textures: dict[tuple, tuple[moderngl.Texture, int, int]] = {}
        self._grid = self._make_grid()
        self.uploaded_bytes = 0
        # Called after every framebuffer bind: quad-buffer stereo re-selects its back buffer,
        # which binding the default framebuffer may reset.
        self.after_bind = None

    def _bind(self, fbo: moderngl.Framebuffer, viewport: tuple[int, int, int, int]) -> None:
        fbo.use()
        if self.after_bind is not None:
            self.after_bind()
        fbo.viewport = viewport

    def _make_grid(self) -> tuple[moderngl.VertexArray, moderngl.Buffer]:
        o = self.options
        ticks = np.arange(-o.grid_extent, o.grid_extent + 1e-9, o.grid_step)
        e = o.grid_extent
        a = np.stack([np.stack([ticks, np.zeros_like(ticks), np.full_like(ticks, -e)], 1),
                      np.stack([ticks, np.zeros_like(ticks), np.full_like(ticks, e)], 1),
                      np.stack([np.full_like(ticks, -e), np.zeros_like(ticks), ticks], 1),
                      np.stack([np.full_like(ticks, e), np.zeros_like(ticks), ticks], 1)])
        lines = np.concatenate([np.stack([a[0], a[1]], 1), np.stack([a[2], a[3]], 1)])
        buf = self.ctx.buffer(lines.reshape(-1, 3).astype(np.float32).tobytes())
        vao = self.ctx.vertex_array(self.progs["GRID"], [(buf, "3f", "in_pos")])
        return vao, buf

    # -- buffers ---------------------------------------------------------------------------
    def sync(self, scene: ClientScene) -> int:
        """Create or update GPU buffers for every object; drop those of removed objects."""
        written = 0
        for oid in list(self._gpu):
            obj = scene.objects.get(oid)
            if obj is None or obj is not self._gpu[oid].source:
                self._gpu.pop(oid).release()
        for oid, obj in scene.objects.items():
            if len(obj.positions) == 0:
                continue  # a slice that misses the object: nothing to draw, GL has no empty buffers
            gpu = self._gpu.get(oid)
            if gpu is None:
                self._gpu[oid] = gpu = _GpuObject(self.ctx, obj)
                written += obj.positions.nbytes
            written += gpu.sync(obj)
        self.uploaded_bytes += written
        return written

    # -- drawing ---------------------------------------------------------------------------
    def clear(self, fbo: moderngl.Framebuffer, viewport: tuple[int, int, int, int] | None = None,
              ) -> None:
        """Fill the viewport (or the whole framebuffer) with the background, depth to far."""
        r, g, b = self.options.background
        fbo.clear(r, g, b, 1.0, depth=1.0, viewport=viewport)

    def draw_scene(self, scene: ClientScene, wall: Wall, eye: np.ndarray,
                   fbo: moderngl.Framebuffer, viewport: tuple[int, int, int, int]) -> None:
        """Draw every object as seen from `eye` through `wall`, opaque first, then blended."""
        ctx = self.ctx
        o = self.options
        self._bind(fbo, viewport)
        proj, view = off_axis(wall, eye, o.near, o.far)
        pv = proj @ view
        ctx.enable(moderngl.DEPTH_TEST | moderngl.PROGRAM_POINT_SIZE)
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        fbo.depth_mask = True
        if o.floor_grid:
            grid = self.progs["GRID"]
            grid["flat_colour"].value = o.grid_colour
            grid["mvp"].write(pv.T.astype(np.float32).tobytes())
            self._grid[0].render(moderngl.LINES)
        opaque, blended = [], []
        for oid, obj in scene.objects.items():
            if obj.visible and oid in self._gpu:
                (blended if obj.transparent else opaque).append(obj)
        lit3d = self.progs["LIT3D"]
        # The head's light, not this eye's: both eyes and every wall must shade alike.
        lit3d["light_pos"].value = tuple(headlight(scene.head_position, scene.head_quaternion))
        lit3d["ambient"].value = LIT3D_AMBIENT
        for obj in opaque:
            self._draw_object(obj, pv, eye)
        if blended:
            # Back to front by the distance of each object's centre from the eye.
            def distance(obj: DrawObject) -> float:
                c = obj.model() @ np.append(obj.positions.mean(axis=0), 1.0)
                return -float(np.linalg.norm(c[:3] - eye))
            blended.sort(key=distance)
            ctx.enable(moderngl.BLEND)
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            fbo.depth_mask = False
            for obj in blended:
                self._draw_object(obj, pv, eye, sort=True)
            fbo.depth_mask = True
            ctx.disable(moderngl.BLEND)

    def _draw_object(self, obj: DrawObject, pv: np.ndarray, eye: np.ndarray,
                     sort: bool = False) -> None:
        gpu = self._gpu[obj.object_id]
        model = obj.model()
        c = obj.colouring
        hue = c.mode == "scalar" and c.scalar in obj.scalars
        variant = "HUE" if hue else ("LIT3D" if c.mode == "lit3d" else "LIT")
        prog = self.progs[variant]
        prog["mvp"].write((pv @ model).T.astype(np.float32).tobytes())
        prog["colour_mode"].value = 1 if hue else (2 if c.mode in ("flat", "lit3d") else 0)
        prog["opacity"].value = obj.effective_opacity
        if "clipping" in prog:
            prog["clipping"].value = gpu.clip_name != ""
        if "point_size" in prog:
            prog["point_size"].value = self.options.point_size
        if hue:
            prog["scalar_range"].value = (c.lo, c.hi)
            prog["hue_degrees"].value = hue_range(c.color_map)
        elif variant == "LIT3D":
            prog["model"].write(model.T.astype(np.float32).tobytes())
            prog["flat_colour"].value = LIT3D_GREY if obj.colors is None else (1.0, 1.0, 1.0, 1.0)
        mode = obj.draw_mode

        def draw(kind: str, primitive: int) -> None:
            gpu.vao(kind, prog, variant).render(primitive)

        if mode == "points":
            draw("all_points", moderngl.POINTS)
            return
        if mode == "wireframe" and gpu.has("edges"):
            draw("edges", moderngl.LINES)
        elif gpu.has("triangles"):
            if sort and len(obj.triangles) <= SORT_TRIANGLE_LIMIT:
                gpu.index["triangles"][0].write(self._sorted_triangles(obj, model, eye).tobytes())
            draw("triangles", moderngl.TRIANGLES)
        if mode != "wireframe" and gpu.has("segments"):
            draw("segments", moderngl.LINES)
        if gpu.has("points"):
            draw("points", moderngl.POINTS)

    @staticmethod
    def _sorted_triangles(obj: DrawObject, model: np.ndarray, eye: np.ndarray) -> np.ndarray:
        """Triangle indices ordered far to near from the eye (for blending), by the distance of
        each centroid."""
        # each vertex's offset from the eye, then per axis the sum of a triangle's three: one
        # gather of T floats per corner and axis costs far less than one of (T, 3, 3) rows
        offsets = np.ascontiguousarray((obj.positions @ model[:3, :3].T.astype(np.float32)
                                        + (model[:3, 3] - eye).astype(np.float32)).T)
        corners = np.ascontiguousarray(obj.triangles.T)
        d2 = np.zeros(len(obj.triangles), np.float32)
        for axis in offsets:
            s = axis[corners[0]] + axis[corners[1]] + axis[corners[2]]
            d2 += s * s
        # introsort, far quicker than a stable sort; equal distances take some fixed order
        return np.ascontiguousarray(obj.triangles[np.argsort(-d2)])

    # -- overlays --------------------------------------------------------------------------
    def _texture(self, key: tuple, make) -> tuple[moderngl.Texture, int, int]:
        if key not in self._textures:
            if len(self._textures) > 64:  # labels change with the data; keep the cache bounded
                for tex, _, _ in self._textures.values():
                    tex.release()
                self._textures.clear()
            img = make()
            h, w = img.shape[:2]
            tex = self.ctx.texture((w, h), 4, img.tobytes())
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._textures[key] = (tex, w, h)
        return self._textures[key]

    def draw_image(self, fbo: moderngl.Framebuffer, viewport: tuple[int, int, int, int],
                   key: tuple, make, anchor: str = "top-left", margin: int = 10) -> None:
        """Draw an RGBA image (made by `make()` once per `key`) at an anchor of the viewport."""
        tex, w, h = self._texture(key, make)
        vx, vy, vw, vh = viewport
        if anchor == "centre":
            x0, y0 = (vw - w) // 2, (vh - h) // 2
        elif anchor == "top-right":
            x0, y0 = vw - w - margin, vh - h - margin
        elif anchor == "bottom-left":
            x0, y0 = margin, margin
        else:
            x0, y0 = margin, vh - h - margin
        rect = (2 * x0 / vw - 1, 2 * y0 / vh - 1, 2 * (x0 + w) / vw - 1, 2 * (y0 + h) / vh - 1)
        self._bind(fbo, viewport)
        self.ctx.disable(moderngl.DEPTH_TEST)
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        tex.use(0)
        self.overlay_prog["tex"].value = 0
        self.overlay_prog["rect"].value = rect
        self._quad.render(moderngl.TRIANGLE_STRIP)
        self.ctx.disable(moderngl.BLEND)
        self.ctx.enable(moderngl.DEPTH_TEST)

    def draw_picture(self, fbo: moderngl.Framebuffer, viewport: tuple[int, int, int, int],
                     texture: moderngl.Texture) -> None:
        """Fill the viewport with a picture (a frame drawn at another size: its filter
        scales it)."""
        self._bind(fbo, viewport)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        texture.use(0)
        self.overlay_prog["tex"].value = 0
        # the overlays' rows run top to bottom; a framebuffer's, bottom to top
        self.overlay_prog["rect"].value = (-1.0, 1.0, 1.0, -1.0)
        self._quad.render(moderngl.TRIANGLE_STRIP)
        self.ctx.enable(moderngl.DEPTH_TEST)

    def draw_text(self, fbo: moderngl.Framebuffer, viewport: tuple[int, int, int, int],
                  lines: list[str], anchor: str = "top-left", size: int = 16) -> None:
        """Draw lines of text on a translucent panel."""
        key = ("text", tuple(lines), size)
        self.draw_image(fbo, viewport, key, lambda: text_image(list(lines), size), anchor)

    def draw_overlays(self, scene: ClientScene, fbo: moderngl.Framebuffer,
                      viewport: tuple[int, int, int, int], help_lines: list[str] | None = None,
                      ) -> None:
        """Status messages, the colour legend and the help panel, as the scene asks for."""
        if not scene.connected:
            self.draw_text(fbo, viewport, ["waiting for server"], "centre", 24)
        elif scene.tracking != "ok":
            self.draw_text(fbo, viewport, ["tracking lost"], "centre", 24)
        if self.options.legend:
            for obj in scene.objects.values():
                c = obj.colouring
                if c.legend and c.mode == "scalar" and c.scalar in obj.scalars:
                    key = ("legend", c.scalar, c.color_map, f"{c.lo:.3g}", f"{c.hi:.3g}")
                    self.draw_image(fbo, viewport, key, lambda c=c: legend_image(
                        c.scalar, c.lo, c.hi, c.color_map), "top-right")
                    break
        if help_lines:
            self.draw_text(fbo, viewport, help_lines, "top-left", 14)

    def release(self) -> None:
        """Free every GL object this renderer made."""
        for gpu in self._gpu.values():
            gpu.release()
        self._gpu.clear()
        for tex, _, _ in self._textures.values():
            tex.release()
        self._textures.clear()
