"""Where benchmarks put their numbers: a printed table, a JSON file and a Markdown table per run."""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def results_dir() -> Path:
    """The results folder, created on first use."""
    RESULTS_DIR.mkdir(parents=True, exist_ok=True)
    return RESULTS_DIR


def gl_renderer() -> str:
    """The OpenGL renderer a headless context gets on this machine (llvmpipe, a GPU's name), or
    why there is none: what a bench's drawing figures were drawn with."""
    try:
        from client.headless import create_headless_context

        ctx = create_headless_context()
    except Exception as exc:  # noqa: BLE001 - a machine without EGL still gets its other figures
        return f"no OpenGL ({type(exc).__name__})"
    try:
        return str(ctx.info.get("GL_RENDERER", "unknown"))
    finally:
        ctx.release()


def _cell(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if value != 0 and (abs(value) >= 1e6 or abs(value) < 1e-3):
            return f"{value:.3e}"
        return f"{value:.4g}"
    return str(value)


def format_table(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """Render rows as a Markdown table with aligned columns."""
    cells = [[_cell(v) for v in row] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) if cells else len(c)
              for i, c in enumerate(columns)]
    def line(values: Sequence[str]) -> str:
        return "| " + " | ".join(v.ljust(w) for v, w in zip(values, widths, strict=True)) + " |"
    out = [line(columns), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out += [line(r) for r in cells]
    return "\n".join(out)


def write_results(
    name: str,
    columns: Sequence[str],
    rows: Sequence[Sequence[Any]],
    *,
    title: str = "",
    notes: Sequence[str] = (),
    extra: dict[str, Any] | None = None,
) -> Path:
    """Print a table and write it as bench/results/NAME.json and NAME.md; return the JSON path."""
    table = format_table(columns, rows)
    header = title or name
    print(f"\n## {header}\n\n{table}")
    for note in notes:
        print(f"- {note}")
    out = results_dir()
    meta = {
        "name": name,
        "title": header,
        "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "cores": os.cpu_count(),
        "load": os.getloadavg()[0],  # the 1-minute load average: what the figures ran beside
        "columns": list(columns),
        "rows": [list(r) for r in rows],
        "notes": list(notes),
        **(extra or {}),
    }
    path = out / f"{name}.json"
    path.write_text(json.dumps(meta, indent=1, default=float))
    md = f"# {header}\n\n{table}\n" + "".join(f"\n- {n}" for n in notes) + "\n"
    (out / f"{name}.md").write_text(md)
    return path
