// three.js drawing of the client scene, the look of client/renderer.py: per-vertex colour times
// the server's 4D light (intensity), a hue map of a scalar applied per fragment, unlit colour,
// a two-sided 3D headlight ("lit3d", normals from screen derivatives), and the server's cut
// (clip scalar) discarding fragments. Views are head-tracked off-axis frusta on a wall
// (client/offaxis.py), or the projection and view an XR frame gives for each eye.
import * as THREE from "three";
import { edges, effectiveOpacity, isTransparent } from "./scene.js";

/** The Python viewer's look and shaders (client/webassets.py: dist/client.json). */
let LOOK = null;
let SHADERS = null;

/** Take the look and the shaders the page loaded from the server. */
export function useAssets(assets) {
  LOOK = assets.look;
  SHADERS = assets.shaders;
}

/** RGB in [0, 1] of a colour map at t (protocol/display/colormaps.py's hue_map). */
export function hueColour(t, hues) {
  const [low, high] = hues;
  const h = (low + (high - low) * Math.min(1, Math.max(0, t))) / 60;
  return [0, 4, 2].map((k) => {
    const m = (((h + k) % 6) + 6) % 6;
    return Math.min(1, Math.max(0, Math.abs(m - 3) - 1));
  });
}

function quatMatrix([w, x, y, z]) {
  const n = Math.hypot(w, x, y, z);
  if (!(n > 1e-9) || !Number.isFinite(n)) return new THREE.Matrix3();
  const q = new THREE.Quaternion(x / n, y / n, z / n, w / n);
  return new THREE.Matrix3().setFromMatrix4(new THREE.Matrix4().makeRotationFromQuaternion(q));
}

/** Room position of the lit3d light: HEADLIGHT_OFFSET in the head's frame. */
export function headlight(position, quaternion) {
  const v = new THREE.Vector3(...LOOK.headlight_offset).applyMatrix3(quatMatrix(quaternion));
  return v.add(new THREE.Vector3(...position));
}

/** Left and right eyes: the head -/+ half the separation along its +x. */
export function eyePositions(head, quaternion, separation) {
  const right = new THREE.Vector3(1, 0, 0).applyMatrix3(quatMatrix(quaternion));
  const c = new THREE.Vector3(...head);
  return [c.clone().addScaledVector(right, -separation / 2),
    c.clone().addScaledVector(right, separation / 2)];
}

/** Projection and view matrices for an eye looking at a wall (client/offaxis.off_axis). */
export function offAxis(wall, eye, near = LOOK.near, far = LOOK.far) {
  const pa = new THREE.Vector3(...wall.lower_left);
  const pb = new THREE.Vector3(...wall.lower_right);
  const pc = new THREE.Vector3(...wall.upper_left);
  const vr = pb.clone().sub(pa).normalize();
  const vu = pc.clone().sub(pa).normalize();
  const vn = vr.clone().cross(vu).normalize();
  let e = eye.clone();
  // an eye on or behind the wall's plane is pushed 1 cm in front (client.offaxis.eye_in_front)
  const d0 = e.clone().sub(pa).dot(vn);
  if (!(d0 >= 0.01)) e = e.addScaledVector(vn, 0.01 - (Number.isFinite(d0) ? d0 : 0));
  const va = pa.clone().sub(e);
  const vb = pb.clone().sub(e);
  const vc = pc.clone().sub(e);
  const dist = -va.dot(vn);
  const s = near / dist;
  const l = vr.dot(va) * s;
  const r = vr.dot(vb) * s;
  const b = vu.dot(va) * s;
  const t = vu.dot(vc) * s;
  const proj = new THREE.Matrix4().set(
    2 * near / (r - l), 0, (r + l) / (r - l), 0,
    0, 2 * near / (t - b), (t + b) / (t - b), 0,
    0, 0, -(far + near) / (far - near), -2 * far * near / (far - near),
    0, 0, -1, 0);
  const rot = new THREE.Matrix4().set(
    vr.x, vr.y, vr.z, 0, vu.x, vu.y, vu.z, 0, vn.x, vn.y, vn.z, 0, 0, 0, 0, 1);
  const view = rot.multiply(new THREE.Matrix4().makeTranslation(-e.x, -e.y, -e.z));
  return { proj, view };
}

