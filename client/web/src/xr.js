// WebXR (immersive-vr): not offered yet; the page stays a desktop display.
export class XrSession {
  constructor(app) { this.app = app; this.active = false; }

  offer(button) { button.hidden = true; }
}
