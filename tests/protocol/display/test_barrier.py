"""The sync barrier's rules alone: reports and time in, releases, swaps and leaves out."""

from __future__ import annotations

from protocol.display.barrier import Left, Rejoined, Release, SendSwap, SyncBarrier


def two_screens(timeout: float = 0.1) -> SyncBarrier:
    b = SyncBarrier(timeout)
    b.join(1)
    b.join(2)
    return b


def test_a_frame_waits_for_every_member_then_all_flip_together():
    b = two_screens()
    assert b.offer(0, now=0.0) == [Release(0), SendSwap(0, 2)]  # nothing shown yet: go
    assert b.offer(1, now=0.01) == []  # held until both presented 0
    assert b.report(1, 0, presented=True, now=0.02) == []
    assert b.next_deadline == 0.11  # the wait on screen 2 started at the offer
    assert b.report(2, 0, presented=True, now=0.03) == [Release(1), SendSwap(1, 2)]
    assert b.next_deadline is None


def test_a_newer_frame_replaces_the_held_one():
    b = two_screens()
    b.offer(0, 0.0)
    b.offer(1, 0.01)
    b.offer(2, 0.02)
    b.report(1, 0, True, 0.03)
    assert b.report(2, 0, True, 0.04) == [Release(2), SendSwap(2, 2)]


def test_two_phase_members_hold_the_swap_until_every_one_is_ready():
    b = two_screens()
    b.offer(0, 0.0)
    b.report(1, 0, presented=False, now=0.001)  # screen 1 reports ready: two-phase from now
    b.report(1, 0, True, 0.002)
    b.report(2, 0, True, 0.003)
    assert b.offer(1, 0.01) == [Release(1)]  # released, the swap waits for 1's ready
    assert b.report(2, 1, True, 0.02) == []
    assert b.report(1, 1, False, 0.03) == [SendSwap(1, 2)]


def test_a_late_member_leaves_at_the_deadline_and_rejoins_when_in_time():
    b = two_screens()
    b.offer(0, 0.0)
    b.report(1, 0, True, 0.01)
    b.offer(1, 0.02)
    assert b.tick(0.05) == []  # before the deadline: nothing
    assert b.tick(0.125) == [Left(2, "present", 0), Release(1), SendSwap(1, 1)]
    assert not b.members[2].in_barrier and b.in_barrier() == 1
    # it keeps being sent frames and catches up with the newest in time: back in
    assert b.report(2, 1, True, 0.15) == [Rejoined(2)]
    # too late for the next release: it stays out
    b.report(1, 1, True, 0.16)
    b.offer(2, 0.17)
    b.report(1, 2, True, 0.18)
    b.members[2].in_barrier = False
    assert b.report(2, 2, True, 0.17 + 0.2) == []


def test_a_two_phase_member_rejoins_only_with_a_ready_report_before_the_swap():
    b = two_screens()
    b.offer(0, 0.0)
    b.report(2, 0, False, 0.001)
    b.report(1, 0, True, 0.002)
    b.report(2, 0, True, 0.003)
    b.offer(1, 0.01)  # released; swap waits for 2's ready
    assert b.tick(0.2) == [Left(2, "ready", 1), SendSwap(1, 1)]
    assert b.report(2, 1, True, 0.21) == []  # presenting after the swap proves nothing
    b.report(1, 1, True, 0.22)
    assert b.offer(2, 0.23) == [Release(2), SendSwap(2, 1)]
    assert b.report(2, 2, False, 0.24) == [Rejoined(2)]


def test_a_leaving_display_does_not_hold_the_others():
    b = two_screens()
    b.offer(0, 0.0)
    b.report(1, 0, True, 0.01)
    b.offer(1, 0.02)
    assert b.leave(2, 0.03) == [Release(1), SendSwap(1, 1)]
    assert b.report(7, 1, True, 0.04) == []  # not a member: ignored
