// Keyboard and mouse to `control` messages with the Python viewer's table (client/controls.py,
// Murata Table 1, served as dist/client.json "controls"): keys by glfw name, so the browser's
// KeyboardEvent.code is mapped to those names and the table itself is never copied here.

const CODE_NAMES = {
  ArrowRight: "RIGHT", ArrowLeft: "LEFT", ArrowUp: "UP", ArrowDown: "DOWN",
  PageUp: "PAGE_UP", PageDown: "PAGE_DOWN", Home: "HOME", End: "END", Equal: "EQUAL",
  Minus: "MINUS", NumpadAdd: "KP_ADD", NumpadSubtract: "KP_SUBTRACT", F1: "F1",
  Slash: "SLASH", Escape: "ESCAPE",
};

/** The glfw name of a browser key event's physical key, or null. */
export function keyName(event) {
  if (/^Key[A-Z]$/.test(event.code)) return event.code.slice(3);
  return CODE_NAMES[event.code] ?? null;
}

/** What the client remembers between inputs: its scale (the server holds everything else). */
export class ControlState {
  constructor(table, planes, token = null) {
    this.table = table; // client.controls' keys and steps
    this.planes = planes; // the protocol's rotation6 order, from /vocabulary.json
    this.token = token;
    this.scale = 1.0;
  }

  msg(fields) {
    const m = { type: "control", ...fields };
    if (this.token) m.token = this.token;
    return m;
  }

  rotation(plane, angle) {
    const r = [0, 0, 0, 0, 0, 0];
    r[this.planes.indexOf(plane)] = angle;
    return this.msg({ rotation6: r });
  }

  /** The control message for a key, a local action name ("help", "legend", "quit"), or null. */
  key(name) {
    const k = this.table;
    if (name in k.rotation_keys) {
      const [plane, sense] = k.rotation_keys[name];
      return this.rotation(plane, sense * k.rotation_step);
    }
    if (name in k.translation_keys) {
      const [axis, sense] = k.translation_keys[name];
      const t = [0, 0, 0, 0];
      t[axis] = sense * k.translation_step;
      return this.msg({ translation: t });
    }
    const simple = { M: { mode: "toggle" }, P: { draw_mode: "toggle" }, N: { object: "next" },
      L: { lighting: "next" }, O: { occlusion: "toggle" } };
    if (name in simple) return this.msg(simple[name]);
    if (name === "EQUAL" || name === "KP_ADD") return this.wheel(1);
    if (name === "MINUS" || name === "KP_SUBTRACT") return this.wheel(-1);
    if (name === "F1" || name === "SLASH") return "help";
    if (name === "C") return "legend";
    if (name === "ESCAPE") return "quit";
    return null;
  }

  /** A drag by (dx, dy) pixels: left button xz / yz, right xw / yw; Shift + left scales. */
  drag(dx, dy, fourD = false, shift = false) {
    if (shift && !fourD) {
      if (dy === 0) return null;
      const doublings = Math.min(64, Math.max(-64, -dy / this.table.drag_scale_doubling_px));
      return this.setScale(this.scale * 2 ** doublings);
    }
    if (dx === 0 && dy === 0) return null;
    const r = [0, 0, 0, 0, 0, 0];
    const step = this.table.drag_radians_per_pixel;
    r[this.planes.indexOf(fourD ? "xw" : "xz")] = dx * step;
    r[this.planes.indexOf(fourD ? "yw" : "yz")] = dy * step;
    return this.msg({ rotation6: r });
  }

  wheel(notches) { return this.setScale(this.scale * this.table.scale_step ** notches); }

  setScale(scale) {
    this.scale = Math.min(1e3, Math.max(1e-3, scale));
    return this.msg({ scale: this.scale });
  }
}
