// What the page draws: 3D objects (topology once per mesh revision, positions and attributes as
// frames bring them, a transform), the tracked head and eyes. The same rules as the Python
// viewer's client/scene.py and client/messages.py; tests/client/test_web_client.py compares the
// constants below with those modules.
import { wireArray } from "./wire.js";

/** The Python viewer's rules (client/webassets.py: dist/client.json "scene"). */
let RULES = null;

/** Take the rules the page loaded from the server. */
export function useSceneRules(rules) { RULES = rules; }

function indices(cells, k) {
  return cells.shape[1] === k ? Uint32Array.from(cells.data) : new Uint32Array(0);
}

/** Boundary triangles of a tetrahedral mesh: faces that belong to one tetrahedron only. */
export function tetrahedraBoundary(tets) {
  const faces = new Map();
  const order = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];
  for (let t = 0; t < tets.length / 4; t++) {
    for (const f of order) {
      const tri = f.map((i) => tets[4 * t + i]);
      const key = [...tri].sort((a, b) => a - b).join(",");
      const seen = faces.get(key);
      if (seen) seen.count += 1;
      else faces.set(key, { tri, count: 1 });
    }
  }
  const out = [];
  for (const { tri, count } of faces.values()) if (count === 1) out.push(...tri);
  return Uint32Array.from(out);
}

/** Unique undirected edges of a triangle list, for wireframe. */
export function triangleEdges(tris) {
  const seen = new Set();
  const out = [];
  for (let i = 0; i < tris.length; i += 3) {
    for (const [a, b] of [[tris[i], tris[i + 1]], [tris[i + 1], tris[i + 2]],
      [tris[i + 2], tris[i]]]) {
      const lo = Math.min(a, b);
      const hi = Math.max(a, b);
      const key = lo * 4294967296 + hi;
      if (!seen.has(key)) { seen.add(key); out.push(lo, hi); }
    }
  }
  return Uint32Array.from(out);
}

function rgba(colors, n) {
  if (!colors) return null;
  const c = wireArray(colors, "colors");
  const k = c.shape[1];
  const out = new Float32Array(4 * n);
  const scale = c.data instanceof Uint8Array ? 1 / 255 : 1;
  for (let i = 0; i < n; i++) {
    for (let j = 0; j < 4; j++) out[4 * i + j] = j < k ? c.data[k * i + j] * scale : 1;
  }
  return out;
}

function floats(a, path) { return Float32Array.from(wireArray(a, path).data); }

function checkRows(data, n, what, oid) {
  if (data.length !== n) throw new Error(`object ${oid}: ${what} has ${data.length} for ${n}`);
}

/** A drawable object from a `mesh` message. */
export function meshObject(msg) {
  const cells = wireArray(msg.cells, "mesh.cells");
  const positions = floats(msg.positions, "mesh.positions");
  const n = positions.length / 3;
  const k = cells.shape[1];
  for (const v of cells.data) {
    if (v < 0 || v >= n) throw new Error(`object ${msg.object_id}: cell index out of range`);
  }
  const obj = {
    id: String(msg.object_id), revision: msg.revision, positions,
    triangles: k === 3 ? indices(cells, 3) : k === 4 ? tetrahedraBoundary(cells.data)
      : new Uint32Array(0),
    segments: indices(cells, 2), points: indices(cells, 1),
    colors: rgba(msg.colors, n), intensity: null, scalars: {},
    transform: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1],
    drawMode: "solid", colouring: { mode: "vertex" }, visible: true, clip: "",
    positionsVersion: 0, attributesVersion: 0, edgesCache: null,
  };
  for (const [name, a] of Object.entries(msg.scalars || {})) {
    const v = floats(a, `mesh.scalars.${name}`);
    checkRows(v, n, `scalar ${name}`, obj.id);
    if (RULES.intensity_names.includes(name) && obj.intensity === null) obj.intensity = v;
    else obj.scalars[name] = v;
  }
  return obj;
}

/** Line cells for wireframe: explicit segments plus every triangle edge. */
export function edges(obj) {
  if (!obj.edgesCache) {
    const tri = triangleEdges(obj.triangles);
    obj.edgesCache = new Uint32Array(obj.segments.length + tri.length);
    obj.edgesCache.set(obj.segments);
    obj.edgesCache.set(tri, obj.segments.length);
  }
  return obj.edgesCache;
}

export function isTransparent(obj) {
  if (obj.drawMode === "transparent") return true;
  if (!obj.colors) return false;
  for (let i = 3; i < obj.colors.length; i += 4) if (obj.colors[i] < 1) return true;
  return false;
}

export function effectiveOpacity(obj) {
  if (obj.drawMode !== "transparent") return 1;
  return obj.colors && isTransparent({ ...obj, drawMode: "solid" }) ? 1
    : RULES.transparent_opacity;
}

