"""Shared helpers of the hardening tests: a record of what each test tried (docs/reliability.md)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from bench.bench_reliability import record


@pytest.fixture
def rec(request) -> Callable[..., None]:
    """record(area, case, tried, outcome, ok=...) with this test as the source."""
    source = f"{request.node.path.name}::{request.node.name}"

    def write(area: str, case: str, tried: int, outcome: str, ok: bool = True, **fig) -> None:
        record(area, case, tried, outcome, ok=ok, source=source, **fig)

    return write