class GpuObject {
  constructor(obj) {
    this.source = obj;
    const n = obj.positions.length / 3;
    const position = new THREE.BufferAttribute(obj.positions, 3);
    this.attrs = {
      position, // three.js counts vertices by it; the shaders read in_pos
      in_pos: position,
      in_color: new THREE.BufferAttribute(obj.colors || new Float32Array(4 * n).fill(1), 4),
      in_intensity: new THREE.BufferAttribute(obj.intensity || new Float32Array(n).fill(1), 1),
      in_scalar: new THREE.BufferAttribute(new Float32Array(n), 1),
      in_clip: new THREE.BufferAttribute(new Float32Array(n).fill(1), 1),
    };
    for (const a of Object.values(this.attrs)) a.setUsage(THREE.DynamicDrawUsage);
    this.positionsVersion = obj.positionsVersion;
    this.attributesVersion = -1;
    this.scalarName = null;
    this.clipName = null;
    this.variant = "";
    this.materials = {};
    const uniforms = {
        point_size: { value: LOOK.point_size }, colour_mode: { value: 0 },
        scalar_range: { value: new THREE.Vector2(0, 1) },
        hue_degrees: { value: new THREE.Vector2(240, 0) }, opacity: { value: 1 },
        flat_colour: { value: new THREE.Vector4(1, 1, 1, 1) }, clipping: { value: false },
        light_pos: { value: new THREE.Vector3() }, ambient: { value: LOOK.lit3d_ambient },
    };
    // one program per colouring, as the Python viewer compiles them (shared uniforms)
    for (const [variant, src] of Object.entries(SHADERS)) {
      this.materials[variant] = new THREE.RawShaderMaterial({
        glslVersion: THREE.GLSL3, vertexShader: src.vertex, fragmentShader: src.fragment,
        uniforms, side: THREE.DoubleSide });
    }
    this.uniforms = uniforms;
    this.material = this.materials.LIT;
    this.group = new THREE.Group();
    this.group.matrixAutoUpdate = false;
    this.parts = {};
    const add = (name, index, Kind) => {
      const g = new THREE.BufferGeometry();
      for (const [k, a] of Object.entries(this.attrs)) g.setAttribute(k, a);
      if (index) g.setIndex(new THREE.BufferAttribute(index, 1));
      const part = new Kind(g, this.material);
      part.frustumCulled = false; // the server moves every vertex: bounds would go stale
      part.matrixAutoUpdate = false;
      this.parts[name] = part;
      this.group.add(part);
    };
    if (obj.triangles.length) add("triangles", obj.triangles, THREE.Mesh);
    const e = edges(obj);
    if (e.length) add("edges", e, THREE.LineSegments);
    if (obj.segments.length) add("segments", obj.segments, THREE.LineSegments);
    if (obj.points.length) add("points", obj.points, THREE.Points);
    add("all_points", null, THREE.Points);
  }

