"""The window back end (glfw): fullscreen on a chosen monitor or resizable on a desk, keyboard
and mouse forwarded as `control` messages, a help overlay, quad-buffer stereo where offered."""

from __future__ import annotations

import ctypes
import logging
import sys
import time
import warnings
from collections.abc import Callable

from client.app import Viewer, ViewerSettings
from client.controls import ControlState
from client.errors import ClientError

log = logging.getLogger(__name__)

GL_STEREO = 0x0C33
GL_BACK = 0x0405
GL_BACK_LEFT = 0x0402
GL_BACK_RIGHT = 0x0403
DRAW_BUFFERS = {"back-left": GL_BACK_LEFT, "back-right": GL_BACK_RIGHT, "back": GL_BACK}


def _gl_function(glfw, name: str, restype, *argtypes):
    address = glfw.get_proc_address(name)
    if not address:
        raise ClientError(f"the GL context has no {name}")
    return ctypes.CFUNCTYPE(restype, *argtypes)(address)


def _key_name(glfw, key: int) -> str | None:
    for attr in dir(glfw):
        if attr.startswith("KEY_") and getattr(glfw, attr) == key:
            return attr[4:]
    return None


def _core_profile_hints(glfw) -> None:
    """Default hints, then an OpenGL 3.3 core forward-compatible context (the renderer's GLSL)."""
    glfw.default_window_hints()
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)


def window_available() -> bool:
    """True where a window can be opened: DISPLAY (or WAYLAND_DISPLAY) set and glfw opens a
    (hidden, 1 x 1) OpenGL 3.3 window there."""
    import os

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    try:
        import glfw
    except ImportError:
        return False
    try:
        if not glfw.init():
            return False
        try:
            _core_profile_hints(glfw)
            glfw.window_hint(glfw.VISIBLE, False)
            window = glfw.create_window(1, 1, "hypercave probe", None, None)
            if not window:
                return False
            glfw.destroy_window(window)
            return True
        finally:
            glfw.terminate()
    except Exception:  # noqa: BLE001 - any failure means: no window here
        return False


