// The browser display: connects to the server that served the page (ws://, or wss:// when the
// page came over https), says hello as one more display, draws every frame it can and reports
// each presented one with `stats` (render_ms included: the server's level of detail reads it),
// its canvas drawn at fewer pixels while its frames pass the server's display_hz (quality.js).
import * as THREE from "three";
import { ControlState, keyName } from "./controls.js";
import { RenderQuality } from "./quality.js";
import { Renderer, eyePositions, hueColour, offAxis, useAssets } from "./render.js";
import { ClientScene, mergeFrames, useSceneRules } from "./scene.js";
import { ProtocolError, Session } from "./wire.js";
import { XrSession } from "./xr.js";

const EYE_SEPARATION = 0.064;
const RETRY_MIN_S = 0.25;
const RETRY_MAX_S = 4.0;

function el(id) { return document.getElementById(id); }

class App {
  constructor(vocabulary, assets, params) {
    this.vocabulary = vocabulary;
    this.assets = assets;
    this.params = params;
    this.scene = new ClientScene(vocabulary.color_maps);
    this.canvas = el("view");
    // ?antialias=0: no multisampling (a software rasteriser's cost; the bench compares alike)
    this.renderer = new Renderer(this.canvas, vocabulary.color_maps,
      { antialias: params.get("antialias") !== "0" });
    this.controls = new ControlState(assets.controls, vocabulary.rotation6_planes,
      params.get("token"));
    this.stereo = params.get("stereo") === "anaglyph" ? "anaglyph" : "mono";
    // the canvas's scale holds the server's display_hz; ?hold_rate=0 keeps the full scale
    this.quality = new RenderQuality(assets.quality);
    this.holdRate = params.get("hold_rate") !== "0";
    this.showHelp = false;
    this.ws = null;
    this.session = null;
    this.pending = null; // newest frame not yet drawn: {frame, arrival, decodeMs}
    this.held = null; // --sync: a frame waiting for its swap
    this.swapId = -1;
    this.needsDraw = true;
    this.retry = RETRY_MIN_S;
    // what tests and the bench read (window.hypercave.state)
    this.state = { connected: false, presented: 0, dropped: 0, statsSent: 0, frameId: -1,
      eye4d: null, errors: [], renderMs: [], arrivalToPixelsMs: [], xrViews: 0,
      posesSent: 0, clientId: null, controlAllowed: false, scale: 1, adaptingSent: 0 };
    this.xr = new XrSession(this);
  }

  start() {
    this.bindInput();
    this.connect();
    const loop = () => { this.tick(); requestAnimationFrame(loop); };
    requestAnimationFrame(loop);
    this.xr.offer(el("enter-vr"));
  }

