"""The reliability table generator: newest record per case wins, areas in order, cells escaped."""

from __future__ import annotations

import pytest

from bench import bench_reliability as rr


def test_records_become_the_table(tmp_path, monkeypatch):
    log = tmp_path / "rel.jsonl"
    monkeypatch.setenv("HYPERCAVE_RELIABILITY_LOG", str(log))
    rr.record("security", "origin", 3, "403 each time", source="t::a")
    rr.record("fault", "stall", 1, "lost | then ok", source="t::b")
    rr.record("fault", "stall", 4, "lost then ok, again", ok=False, source="t::b")
    with log.open("a") as f:
        f.write('{"area": "fault", "case": "cut short')  # a killed run's last line
    entries = rr.load_records()
    assert [(e["area"], e["case"], e["tried"]) for e in entries] == [
        ("fault", "stall", 4), ("security", "origin", 3)]
    out = rr.write_report(tmp_path / "reliability.md")
    text = out.read_text()
    assert text.index("## Fault") < text.index("## Security")
    assert "| stall | 4 | lost then ok, again | **no** | `t::b` |" in text
    assert "2 cases, 1 not as expected" in text
    with pytest.raises(ValueError, match="area must be one of"):
        rr.record("nonsense", "x", 1, "y")


def test_no_records_no_document(tmp_path, monkeypatch):
    monkeypatch.setenv("HYPERCAVE_RELIABILITY_LOG", str(tmp_path / "none.jsonl"))
    assert rr.write_report(tmp_path / "r.md") is None
    assert not (tmp_path / "r.md").exists()