def run_window(settings: ViewerSettings, fullscreen: bool = False, monitor: int = 0,
               frames: int = 0, screenshot: str | None = None,
               timeout_s: float | None = None, out=None,
               on_viewer: Callable[[Viewer, Callable[[str], None]], None] | None = None) -> int:
    """Open the window and draw until it is closed (or `frames` were presented).
    `on_viewer(viewer, set_title)` is called once the viewer runs (the demo's captions)."""
    import glfw
    import moderngl

    from client.stereo import resolve_mode

    out = out or sys.stdout
    if not glfw.init():
        raise ClientError("cannot open a window: glfw could not initialise (no display? "
                          "set DISPLAY, or use --headless)")
    try:
        want_quad = settings.stereo == "quad-buffer"

        def hints(stereo: bool) -> None:
            _core_profile_hints(glfw)
            glfw.window_hint(glfw.SAMPLES, settings.samples)
            glfw.window_hint(glfw.STEREO, stereo)
            glfw.window_hint(glfw.RESIZABLE, not fullscreen)

        mon = None
        width, height = settings.size
        if fullscreen:
            monitors = glfw.get_monitors() or []
            if not monitors:
                raise ClientError("fullscreen: glfw sees no monitor")
            if monitor >= len(monitors):
                raise ClientError(f"--monitor {monitor}: only {len(monitors)} monitor(s) "
                                  f"(0..{len(monitors) - 1})")
            mon = monitors[monitor]
            vm = glfw.get_video_mode(mon)
            width, height = vm.size.width, vm.size.height
        title = f"hypercave view: {settings.wall.name}"
        hints(want_quad)
        with warnings.catch_warnings():  # a missing stereo visual is reported below, once
            warnings.simplefilter("ignore")
            window = glfw.create_window(width, height, title, mon, None)
        if not window and want_quad:
            log.info("no stereo visual; retrying without quad-buffer")
            hints(False)
            window = glfw.create_window(width, height, title, mon, None)
        if not window:
            raise ClientError("glfw could not create an OpenGL 3.3 core window")
        glfw.make_context_current(window)
        glfw.swap_interval(1 if fullscreen else 0)
        ctx = moderngl.create_context()
        quad_ok = False
        if want_quad:
            flag = ctypes.c_ubyte(0)
            get_bool = _gl_function(glfw, "glGetBooleanv", None, ctypes.c_uint,
                                    ctypes.POINTER(ctypes.c_ubyte))
            get_bool(GL_STEREO, ctypes.byref(flag))
            quad_ok = bool(flag.value)
        mode, message = resolve_mode(settings.stereo, settings.stereo_fallback, quad_ok)
        if message:
            print(message, file=sys.stderr)
        screen = ctx.screen  # the default framebuffer; every pass sets its own viewport
        viewer = Viewer(ctx, settings).start()
        viewer.mode = mode
        titles: list[str] = []  # asked for from any thread, set here (glfw: main thread only)
        if on_viewer is not None:
            on_viewer(viewer, titles.append)
        if mode == "quad-buffer":
            draw_buffer = _gl_function(glfw, "glDrawBuffer", None, ctypes.c_uint)
            viewer.set_draw_buffer = lambda name: draw_buffer(DRAW_BUFFERS[name])
        controls = ControlState(token=settings.control_token)
        drag = {"button": None, "x": 0.0, "y": 0.0, "shift": False}

        def send(action) -> None:
            if action is None:
                return
            if action == "help":
                viewer.show_help = not viewer.show_help
            elif action == "legend":
                viewer.renderer.options.legend = not viewer.renderer.options.legend
            elif action == "quit":
                glfw.set_window_should_close(window, True)
            else:
                viewer.connection.send(action)

        def on_key(_w, key, _scancode, action, mods) -> None:
            if action in (glfw.PRESS, glfw.REPEAT):
                name = _key_name(glfw, key)
                if name is not None:
                    if name == "SLASH" and not mods & glfw.MOD_SHIFT:
                        return
                    send(controls.key(name))

        def on_button(_w, button, action, mods) -> None:
            if action == glfw.PRESS:
                x, y = glfw.get_cursor_pos(window)
                # glfw gives the modifiers only here, not with cursor moves: Shift held at the
                # press makes the whole drag a scale (Murata Table 1's "dragging the mouse")
                drag.update(button=button, x=x, y=y, shift=bool(mods & glfw.MOD_SHIFT))
            else:
                drag["button"] = None

        def on_cursor(_w, x, y) -> None:
            if drag["button"] is not None:
                four_d = drag["button"] == glfw.MOUSE_BUTTON_RIGHT
                send(controls.drag(x - drag["x"], y - drag["y"], four_d, shift=drag["shift"]))
                drag.update(x=x, y=y)

        def on_scroll(_w, _dx, dy) -> None:
            send(controls.wheel(dy))

        glfw.set_key_callback(window, on_key)
        glfw.set_mouse_button_callback(window, on_button)
        glfw.set_cursor_pos_callback(window, on_cursor)
        glfw.set_scroll_callback(window, on_scroll)
        start = last_status = time.perf_counter()
        last_draw = 0.0
        try:
            while not glfw.window_should_close(window):
                glfw.poll_events()
                if titles:
                    glfw.set_window_title(window, titles.pop())
                    titles.clear()
                now = time.perf_counter()
                if timeout_s is not None and now - start > timeout_s:
                    break
                if frames and viewer.presented >= frames:
                    break
                new = viewer.update()
                if new or now - last_draw > 0.1 or viewer.show_help:
                    size = glfw.get_framebuffer_size(window)
                    if size[0] > 0 and size[1] > 0:
                        viewer.draw(screen, size)
                        if (screenshot and frames and viewer.has_pending_frame
                                and viewer.presented + 1 >= frames):
                            _save_screen(ctx, screen, size, screenshot)
                        glfw.swap_buffers(window)
                        ctx.finish()
                        viewer.frame_presented()
                        last_draw = time.perf_counter()
                else:
                    glfw.wait_events_timeout(0.001)
                if now - last_status >= 1.0:
                    print(viewer.timing_line(), file=out, flush=True)
                    last_status = now
            print(viewer.timing_line(), file=out, flush=True)
            return 0 if not frames or viewer.presented >= frames else 1
        finally:
            viewer.close()
            ctx.release()
            glfw.destroy_window(window)
    finally:
        glfw.terminate()


def _save_screen(ctx, screen, size: tuple[int, int], path: str) -> None:
    """Write the back buffer (before the swap) as a PNG."""
    import numpy as np
    from PIL import Image

    data = screen.read(viewport=(0, 0, *size), components=3, alignment=1)
    img = np.frombuffer(data, np.uint8).reshape(size[1], size[0], 3)[::-1]
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img.copy(), "RGB").save(path)
    print(f"screenshot: {path}")
