"""Memory of this test process, for the tests that check a stalled screen leaks nothing."""

from __future__ import annotations

import os


def rss_bytes() -> int:
    """Resident set size of this process in bytes (Linux /proc, in the kernel's page size)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
