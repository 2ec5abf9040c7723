"""bench/gpu.sh, the GPU machine's one call: its steps in order, on a copy of the tree, with a
stand-in `python3` (no GPU, no benches run): a script broken here would waste a lent
machine's minutes."""

import os
import shutil
import subprocess
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Records each call and, for the benches, writes the result file a real run would.
FAKE_PYTHON = """#!/bin/bash
printf '%s' "$*" | tr '\\n' ';' >> "$CALLS"; printf '\\n' >> "$CALLS"
case "$*" in
    "-m pip install"*) exit 0 ;;
    *gl_renderer*) echo "a test renderer" ;;
    *platform*) echo "3.12.3" ;;
    "-m hypercave bench"*) mkdir -p bench/results; echo '{}' > bench/results/tracker_latency.json ;;
    *bench_demo_latency*) echo '{}' > bench/results/demo_latency.json ;;
    *bench_server_latency*) echo '{}' > bench/results/server_latency.json; exit "${SERVER_RC:-0}" ;;
esac
"""


def _tree(tmp_path: Path) -> tuple[Path, dict]:
    tree = tmp_path / "tree"
    (tree / "bench").mkdir(parents=True)
    shutil.copy(ROOT / "bench" / "gpu.sh", tree / "bench" / "gpu.sh")
    (tree / ".whl").mkdir()
    (tree / ".whl" / "websockets-0-cp312-cp312-manylinux_2_28_x86_64.whl").write_bytes(b"")
    fake = tmp_path / "bin"
    fake.mkdir()
    (fake / "python3").write_text(FAKE_PYTHON)
    (fake / "python3").chmod(0o755)
    env = {**os.environ, "PATH": f"{fake}:{os.environ['PATH']}", "OUT": str(tmp_path / "out"),
           "CALLS": str(tmp_path / "calls")}
    return tree, env


def test_the_gpu_run_installs_describes_measures_and_packs_in_that_order(tmp_path):
    tree, env = _tree(tmp_path)
    done = subprocess.run(["bash", "bench/gpu.sh", "run"], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    calls = (tmp_path / "calls").read_text().splitlines()
    assert calls[0].startswith("-m pip install") and "--no-index" in calls[0]
    assert "--target /tmp/hypercave-site" in calls[0] and ".whl/websockets-0" in calls[0]
    benches = [c for c in calls if "bench" in c and "gl_renderer" not in c]
    assert benches[0] == "-m hypercave bench tracker_latency client"
    assert "refresh_hz=TRACKER_RATE_HZ" in benches[1]  # the demo at the tracker's rate
    assert "repeats=1" in benches[2]  # the server once per configuration
    out = tmp_path / "out"
    machine = (out / "machine.md").read_text()
    assert "- OpenGL: a test renderer" in machine and "- Python 3.12.3" in machine
    with tarfile.open(out / "results.tar.gz") as tar:
        names = {Path(n).name for n in tar.getnames()}
    assert {"tracker_latency.json", "demo_latency.json", "server_latency.json"} <= names
    assert (out / "bench.log").exists()


def test_a_failing_bench_fails_the_run_and_still_packs_the_others(tmp_path):
    tree, env = _tree(tmp_path)
    done = subprocess.run(["bash", "bench/gpu.sh", "run"], cwd=tree,
                          env={**env, "SERVER_RC": "1"}, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 1
    with tarfile.open(tmp_path / "out" / "results.tar.gz") as tar:
        assert any(n.endswith("demo_latency.json") for n in tar.getnames())


def test_the_gpu_script_names_its_verbs():
    done = subprocess.run(["bash", str(ROOT / "bench" / "gpu.sh")], capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 2 and "usage: bench/gpu.sh kit|run" in done.stderr