  sync(obj, head) {
    const a = this.attrs;
    if (obj.positionsVersion !== this.positionsVersion) {
      a.position.array.set(obj.positions);
      a.position.needsUpdate = true;
      this.positionsVersion = obj.positionsVersion;
    }
    const c = obj.colouring;
    const want = c.mode === "scalar" && c.scalar in obj.scalars ? c.scalar : "";
    const clip = obj.clip in obj.scalars ? obj.clip : "";
    if (obj.attributesVersion !== this.attributesVersion || want !== this.scalarName
        || clip !== this.clipName) {
      if (obj.colors) { a.in_color.array.set(obj.colors); a.in_color.needsUpdate = true; }
      if (obj.intensity) {
        a.in_intensity.array.set(obj.intensity); a.in_intensity.needsUpdate = true;
      }
      if (want) { a.in_scalar.array.set(obj.scalars[want]); a.in_scalar.needsUpdate = true; }
      if (clip) { a.in_clip.array.set(obj.scalars[clip]); a.in_clip.needsUpdate = true; }
      this.scalarName = want;
      this.clipName = clip;
      this.attributesVersion = obj.attributesVersion;
    }
    const u = this.uniforms;
    const hue = want !== "";
    const variant = hue ? "HUE" : c.mode === "lit3d" ? "LIT3D" : "LIT";
    if (variant !== this.variant) {
      this.material = this.materials[variant];
      for (const part of Object.values(this.parts)) part.material = this.material;
      this.variant = variant;
    }
    u.colour_mode.value = hue ? 1 : (c.mode === "flat" || c.mode === "lit3d" ? 2 : 0);
    u.opacity.value = effectiveOpacity(obj);
    u.clipping.value = clip !== "";
    if (hue) {
      u.scalar_range.value.set(c.lo, c.hi);
      u.hue_degrees.value.set(...this.colorMaps[c.colorMap]);
    }
    if (variant === "LIT3D") {
      u.flat_colour.value.set(...(obj.colors ? [1, 1, 1, 1] : LOOK.lit3d_grey));
      u.light_pos.value.copy(head);
    }
    const transparent = isTransparent(obj) || u.opacity.value < 1;
    this.material.transparent = transparent;
    this.material.depthWrite = !transparent;
    const m = obj.transform;
    this.group.matrix.set(...m);
    this.group.matrixWorldNeedsUpdate = true;
    this.group.visible = obj.visible;
    const mode = obj.drawMode;
    const show = (name, on) => { if (this.parts[name]) this.parts[name].visible = on; };
    const points = mode === "points";
    const wire = mode === "wireframe" && "edges" in this.parts;
    show("all_points", points);
    show("edges", !points && wire);
    show("triangles", !points && !wire);
    show("segments", !points && mode !== "wireframe");
    show("points", !points);
  }

  dispose() {
    for (const part of Object.values(this.parts)) part.geometry.dispose();
    for (const material of Object.values(this.materials)) material.dispose();
  }
}

/** The three.js side: one renderer, the scene's objects, an eye pass per view. */
export class Renderer {
  constructor(canvas, colorMaps, options = {}) {
    this.gl = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true,
      ...options });
    // colours are the server's numbers, as the Python viewer draws them: no colour management
    THREE.ColorManagement.enabled = false;
    this.gl.outputColorSpace = THREE.LinearSRGBColorSpace;
    this.gl.autoClear = false;
    this.gl.setClearColor(new THREE.Color(...LOOK.background), 1);
    this.colorMaps = colorMaps;
    this.scene = new THREE.Scene();
    this.camera = new THREE.Camera();
    this.camera.matrixAutoUpdate = false;
    this.gpu = new Map();
  }

  sync(scene) {
    for (const [id, gpu] of this.gpu) {
      if (scene.objects.get(id) !== gpu.source) {
        this.scene.remove(gpu.group);
        gpu.dispose();
        this.gpu.delete(id);
      }
    }
    const head = headlight(scene.headPosition, scene.headQuaternion);
    for (const [id, obj] of scene.objects) {
      if (!obj.positions.length) continue;
      let gpu = this.gpu.get(id);
      if (!gpu) {
        gpu = new GpuObject(obj);
        gpu.colorMaps = this.colorMaps;
        this.gpu.set(id, gpu);
        this.scene.add(gpu.group);
      }
      gpu.sync(obj, head);
    }
  }

  /** Draw one eye with projection and view matrices into a viewport (pixels) and a colour mask. */
  drawEye(proj, view, viewport, mask = [true, true, true, true]) {
    const cam = this.camera;
    cam.projectionMatrix.copy(proj);
    cam.projectionMatrixInverse.copy(proj).invert();
    cam.matrixWorldInverse.copy(view);
    cam.matrixWorld.copy(view).invert();
    const [x, y, w, h] = viewport;
    const target = this.gl.getRenderTarget();
    if (target) {
      // a headset's framebuffer: three.js takes a render target's own viewport and scissor
      target.viewport.set(x, y, w, h);
      target.scissor.set(x, y, w, h);
      target.scissorTest = true;
    }
    this.gl.setViewport(x, y, w, h);
    this.gl.setScissor(x, y, w, h);
    this.gl.setScissorTest(true);
    this.gl.state.buffers.color.setMask(true);
    const ctx = this.gl.getContext();
    ctx.colorMask(...mask);
    this.gl.clearDepth();
    this.gl.render(this.scene, cam);
    ctx.colorMask(true, true, true, true);
    this.gl.setScissorTest(false);
  }

  clear() { this.gl.clear(true, true, true); }
}