  url() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    return this.params.get("server") || `${scheme}://${location.host}/`;
  }

  hello() {
    const m = { type: "hello", client: this.params.get("name") || `browser-${navigator.platform}`,
      role: "display", eye: this.stereo === "anaglyph" ? "stereo" : "mono",
      capabilities: ["mesh", "transform", "float16", "swap", "browser"] };
    const wall = this.params.get("wall");
    if (wall) m.wall = wall;
    if (this.controls.token) m.token = this.controls.token;
    return m;
  }

  connect() {
    const ws = new WebSocket(this.url(), this.vocabulary.protocol);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      this.session = new Session("client", this.vocabulary);
      ws.send(this.session.send(this.hello()));
      this.retry = RETRY_MIN_S;
    };
    ws.onmessage = (event) => this.receive(event.data);
    ws.onclose = () => {
      this.session = null;
      this.setConnected(false);
      setTimeout(() => this.connect(), this.retry * 1000);
      this.retry = Math.min(RETRY_MAX_S, this.retry * 2);
    };
  }

  setConnected(value) {
    if (this.state.connected !== value) this.needsDraw = true;
    this.state.connected = value;
    this.scene.connected = value;
  }

  send(message) {
    if (!this.session || !this.session.allows(message.type) || this.ws.readyState !== 1) {
      return false;
    }
    this.ws.send(this.session.send(message));
    return true;
  }

  receive(data) {
    const arrival = performance.now();
    let msg;
    try {
      msg = this.session.receive(data);
    } catch (exc) {
      if (!(exc instanceof ProtocolError)) throw exc;
      this.state.errors.push(exc.message);
      console.warn(`bad message from server ignored: ${exc.message}`);
      return;
    }
    if (msg === null) return;
    const decodeMs = performance.now() - arrival;
    switch (msg.type) {
      case "welcome":
        this.scene.welcome(msg);
        this.quality.periodMs = this.holdRate && msg.display_hz > 0 ? 1000 / msg.display_hz
          : null;
        this.state.clientId = msg.client_id;
        this.state.controlAllowed = msg.control_allowed;
        this.setConnected(true);
        break;
      case "mesh":
        this.scene.mesh(msg);
        this.needsDraw = true;
        break;
      case "frame":
        if (this.pending) {
          this.pending.frame = mergeFrames(this.pending.frame, msg);
          this.state.dropped += 1;
          this.pending.arrival = arrival;
          this.pending.decodeMs = decodeMs;
        } else {
          this.pending = { frame: msg, arrival, decodeMs };
        }
        break;
      case "swap":
        this.swapId = Math.max(this.swapId, msg.frame_id);
        break;
      case "error":
        if (msg.ref_type === "pose") this.xr.refused();
        this.state.errors.push(`${msg.code}: ${msg.message}`);
        console.warn(`server error ${msg.code}: ${msg.message}`);
        break;
      default:
        break;
    }
  }

  /** The frame to show now (held for its swap on a --sync server), or null. */
  takeFrame() {
    let next = this.pending;
    this.pending = null;
    if (!this.scene.serverInfo.sync) return next;
    if (next) {
      if (this.held) {
        next = { ...next, frame: mergeFrames(this.held.frame, next.frame) };
        this.state.dropped += 1;
      }
      this.held = next;
    }
    if (this.held && this.swapId >= this.held.frame.frame_id) {
      next = this.held;
      this.held = null;
      return next;
    }
    return null;
  }

  wall() {
    const walls = this.scene.serverInfo.room?.walls;
    const name = this.params.get("wall");
    if (walls && typeof walls === "object") {
      const spec = name ? walls[name] : Object.values(walls)[0];
      if (spec?.lower_left && spec.lower_right && spec.upper_left) return spec;
    }
    return this.assets.desk_wall; // client.config.DESK_WALL
  }

  /** The largest viewport of the wall's aspect inside the canvas (square pixels). */
  viewport(wall) {
    const w = this.canvas.width;
    const h = this.canvas.height;
    const d = (a, b) => Math.hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    const aspect = d(wall.lower_right, wall.lower_left) / d(wall.upper_left, wall.lower_left);
    let vw = w;
    let vh = Math.round(w / aspect);
    if (vh > h) { vh = h; vw = Math.round(h * aspect); }
    return [Math.floor((w - vw) / 2), Math.floor((h - vh) / 2), vw, vh];
  }

  resize() {
    const dpr = (window.devicePixelRatio || 1) * this.quality.scale;
    const w = Math.round(this.canvas.clientWidth * dpr);
    const h = Math.round(this.canvas.clientHeight * dpr);
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.renderer.gl.setSize(w, h, false);
      this.needsDraw = true;
    }
  }

  tick() {
    if (this.xr.active) return; // the XR session's own frame loop draws
    this.resize();
    const next = this.takeFrame();
    if (next) {
      this.scene.frame(next.frame);
      this.needsDraw = true;
    }
    if (!this.needsDraw) return;
    this.needsDraw = false;
    const t0 = performance.now();
    this.renderer.sync(this.scene);
    this.renderer.clear();
    const wall = this.wall();
    const vp = this.viewport(wall);
    const s = this.scene;
    if (this.stereo === "anaglyph") {
      const [left, right] = s.eyes ? s.eyes.map((e) => new THREE.Vector3(...e))
        : eyePositions(s.headPosition, s.headQuaternion, EYE_SEPARATION);
      const l = offAxis(wall, left);
      const r = offAxis(wall, right);
      this.renderer.drawEye(l.proj, l.view, vp, [true, false, false, true]);
      this.renderer.drawEye(r.proj, r.view, vp, [false, true, true, true]);
    } else {
      const m = offAxis(wall, new THREE.Vector3(...s.headPosition));
      this.renderer.drawEye(m.proj, m.view, vp);
    }
    this.drawOverlays();
    this.presented(next, t0);
  }

  /** After a draw: finish the GPU work, time it and report the frame (a `stats` message). */
  presented(next, t0) {
    this.renderer.gl.getContext().finish();
    const now = performance.now();
    const renderMs = now - t0;
    this.state.renderMs.push(renderMs);
    if (this.state.renderMs.length > 4096) this.state.renderMs.shift();
    // the scale is the canvas's: an XR session draws into its own layer, charged in full
    const xr = this.xr.active;
    const stepped = !xr && this.quality.frame(renderMs, now);
    if (stepped) {
      this.state.scale = this.quality.scale;
      console.info(`render scale ${this.quality.scale} (frames of ${renderMs.toFixed(1)} ms `
        + `against a ${this.quality.periodMs.toFixed(1)} ms period)`);
    }
    const adapting = !xr && (stepped || this.quality.adapting(now));
    if (!next) return;
    this.state.presented += 1;
    this.state.frameId = next.frame.frame_id;
    this.state.eye4d = next.frame.view?.eye_4d ?? null;
    this.state.mode = next.frame.view?.mode ?? null;
    this.state.arrivalToPixelsMs.push(now - next.arrival);
    if (this.state.arrivalToPixelsMs.length > 4096) this.state.arrivalToPixelsMs.shift();
    const latency = Date.now() - this.scene.sensorTime * 1000;
    const stats = { type: "stats", frame_id: next.frame.frame_id, presented: true,
      decode_ms: next.decodeMs, render_ms: renderMs, dropped: this.state.dropped, adapting };
    if (latency >= 0 && latency < 1e6) stats.latency_ms = latency;
    if (this.send(stats)) {
      this.state.statsSent += 1;
      if (adapting) this.state.adaptingSent += 1;
    }
  }

  drawOverlays() {
    const s = this.scene;
    const status = el("status");
    const text = !s.connected ? "waiting for server" : s.tracking !== "ok" ? "tracking lost" : "";
    status.textContent = text;
    status.hidden = text === "";
    el("help").hidden = !this.showHelp;
    this.drawLegend();
  }

  drawLegend() {
    const canvas = el("legend");
    const c = this.scene.legend ? [...this.scene.objects.values()].map((o) => o.colouring)
      .find((k) => k.mode === "scalar" && k.legend) : null;
    canvas.hidden = !c;
    if (!c) return;
    const key = `${c.scalar}|${c.colorMap}|${c.lo.toPrecision(3)}|${c.hi.toPrecision(3)}`;
    if (canvas.dataset.key === key) return;
    canvas.dataset.key = key;
    const g = canvas.getContext("2d");
    const barH = 160;
    const barW = 18;
    const pad = 6;
    g.font = "14px sans-serif";
    const labels = [Number(c.hi.toPrecision(3)).toString(), Number(c.lo.toPrecision(3)).toString()];
    const textW = Math.max(...[...labels, c.scalar].map((t) => g.measureText(t).width));
    canvas.width = Math.ceil(pad * 3 + barW + textW);
    canvas.height = pad * 3 + 16 + barH;
    g.fillStyle = "rgba(0,0,0,0.63)";
    g.fillRect(0, 0, canvas.width, canvas.height);
    const hues = this.vocabulary.color_maps[c.colorMap];
    for (let y = 0; y < barH; y++) {
      const [r, gr, b] = hueColour(1 - y / (barH - 1), hues);
      g.fillStyle = `rgb(${255 * r},${255 * gr},${255 * b})`;
      g.fillRect(pad, 2 * pad + 16 + y, barW, 1);
    }
    g.fillStyle = "white";
    g.font = "14px sans-serif";
    g.textBaseline = "top";
    g.fillText(c.scalar, pad, pad);
    g.fillText(labels[0], 2 * pad + barW, 2 * pad + 16);
    g.textBaseline = "bottom";
    g.fillText(labels[1], 2 * pad + barW, canvas.height - pad);
  }

  act(action) {
    if (action === null) return;
    if (action === "help") { this.showHelp = !this.showHelp; this.needsDraw = true; }
    else if (action === "legend") { this.scene.legend = !this.scene.legend; this.needsDraw = true; }
    else if (action === "quit") this.ws?.close();
    else this.send(action);
  }

  bindInput() {
    el("help").textContent = this.assets.controls.help_lines.join("\n");
    window.addEventListener("keydown", (event) => {
      const name = keyName(event);
      if (name === null || (name === "SLASH" && !event.shiftKey)) return;
      event.preventDefault();
      this.act(this.controls.key(name));
    });
    let drag = null;
    this.canvas.addEventListener("contextmenu", (event) => event.preventDefault());
    this.canvas.addEventListener("pointerdown", (event) => {
      drag = { button: event.button, x: event.clientX, y: event.clientY, shift: event.shiftKey };
      this.canvas.setPointerCapture(event.pointerId);
    });
    this.canvas.addEventListener("pointerup", () => { drag = null; });
    this.canvas.addEventListener("pointermove", (event) => {
      if (!drag) return;
      this.act(this.controls.drag(event.clientX - drag.x, event.clientY - drag.y,
        drag.button === 2, drag.shift));
      drag.x = event.clientX;
      drag.y = event.clientY;
    });
    this.canvas.addEventListener("wheel", (event) => {
      event.preventDefault();
      this.act(this.controls.wheel(-Math.sign(event.deltaY)));
    }, { passive: false });
  }
}

async function main() {
  const params = new URLSearchParams(location.search);
  let vocabulary;
  let assets;
  try {
    [vocabulary, assets] = await Promise.all(["/vocabulary.json", "/client.json"].map(
      async (path) => {
        const reply = await fetch(path);
        if (!reply.ok) throw new Error(`${path}: HTTP ${reply.status}`);
        return reply.json();
      }));
  } catch (exc) {
    el("status").textContent = `cannot load the client's tables from the server: ${exc.message}`;
    return;
  }
  useAssets(assets);
  useSceneRules(assets.scene);
  document.body.style.background = `rgb(${assets.look.background.map((c) => 255 * c)})`;
  const app = new App(vocabulary, assets, params);
  window.hypercave = app;
  app.start();
}

main();
