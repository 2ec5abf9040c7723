"""docs/make_performance.py writes the benches' tables and charts into docs/performance.md."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def load_script():
    spec = importlib.util.spec_from_file_location("make_performance",
                                                  ROOT / "docs" / "make_performance.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_measured_part_holds_each_bench_s_table_and_chart(tmp_path):
    mp = load_script()
    results, charts = tmp_path / "results", tmp_path / "charts"
    results.mkdir()
    (results / "demo_latency.json").write_text(json.dumps({
        "title": "the demo", "when": "2026-12-25T08:00:00", "load": 1.25,
        "columns": ["stop", "frames/s"], "rows": [["tesseract", 48.5]], "notes": ["one note"]}))
    (results / "demo_latency_lod.png").write_bytes(b"\x89PNG chart")
    part = mp.measured(results, charts, load=0.5)
    assert "| tesseract | 48.5" in part and "load 1.25" in part and "- one note" in part
    assert "`server_latency`: not measured yet" in part  # missing results are said, not hidden
    assert (charts / "demo_latency_lod.png").read_bytes() == b"\x89PNG chart"
    assert "images/performance/demo_latency_lod.png" in part
    page = mp.with_measured("# Performance\n\nprose\n", part)
    again = mp.with_measured(page.replace("48.5", "50"), part)
    assert again == page and page.startswith("# Performance\n\nprose\n")  # prose kept


def test_the_page_s_measured_part_is_marked():
    page = (ROOT / "docs" / "performance.md").read_text()
    mp = load_script()
    assert page.count(mp.BEGIN) == 1 and page.count(mp.END) == 1


def test_the_documents_name_no_path_of_the_machine_that_wrote_them():
    import re
    import subprocess

    tracked = subprocess.run(["git", "ls-files", "*.md"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    machine_path = re.compile(r"(?<![\w.])/(?:work|home|tmp|root|Users|mnt)/\w")
    found = [(name, m.group(0)) for name in tracked
             for m in machine_path.finditer((ROOT / name).read_text(encoding="utf-8"))]
    assert found == []
