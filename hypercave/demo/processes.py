"""The demo's processes: the chassis, each server and the viewer started as an installation
starts them, each an OS process of its own, and stopped together.

Why `subprocess` with `sys.executable -m ...` and not `multiprocessing`: the children are the
commands an operator runs (`hypercave simulate`, `hypercave serve`) and the demo's screen,
configured by TOML files and flags as on an installation, with nothing pickled and no state
inherited from the demo (no fork of a process with threads, no GL or asyncio state copied).
Each child gets a process group of its own, so a Ctrl-C at the terminal reaches the demo
alone, which stops them (SIGTERM, then SIGKILL after a grace period) and reaps them; each is
also told to end when the demo does, however it ends (Linux's parent-death signal, see
`die_with_parent`), so none outlives a demo that was killed.

Readiness and figures come back as JSON lines on the child's stdout (`--announce`: "listening"
with the address; `serve --log-json`: the status figures); what a child says on stderr goes to
a log file in the run's folder, and its last line goes with the one line that says a child died.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: The demo's pid, in each child's environment: the child ends when that process does.
PARENT_ENV = "HYPERCAVE_DEMO_PARENT"
#: Seconds a child has to end after SIGTERM before it is killed.
STOP_GRACE_S = 10.0
_PR_SET_PDEATHSIG = 1


class DemoError(RuntimeError):
    """The demo could not run (no EGL, a server that does not answer); says what to do."""


def exit_description(status: int) -> str:
    """'exited with status N' or 'was killed by SIGNAME' for a Popen return code."""
    if status < 0:
        try:
            name = signal.Signals(-status).name
        except ValueError:
            name = f"signal {-status}"
        return f"was killed by {name}"
    return f"exited with status {status}"


class ChildDied(DemoError):
    """A child ended while the demo still needed it."""

    def __init__(self, child: Child) -> None:
        self.child = child
        self.status = int(child.proc.returncode)
        last = child.last_line()
        super().__init__(f"the {child.name} (pid {child.pid}) {exit_description(self.status)}"
                         f"{f' ({last})' if last else ''}; the other processes were stopped")


def die_with_parent() -> None:
    """In a child: end (SIGTERM) when the demo that started it ends, and at once when it has
    already ended. Does nothing outside a demo, or where Linux's prctl is missing."""
    parent = os.environ.get(PARENT_ENV)
    if not parent:
        return
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM),
                                                    0, 0, 0)
    if os.getppid() != int(parent):  # the demo ended before the signal was asked for
        raise SystemExit(1)


def command_argv(*args: str) -> list[str]:
    """The argv of `hypercave ARGS...` run as a child of the demo (see `hypercave.demo.child`)."""
    return [sys.executable, "-m", "hypercave.demo.child", *args]


class Child:
    """One child process: its stdout read line by line (events queued, the last figures
    kept), its stderr in a log file, its stdin a pipe when it takes commands."""

    def __init__(self, name: str, argv: list[str], log_path: Path, stdin: bool = False) -> None:
        self.name = name
        self.log_path = log_path
        self.stopping = False  # the demo asked it to end: its exit is no failure
        self.events: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.figures: dict[str, Any] | None = None  # the newest JSON line that is no event
        env = {**os.environ, PARENT_ENV: str(os.getpid())}
        with open(log_path, "w", encoding="utf-8") as log:
            self.proc = subprocess.Popen(
                argv, stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=log, text=True, bufsize=1, env=env,
                process_group=0)
        self._reader = threading.Thread(target=self._read, name=f"hypercave-demo-{name}",
                                        daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self.proc.pid

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            try:
                message = json.loads(line)
            except ValueError:
                continue  # a human line (simulate's banner): not for the demo
            if not isinstance(message, dict):
                continue
            if "event" in message:
                self.events.put(message)
            else:
                self.figures = message
        self.events.put(None)  # its stdout closed: it ended, or is ending

    def take_events(self) -> list[dict[str, Any]]:
        """The events queued so far, without waiting."""
        events = []
        while True:
            try:
                event = self.events.get_nowait()
            except queue.Empty:
                return events
            if event is not None:
                events.append(event)

    def send(self, message: dict[str, Any]) -> None:
        """One JSON command line on the child's stdin (lost when it has ended: its exit says
        why)."""
        assert self.proc.stdin is not None, f"the {self.name} takes no commands"
        with contextlib.suppress(BrokenPipeError, OSError, ValueError):
            self.proc.stdin.write(json.dumps(message) + "\n")
            self.proc.stdin.flush()

    def last_line(self) -> str:
        """The last line the child wrote on stderr ('' when none)."""
        try:
            lines = self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            return ""
        lines = [line.strip() for line in lines if line.strip()]
        return lines[-1][:300] if lines else ""

    def drained(self) -> None:
        """Wait (briefly) until everything the ended child wrote on stdout was read."""
        self._reader.join(2.0)

    def terminate(self) -> None:
        """Ask the child to end (SIGTERM); its exit is then expected."""
        self.stopping = True
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)


