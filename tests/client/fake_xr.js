// A scripted XR device for the browser tests: the part of the WebXR API the page uses
// (navigator.xr, XRSession, XRWebGLLayer, XRFrame, two eyes, two controllers), run before the
// page's own scripts. It draws into the page's canvas (framebuffer null), the left eye on the
// left half and the right eye on the right; window.__fakeXr is the script: the head's position,
// a walking velocity (m/s) and the right controller's buttons.
(() => {
  const script = window.__fakeXr = {
    head: [0, 1.17, 0], velocity: [0, 0, 0], buttons: 0, frames: 0, viewports: [],
    eyeSeparation: 0.064,
  };
  const IDENTITY = [0, 0, 0, 1];

  function rigid(position, orientation = IDENTITY) {
    const [x, y, z, w] = orientation;
    const m = [ // column-major rotation (x, y, z, w quaternion) and translation
      1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y), 0,
      2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x), 0,
      2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y), 0,
      position[0], position[1], position[2], 1];
    const t = position.map((p, i) => -(m[4 * i] * position[0] + m[4 * i + 1] * position[1]
      + m[4 * i + 2] * position[2]));
    const inv = [m[0], m[4], m[8], 0, m[1], m[5], m[9], 0, m[2], m[6], m[10], 0, t[0], t[1],
      t[2], 1];
    const pos = { x: position[0], y: position[1], z: position[2], w: 1 };
    return { position: pos, orientation: { x, y, z, w }, matrix: Float32Array.from(m),
      inverse: { matrix: Float32Array.from(inv) } };
  }

  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2);
    return Float32Array.from([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far),
      -1, 0, 0, (2 * far * near) / (near - far), 0]);
  }

  class FakeLayer {
    constructor(session, gl) {
      this.framebuffer = null;
      this.framebufferWidth = gl.drawingBufferWidth;
      this.framebufferHeight = gl.drawingBufferHeight;
    }

    getViewport(view) {
      const w = Math.floor(this.framebufferWidth / 2);
      script.viewports.push(view.eye);
      return { x: view.eye === "left" ? 0 : w, y: 0, width: w, height: this.framebufferHeight };
    }
  }

  class FakeFrame {
    constructor(session) { this.session = session; }

    getViewerPose() {
      const head = script.head;
      const half = script.eyeSeparation / 2;
      const aspect = (this.session.renderState.baseLayer.framebufferWidth / 2)
        / this.session.renderState.baseLayer.framebufferHeight;
      const views = ["left", "right"].map((eye, i) => ({
        eye, projectionMatrix: perspective(1.6, aspect, 0.05, 100),
        transform: rigid([head[0] + (i ? half : -half), head[1], head[2]]),
      }));
      return { transform: rigid(head), views };
    }

    getPose(space) {
      const head = script.head;
      const dx = space.hand === "left" ? -0.25 : 0.25;
      return { transform: rigid([head[0] + dx, head[1] - 0.4, head[2] - 0.3]) };
    }
  }

  class FakeSession extends EventTarget {
    constructor() {
      super();
      this.renderState = {};
      this.inputSources = ["left", "right"].map((hand) => ({
        handedness: hand, gripSpace: { hand },
        gamepad: { get buttons() {
          const bits = hand === "right" ? script.buttons : 0;
          return [0, 1, 2, 3].map((i) => ({ pressed: Boolean(bits & (1 << i)) }));
        } },
      }));
      this.last = performance.now();
    }

    updateRenderState(state) { Object.assign(this.renderState, state); }

    async requestReferenceSpace(type) { return { type }; }

    requestAnimationFrame(callback) {
      return window.requestAnimationFrame((t) => {
        const dt = Math.min(0.1, (t - this.last) / 1000);
        this.last = t;
        script.head = script.head.map((p, i) => p + script.velocity[i] * dt);
        script.frames += 1;
        callback(t, new FakeFrame(this));
      });
    }

    async end() { this.dispatchEvent(new Event("end")); }
  }

  window.XRWebGLLayer = FakeLayer;
  // no XR runtime behind this browser: its own makeXRCompatible would wait for one forever
  WebGL2RenderingContext.prototype.makeXRCompatible = async function makeXRCompatible() {};
  Object.defineProperty(navigator, "xr", { configurable: true, value: {
    isSessionSupported: async (mode) => mode === "immersive-vr",
    requestSession: async (mode) => {
      if (mode !== "immersive-vr") throw new Error(`${mode} not supported`);
      return new FakeSession();
    },
  } });
})();
