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
    page = mp.with_part("# Performance\n\nprose\n", part)
    again = mp.with_part(page.replace("48.5", "50"), part)
    assert again == page and page.startswith("# Performance\n\nprose\n")  # prose kept


def test_the_page_s_measured_part_is_marked():
    page = (ROOT / "docs" / "performance.md").read_text()
    mp = load_script()
    assert page.count(mp.BEGIN) == 1 and page.count(mp.END) == 1
    assert page.count(mp.GPU_BEGIN) == 1 and page.count(mp.GPU_END) == 1


def test_a_gpu_run_gives_the_machine_its_targets_and_tables(tmp_path):
    import io
    import tarfile

    mp = load_script()
    benches = {
        "tracker_latency": {"columns": ["path", "p99 ms"],
                            "rows": [["MotionStar chassis -> TrackerClient Sample", 0.8],
                                     ["peer: bare asyncio 64-byte write -> read", 0.3]]},
        "server_latency": {"columns": ["scene", "screens", "p99 ms"],
                           "rows": [["tesseract projection", 16, 3.0],
                                    ["  peer: bare relay, same bytes", 16, 1.0],
                                    ["3-sphere slice, 105k tets", 16, 7.0],
                                    ["3-sphere slice, 105k tets", 1, 2.0]]},
        "demo_latency": {"columns": ["stop", "frames/s"], "rows": [["whole tour", 79.0]],
                         "figures": {"tour_fps": 79.0, "tracker_rate_hz": 80.0}},
    }
    files = tmp_path / "out"
    files.mkdir()
    (files / "machine.md").write_text("- GPU: a test card\n")
    with tarfile.open(files / "results.tar.gz", "w:gz") as tar:
        for name, data in benches.items():
            raw = json.dumps({"title": name, "when": "2026-12-25", **data}).encode()
            info = tarfile.TarInfo(f"./{name}.json")
            info.size = len(raw)
            tar.addfile(info, io.BytesIO(raw))
        info = tarfile.TarInfo("./server_latency.png")
        info.size = 4
        tar.addfile(info, io.BytesIO(b"\x89PNG"))
    part = mp.gpu_part(files, tmp_path / "charts")
    assert "- GPU: a test card" in part
    assert "chassis to `Sample`, p99 ms: 0.8 (under 1): met" in part
    assert "tesseract projection, end to end with 16 screens, p99 ms: 3 (under 5): met" in part
    assert "3-sphere slice, 105k tets, end to end with 16 screens, p99 ms: 7 (under 5): " \
        "**not met**" in part
    assert "whole tour: 79 (the tracker's 80.0 Hz): met" in part
    assert part.count("**not met**") == 1  # the peer's row and the 1-screen row are no target
    assert "`client_frame_time`: not measured yet" in part
    assert (tmp_path / "charts" / "server_latency.png").read_bytes() == b"\x89PNG"
    assert "(images/performance/gpu/server_latency.png)" in part
    page = mp.with_part("# P\n" + mp.BEGIN + "\nkept\n" + mp.END + "\n", part, mp.GPU_BEGIN,
                        mp.GPU_END)
    assert "kept" in page and page.count(mp.GPU_BEGIN) == 1
    assert mp.with_part(page, part, mp.GPU_BEGIN, mp.GPU_END) == page


def test_the_documents_name_no_path_of_the_machine_that_wrote_them():
    import re
    import subprocess

    tracked = subprocess.run(["git", "ls-files", "*.md"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    machine_path = re.compile(r"(?<![\w.])/(?:work|home|tmp|root|Users|mnt)/\w")
    found = [(name, m.group(0)) for name in tracked
             for m in machine_path.finditer((ROOT / name).read_text(encoding="utf-8"))]
    assert found == []


def test_every_picture_a_document_shows_is_in_the_repository():
    import re
    import subprocess

    def tracked(pattern: str) -> list[str]:
        return subprocess.run(["git", "ls-files", pattern], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.split()

    files = set(tracked("*"))
    missing = []
    for name in tracked("*.md"):
        page = ROOT / name
        for link in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", page.read_text(encoding="utf-8")):
            if "://" not in link:
                target = (page.parent / link).resolve().relative_to(ROOT).as_posix()
                if target not in files:
                    missing.append((name, link))
    assert missing == []