class Processes:
    """The demo's children: started, watched (a child that dies raises `ChildDied` from the
    next wait) and stopped together, also on an exception or Ctrl-C (use it as a context)."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.children: list[Child] = []

    def start(self, name: str, argv: list[str], stdin: bool = False) -> Child:
        """Start a child; its stderr goes to FOLDER/NAME-N.log."""
        log = self.folder / f"{name.replace(' ', '-')}-{len(self.children)}.log"
        child = Child(name, argv, log, stdin=stdin)
        self.children.append(child)
        return child

    def check(self) -> None:
        """Raise ChildDied for the first child that ended without being asked to."""
        for child in self.children:
            if not child.stopping and child.proc.poll() is not None:
                child.drained()
                child.stopping = True  # reported once
                raise ChildDied(child)

    def next_event(self, child: Child, timeout: float) -> dict[str, Any] | None:
        """The child's next event within `timeout` s, else None; ChildDied when any child
        died meanwhile (the events it sent before it died come first)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                event = child.events.get(timeout=max(0.0, min(0.05, deadline - time.monotonic())))
            except queue.Empty:
                event = None
            if event is not None:
                return event
            self.check()
            if time.monotonic() >= deadline:
                return None

    def wait_event(self, child: Child, name: str, timeout: float) -> dict[str, Any]:
        """Wait for the child's event `name` (others are skipped); DemoError after `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DemoError(f"the {child.name} (pid {child.pid}) did not report "
                                f"{name!r} within {timeout:.0f} s")
            event = self.next_event(child, left)
            if event is not None and event.get("event") == name:
                return event

    def stop(self, child: Child, timeout: float = STOP_GRACE_S) -> int:
        """End one child (SIGTERM, SIGKILL after `timeout`) and reap it; its exit status."""
        child.terminate()
        try:
            return child.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            child.proc.kill()
            return child.proc.wait()
        finally:
            child.drained()

    def stop_all(self, timeout: float = STOP_GRACE_S) -> None:
        """End every child still running: SIGTERM to all, SIGKILL to any left after
        `timeout`, every one reaped. Ctrl-C cannot cut this short (no child left behind)."""
        with _signals_held():
            for child in self.children:
                child.terminate()
            deadline = time.monotonic() + timeout
            for child in self.children:
                try:
                    child.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    child.proc.kill()
                    child.proc.wait()
            for child in self.children:
                if child.proc.stdin is not None:
                    with contextlib.suppress(OSError):
                        child.proc.stdin.close()

    def __enter__(self) -> Processes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ignore SIGINT, SIGTERM and SIGHUP while the children are being stopped (main thread
    only; elsewhere nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
    old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in sigs}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def interrupted_by_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP interrupt the demo as Ctrl-C does (KeyboardInterrupt), so that it
    stops its children whichever way it is told to end (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(_signum: int, _frame: Any) -> None:
        raise KeyboardInterrupt

    sigs = (signal.SIGTERM, signal.SIGHUP)
    old = {sig: signal.signal(sig, interrupt) for sig in sigs}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
