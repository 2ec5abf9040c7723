"""The sync barrier's rules (`--sync`), sans-I/O: reports and time in, what to send out.

Every display in the barrier shows the same frame and flips together:

1. The server holds the newest frame (`offer`) until every member has presented the one
   released before it and that frame's swap has gone out; then it releases it (`Release`).
2. After a release the server sends `swap` (`SendSwap`) at once, or, once a member has shown
   it reports *ready* (`stats` with `presented: false`, two-phase), when every such member has
   reported the released frame ready.
3. A member that misses either wait by `timeout_s` leaves the barrier (`Left`): it keeps every
   frame and swap but no longer holds the others up. It rejoins (`Rejoined`) when it reports
   the newest released frame within `timeout_s` of its release (a two-phase member with a
   ready report, before the swap).

The caller passes the time (`now`, seconds on one monotonic clock) into every call and wakes
`tick` at `next_deadline`; nothing here sleeps, reads a clock or touches a socket, so every
rule can be tested alone (tests/protocol/display/test_barrier.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Member:
    """One display in the barrier: what it has reported."""

    in_barrier: bool = True
    reported_id: int = -1  # newest frame reported (ready or presented)
    presented_id: int = -1  # newest frame reported presented
    two_phase: bool = False  # it reports ready (presented: false) before presenting


@dataclass(frozen=True)
class Release:
    """Send the held frame `frame_id` (and the meshes held with it) to every client."""

    frame_id: int


@dataclass(frozen=True)
class SendSwap:
    """Send `swap` for `frame_id` to every display; `members` are in the barrier."""

    frame_id: int
    members: int


@dataclass(frozen=True)
class Left:
    """`member` missed the `phase` ("present" or "ready") wait for `frame_id` and left."""

    member: int
    phase: str
    frame_id: int


@dataclass(frozen=True)
class Rejoined:
    """`member` reported in time again and is back in the barrier."""

    member: int


Action = Release | SendSwap | Left | Rejoined


@dataclass
class SyncBarrier:
    """The barrier's state; each call returns the actions it leads to, in order."""

    timeout_s: float = 0.1
    members: dict[int, Member] = field(default_factory=dict)
    held: int | None = None  # the frame waiting for release
    released_id: int = -1
    released_at: float = 0.0
    swapped_id: int = -1
    release_deadline: float | None = None
    swap_deadline: float | None = None

    @property
    def next_deadline(self) -> float | None:
        """When `tick` must run next (None: nothing is waiting on a member)."""
        times = [t for t in (self.release_deadline, self.swap_deadline) if t is not None]
        return min(times) if times else None

    def in_barrier(self) -> int:
        """How many members hold the others up."""
        return sum(m.in_barrier for m in self.members.values())

    def join(self, member: int) -> None:
        """A display joins, in the barrier at once (it gets the frame and swap the others
        show from the caller)."""
        self.members[member] = Member()

    def leave(self, member: int, now: float) -> list[Action]:
        """A display disconnected: it must not hold the others up."""
        self.members.pop(member, None)
        return self._try_swap(now) + self._try_release(now)

    def offer(self, frame_id: int, now: float) -> list[Action]:
        """A new frame to show: it replaces any frame still held."""
        self.held = frame_id
        return self._try_release(now)

    def report(self, member: int, frame_id: int, presented: bool, now: float) -> list[Action]:
        """A display's `stats`: frame `frame_id` ready (`presented` false) or presented."""
        m = self.members.get(member)
        if m is None:
            return []
        m.reported_id = max(m.reported_id, frame_id)
        if presented:
            m.presented_id = max(m.presented_id, frame_id)
        else:
            m.two_phase = True
        out: list[Action] = []
        if not m.in_barrier and self._keeps_up(m, frame_id, presented, now):
            m.in_barrier = True
            out.append(Rejoined(member))
        return out + self._try_swap(now) + self._try_release(now)

    def tick(self, now: float) -> list[Action]:
        """Members that missed a deadline leave; what was waiting on them goes on."""
        out: list[Action] = []
        if self.release_deadline is not None and now >= self.release_deadline:
            self.release_deadline = None
            out += self._drop(lambda m: m.presented_id < self.released_id, "present")
            out += self._try_release(now)
        if self.swap_deadline is not None and now >= self.swap_deadline:
            self.swap_deadline = None
            out += self._drop(lambda m: m.two_phase and m.reported_id < self.released_id,
                              "ready")
            out += self._try_swap(now)
        return out

    # ------------------------------------------------------------------ the rules

    def _drop(self, late, phase: str) -> list[Action]:
        out: list[Action] = []
        for key, m in self.members.items():
            if m.in_barrier and late(m):
                m.in_barrier = False
                out.append(Left(key, phase, self.released_id))
        return out

    def _keeps_up(self, m: Member, frame_id: int, presented: bool, now: float) -> bool:
        # the newest released frame, within the timeout of its release; a two-phase member
        # must say so with a ready report: presenting once the swap came proves nothing
        if frame_id < self.released_id:
            return False
        on_time = now - self.released_at <= self.timeout_s
        if presented and m.two_phase:
            return on_time and self.released_id > self.swapped_id
        return on_time

    def _try_release(self, now: float) -> list[Action]:
        if self.held is None:
            return []
        if self.released_id >= 0 and self.swapped_id < self.released_id:
            return []  # the previous frame's swap is still pending
        if any(m.in_barrier and m.presented_id < self.released_id
               for m in self.members.values()):
            if self.release_deadline is None:
                self.release_deadline = now + self.timeout_s
            return []
        self.release_deadline = None
        self.released_id, self.held = self.held, None
        self.released_at = now
        return [Release(self.released_id), *self._try_swap(now)]

    def _try_swap(self, now: float) -> list[Action]:
        if self.swapped_id >= self.released_id:
            return []
        if any(m.in_barrier and m.two_phase and m.reported_id < self.released_id
               for m in self.members.values()):
            if self.swap_deadline is None:
                self.swap_deadline = now + self.timeout_s
            return []
        self.swap_deadline = None
        self.swapped_id = self.released_id
        return [SendSwap(self.released_id, self.in_barrier()), *self._try_release(now)]