/** The colouring for a protocol `coloring` on this object (client.messages.choose_colouring). */
export function chooseColouring(coloring, obj, legend, range, colorMap, colorMaps) {
  if (coloring === "flat" || coloring === "lit3d") return { mode: coloring };
  const names = RULES.scalar_preference[coloring];
  if (!names) return { mode: "vertex" };
  let name = names.find((s) => s in obj.scalars);
  if (name === undefined && coloring === "scalar") {
    name = Object.keys(obj.scalars).find((s) => s !== obj.clip);
  }
  if (name === undefined) return { mode: "vertex" };
  let lo = 0;
  let hi = 1;
  if (range) {
    [lo, hi] = range;
  } else if (obj.scalars[name].length) {
    lo = Infinity; hi = -Infinity;
    for (const v of obj.scalars[name]) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  }
  const map = colorMap in colorMaps ? colorMap : "hue";
  return { mode: "scalar", scalar: name, lo, hi, legend, colorMap: map };
}

function sameColouring(a, b) {
  return a.mode === b.mode && a.scalar === b.scalar && a.lo === b.lo && a.hi === b.hi
    && a.legend === b.legend && a.colorMap === b.colorMap;
}

/** `newer` carrying per-vertex data from an `older` frame that will never be applied. */
export function mergeFrames(older, newer) {
  const old = new Map(older.objects.map((u) => [`${u.object_id}\u0000${u.revision}`, u]));
  const seen = new Set();
  const merged = newer.objects.map((u) => {
    const key = `${u.object_id}\u0000${u.revision}`;
    seen.add(key);
    const prev = old.get(key);
    if (!u.positions && prev && prev.positions) {
      return { ...u, positions: prev.positions, normals: prev.normals, colors: prev.colors,
        scalars: prev.scalars };
    }
    return u;
  });
  for (const [key, u] of old) if (!seen.has(key) && u.positions) merged.push(u);
  return { ...newer, objects: merged };
}

export class ClientScene {
  constructor(colorMaps) {
    this.colorMaps = colorMaps;
    this.objects = new Map();
    this.headPosition = [0, 1.6, 0.6];
    this.headQuaternion = [1, 0, 0, 0];
    this.eyes = null;
    this.tracking = "ok";
    this.connected = false;
    this.frameId = -1;
    this.sensorTime = 0;
    this.view = null;
    this.serverInfo = {};
    this.legend = true;
    this.staleUpdates = 0;
    this.badUpdates = 0;
  }

  welcome(msg) {
    this.objects.clear();
    this.serverInfo = msg;
  }

  mesh(msg) {
    let obj;
    try {
      obj = meshObject(msg);
    } catch (exc) {
      this.badUpdates += 1;
      console.warn(`mesh ${msg.object_id} rejected: ${exc.message}`);
      return;
    }
    const prev = this.objects.get(obj.id);
    if (prev) Object.assign(obj, { transform: prev.transform, drawMode: prev.drawMode,
      visible: prev.visible, clip: prev.clip });
    this.objects.set(obj.id, obj);
  }

  frame(msg) {
    this.frameId = msg.frame_id;
    this.sensorTime = msg.sensor_time;
    this.tracking = msg.tracking;
    this.headPosition = msg.head.position_m;
    this.headQuaternion = msg.head.quaternion_wxyz;
    const eyes = msg.eyes || {};
    this.eyes = eyes.left && eyes.right ? [eyes.left, eyes.right] : null;
    this.view = msg.view;
    for (const u of msg.objects || []) {
      const obj = this.objects.get(u.object_id);
      if (!obj || obj.revision !== u.revision) { this.staleUpdates += 1; continue; }
      try {
        this.update(obj, u);
      } catch (exc) {
        this.badUpdates += 1;
        console.warn(`frame ${msg.frame_id}: update of ${u.object_id} rejected: ${exc.message}`);
      }
    }
  }

  update(obj, u) {
    const n = obj.positions.length / 3;
    if (u.positions) {
      const p = floats(u.positions, "positions");
      checkRows(p, 3 * n, "positions", obj.id);
      obj.positions = p;
      obj.positionsVersion += 1;
    }
    let attributes = false;
    if (u.colors) { obj.colors = rgba(u.colors, n); attributes = true; }
    for (const [name, a] of Object.entries(u.scalars || {})) {
      const v = floats(a, `scalars.${name}`);
      checkRows(v, n, `scalar ${name}`, obj.id);
      if (RULES.intensity_names.includes(name)) obj.intensity = v;
      else obj.scalars[name] = v;
      attributes = true;
    }
    if (attributes) obj.attributesVersion += 1;
    if (u.transform) obj.transform = u.transform.flat();
    obj.drawMode = u.draw_mode ?? "solid";
    obj.visible = u.visible ?? true;
    obj.clip = u.clip_scalar || "";
    const want = chooseColouring(u.coloring ?? "lighting", obj, this.legend, u.color_range,
      u.color_map ?? "hue", this.colorMaps);
    if (!sameColouring(want, obj.colouring)) obj.colouring = want;
  }
}
