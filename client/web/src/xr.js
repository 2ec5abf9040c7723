// WebXR (immersive-vr): one "Enter VR" button; in VR each eye is drawn with the projection and
// view the XR frame gives, the geometry staying in room metres (the local-floor space is the
// room: origin on the floor, +y up, -z ahead), so the headset's own pose gives the 3D parallax
// at its native latency and only the 4D view waits on the network.
//
// The headset is the tracker: every XR frame the page sends its head and both controllers
// (grip poses, xr-standard buttons as bits) as a `pose` message, when the server let it control
// (welcome.control_allowed); the server's `--tracker browser` maps them like a chassis. A
// refused pose (another headset drives, no browser tracker) stops the sending: this one watches.
import * as THREE from "three";

function devicePose(transform, buttons = 0) {
  const p = transform.position;
  const q = transform.orientation;
  return { position_m: [p.x, p.y, p.z], quaternion_wxyz: [q.w, q.x, q.y, q.z], buttons };
}

function buttonBits(gamepad) {
  let bits = 0;
  (gamepad?.buttons ?? []).slice(0, 16).forEach((b, i) => { if (b.pressed) bits |= 1 << i; });
  return bits;
}

export class XrSession {
  constructor(app) {
    this.app = app;
    this.active = false;
    this.session = null;
    this.space = null;
    this.target = null;
    this.watching = false; // a pose was refused: this headset only watches
  }

  async offer(button) {
    const xr = navigator.xr;
    const ok = xr ? await xr.isSessionSupported("immersive-vr").catch(() => false) : false;
    button.hidden = !ok;
    if (!ok) {
      if (!window.isSecureContext) console.info("WebXR needs https (docs/operator-guide.md)");
      return;
    }
    button.onclick = () => (this.active ? this.session.end() : this.enter());
  }

  async enter() {
    const app = this.app;
    const gl = app.renderer.gl.getContext();
    try {
      this.session = await navigator.xr.requestSession("immersive-vr",
        { optionalFeatures: ["local-floor"] });
      if (!gl.getContextAttributes().xrCompatible) await gl.makeXRCompatible();
      const layer = new XRWebGLLayer(this.session, gl);
      this.session.updateRenderState({ baseLayer: layer });
      this.space = await this.session.requestReferenceSpace("local-floor")
        .catch(() => this.session.requestReferenceSpace("local"));
    } catch (exc) {
      app.state.errors.push(`cannot enter VR: ${exc.message}`);
      console.warn(`cannot enter VR: ${exc.message}`);
      this.session = null;
      return;
    }
    this.active = true;
    this.watching = false;
    el("enter-vr").textContent = "Exit VR";
    this.session.addEventListener("end", () => {
      this.active = false;
      this.session = null;
      el("enter-vr").textContent = "Enter VR";
      app.needsDraw = true;
    });
    this.session.requestAnimationFrame((t, frame) => this.onFrame(t, frame));
  }

  refused() { this.watching = true; }

  onFrame(_time, frame) {
    const session = frame.session ?? this.session;
    if (!this.active || !session) return;
    session.requestAnimationFrame((t, f) => this.onFrame(t, f));
    const app = this.app;
    const pose = frame.getViewerPose(this.space);
    if (!pose) return;
    this.sendPose(frame, pose);
    const next = app.takeFrame();
    if (next) app.scene.frame(next.frame);
    const t0 = performance.now();
    const r = app.renderer;
    r.sync(app.scene);
    const layer = session.renderState.baseLayer;
    if (layer.framebuffer) {
      // the headset's framebuffer: three.js draws into it through a render target of its size
      if (!this.target) {
        this.target = new THREE.WebGLRenderTarget(layer.framebufferWidth,
          layer.framebufferHeight);
      }
      r.gl.setRenderTargetFramebuffer(this.target, layer.framebuffer);
      r.gl.setRenderTarget(this.target);
    } else {
      r.gl.setRenderTarget(null);
    }
    r.clear();
    for (const view of pose.views) {
      const vp = layer.getViewport(view);
      const proj = new THREE.Matrix4().fromArray(view.projectionMatrix);
      const viewMatrix = new THREE.Matrix4().fromArray(view.transform.inverse.matrix);
      r.drawEye(proj, viewMatrix, [vp.x, vp.y, vp.width, vp.height]);
      app.state.xrViews += 1;
    }
    app.state.xrEyes = pose.views.map((v) => v.eye);
    app.presented(next, t0);
  }

  sendPose(frame, viewer) {
    const app = this.app;
    if (this.watching || !app.state.controlAllowed) return;
    const message = { type: "pose", time: Date.now() / 1000,
      head: devicePose(viewer.transform) };
    for (const source of frame.session?.inputSources ?? this.session.inputSources ?? []) {
      if (source.handedness !== "left" && source.handedness !== "right") continue;
      const grip = source.gripSpace && frame.getPose(source.gripSpace, this.space);
      if (grip) message[source.handedness] = devicePose(grip.transform, buttonBits(source.gamepad));
    }
    if (app.send(message)) app.state.posesSent += 1;
  }
}

function el(id) { return document.getElementById(id); }
