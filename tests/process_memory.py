"""Memory of this test process, for the tests that check a stalled screen leaks nothing."""

from __future__ import annotations


def rss_bytes() -> int:
    """Resident set size of this process in bytes (Linux /proc, 4 KiB pages)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096
