// Render scale that holds the display's frame period: the page's side of client/quality.py,
// its scales and thresholds from there (client.json's `quality`, client/webassets.py).
//
// A browser on a weak GPU (or a software rasteriser) can spend most of a frame filling pixels,
// which no coarser mesh makes cheaper. So the page draws its canvas at fewer pixels, scaled up
// by the browser (the status, help and legend are page elements: they stay sharp), and marks
// the frames it is stepping down for `adapting`, which the server's frame budget leaves out:
// the mesh is coarsened for this display only once it can make its frames no cheaper itself.
// The rungs are the canvas's scale (its multisampling is fixed when the context is made).
// Down as soon as the median of the last frames passes `high` of the period, to the first
// rung predicted (by the pixels' cost, scale squared) to fit `aim` of it; back up once the
// rung above, predicted from the ratio measured on the way down, fits `low`; a step that
// bought less than `pays` is taken back and not tried again for `rememberMs`.

function median(values) {
  const s = [...values].sort((a, b) => a - b);
  const m = s.length >> 1;
  return s.length % 2 ? s[m] : (s[m - 1] + s[m]) / 2;
}

export class RenderQuality {
  constructor({ scales, high, aim, low, window, settleMs, pays, rememberMs }) {
    Object.assign(this, { scales, high, aim, low, window, settleMs, pays, rememberMs });
    this.periodMs = null; // null: no period to hold, the full scale
    this.index = 0;
    this.frames = [];
    this.lastMs = 0;
    this.changedAt = -Infinity;
    this.came = null; // [the rung left for this one, its median]
    this.measured = new Map(); // rung -> [the rung it came from, that one's cost over it, when]
    this.useless = new Map(); // rung -> until when stepping down from it is not worth it
  }

  get scale() { return this.scales[this.index]; }

  /** Whether the last frame took longer than `high` of the period. */
  get behind() { return this.periodMs !== null && this.lastMs > this.high * this.periodMs; }

  /** Whether the display is making its frames cheaper itself (behind, a rung below to try). */
  adapting(now) { return this.behind && this.mayStepDown(now); }

  /** One frame took `renderMs` at the current scale; true when the scale changes. */
  frame(renderMs, now) {
    if (!(Number.isFinite(renderMs) && renderMs >= 0) || this.periodMs === null) return false;
    this.frames.push(renderMs);
    this.lastMs = renderMs;
    if (this.frames.length > this.window) this.frames.shift();
    if (this.frames.length < this.window) return false;
    const m = median(this.frames);
    if (this.came !== null) {
      const [above, cost] = this.came;
      this.measured.set(this.index, [above, cost / Math.max(m, 1e-3), now]);
      this.came = null;
    }
    if (now - this.changedAt < this.settleMs) return false;
    const period = this.periodMs;
    const cost = (i) => this.scales[i] ** 2;
    if (m > this.high * period && this.mayStepDown(now)) {
      let to = this.scales.length - 1;
      for (let j = this.index + 1; j < this.scales.length; j++) {
        if (m * cost(j) / cost(this.index) <= this.aim * period) { to = j; break; }
      }
      this.came = [this.index, m];
      return this.move(to, now);
    }
    const seen = this.measured.get(this.index);
    if (seen && now - seen[2] <= this.rememberMs) {
      const [above, ratio] = seen;
      if (ratio < this.pays) { // the pixels were not the cost: back, and stay
        this.useless.set(above, now + this.rememberMs);
        return this.move(above, now);
      }
      if (m * ratio < this.low * period) return this.move(above, now);
    } else if (this.index > 0 && m * cost(this.index - 1) / cost(this.index) < this.low * period) {
      return this.move(this.index - 1, now);
    }
    return false;
  }

  mayStepDown(now) {
    return this.index + 1 < this.scales.length && (this.useless.get(this.index) ?? -1) < now;
  }

  move(index, now) {
    this.index = index;
    this.changedAt = now;
    this.frames = [];
    return true;
  }
}
