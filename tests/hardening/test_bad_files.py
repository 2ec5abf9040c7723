"""Bad mesh files: wrong counts, bad indices, huge declared sizes, random damage; every one is a
MeshFileError naming the file and line, and none allocates more than a small bound."""

from __future__ import annotations

import random
import re
import tracemalloc

import pytest

from server.fourd.readers import MeshFileError, parse_obj, parse_off

GOOD_OFF = """4OFF
# a 4-simplex
5 5 0
0 0 0 0
1 0 0 0
0 1 0 0
0 0 1 0
0 0 0 1
3 0 1 2
3 0 1 3
3 0 2 3
3 1 2 3
3 0 1 4
"""
GOOD_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 2 3 4\n"
MEMORY_BOUND = 2_000_000  # bytes traced while refusing a file of a few hundred bytes

# (name, text, the line the message must name or None for "names the file", fragment)
OFF_CASES = [
    ("fewer vertices than counted", "4OFF\n3 0 0\n0 0 0 0\n0 0 0 1\n", 2, "ends after 2 of 3"),
    ("fewer faces than counted", "4OFF\n1 2 0\n0 0 0 0\n1 0\n", None, "ends after 1 of 2 faces"),
    ("counts line too short", "4OFF\n3 1\n", 2, "counts line must have 3"),
    ("negative count", "4OFF\n-1 0 0\n", 2, "must not be negative"),
    ("count not a number", "4OFF\nthree 0 0\n", 2, "int numbers"),
    ("face index out of range", "4OFF\n2 1 0\n0 0 0 0\n1 1 1 1\n2 0 7\n", 5, "vertex 7"),
    ("negative face index", "4OFF\n2 1 0\n0 0 0 0\n1 1 1 1\n2 0 -1\n", 5, "vertex -1"),
    ("face with fewer indices than its size", "4OFF\n2 1 0\n0 0 0 0\n1 1 1 1\n3 0 1\n", 5,
     "expected 3 numbers"),
    ("cell face index out of range",
     "4OFF\n4 1 0 1\n0 0 0 0\n1 0 0 0\n0 1 0 0\n0 0 1 0\n3 0 1 2\n4 0 0 0 9\n", 8, "face 9"),
    ("vertex with 3 coordinates", "4OFF\n1 0 0\n0 0 0\n", 3, "expected 4 numbers"),
    ("NaN coordinate", "4OFF\n1 0 0\nnan 0 0 0\n", 3, "non-finite"),
    ("huge vertex count", "4OFF\n1000000000000 1 0\n0 0 0 0\n", 2, "1000000000000 vertices"),
    ("huge vertex count (nOFF)", "nOFF\n4\n999999999 0 0\n0 0 0 0\n", 3, "999999999 vertices"),
    ("huge face size", "4OFF\n3 1 0\n0 0 0 0\n1 0 0 0\n0 1 0 0\n999999999 0 1 2\n", 6,
     "999999999 numbers"),
    ("huge cell count", "4OFF\n4 1 0 1000000000\n0 0 0 0\n1 0 0 0\n0 1 0 0\n0 0 1 0\n"
     "3 0 1 2\n", None, "of 1000000000 cells"),
    ("huge dimension", "nOFF\n100000000\n1 0 0\n", 2, "100000000D"),
    ("3D OFF", "OFF\n1 0 0\n0 0 0\n", 1, "only 4D"),
    ("not an OFF header", "PLY\n", 1, "expected an OFF header"),
]
OBJ_CASES = [
    ("face index beyond the vertices", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", 4, "index 9"),
    ("face index 0", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4, "index 0"),
    ("relative index too far back", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -9\n", 4, "index -9"),
    ("face with two vertices", "v 0 0 0\nv 1 0 0\nf 1 2\n", 3, "at least 3"),
    ("bad index token", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 x 3\n", 4, "'x'"),
    ("vertex with two numbers", "v 0 0\n", 1, "expected 3 numbers"),
    ("infinite vertex", "v inf 0 0\n", 1, "non-finite"),
    ("huge index", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", 4, "outside"),
    ("no faces", "v 0 0 0\n", None, "no vertices or no faces"),
]


def _refused(parse, text: str, line: int | None, fragment: str) -> tuple[str, int]:
    tracemalloc.start()
    try:
        with pytest.raises(MeshFileError) as err:
            parse(text, "bad.file")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    msg = str(err.value)
    prefix = "bad.file" if line is None else f"bad.file:{line}:"
    assert msg.startswith(prefix), msg
    assert fragment in msg, msg
    assert peak < MEMORY_BOUND, (msg, peak)
    return msg, peak


def test_good_files_still_read():
    assert len(parse_off(GOOD_OFF, "ok.off").meshes["faces"].cells) == 5
    assert parse_obj(GOOD_OBJ, "ok.obj").triangles.shape == (3, 3)


def test_bad_off_files_name_the_line_without_a_memory_blow_up(rec):
    peaks = []
    for _, text, line, fragment in OFF_CASES:
        _, peak = _refused(parse_off, text, line, fragment)
        peaks.append(peak)
    rec("bad input", "4OFF / nOFF files: wrong counts, bad indices, huge declared sizes",
        len(OFF_CASES), f"MeshFileError naming file:line each time; traced memory peak "
        f"{max(peaks) / 1e3:.0f} kB at most (tracemalloc)", peak_bytes=max(peaks))


def test_bad_obj_files_name_the_line_without_a_memory_blow_up(rec):
    peaks = [_refused(parse_obj, text, line, fragment)[1] for _, text, line, fragment in OBJ_CASES]
    rec("bad input", "OBJ files: bad indices, short statements, non-finite numbers",
        len(OBJ_CASES), f"MeshFileError naming file:line each time; traced memory peak "
        f"{max(peaks) / 1e3:.0f} kB at most", peak_bytes=max(peaks))


def _damage(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(len(lines))
        toks = lines[i].split() or ["0"]
        move = rng.randrange(5)
        if move == 0:
            toks[rng.randrange(len(toks))] = rng.choice(
                ["-1", "99", "1e400", "nan", "x", "4294967296", "1000000000000", "", "3.5"])
        elif move == 1:
            del lines[i]
            continue
        elif move == 2:
            toks = toks[:rng.randrange(len(toks))]
        elif move == 3:
            toks.append(str(rng.randint(-5, 10**9)))
        else:
            lines.insert(i, lines[i])
        lines[i] = " ".join(toks)
    return "\n".join(lines) + "\n"


def test_randomly_damaged_files_only_ever_give_mesh_file_errors(rec):
    rng = random.Random(9)
    n, refused, peak_max = 600, 0, 0
    line_ref = re.compile(r"^bad\.file(:\d+)?: ")
    for k in range(n):
        parse, good = (parse_off, GOOD_OFF) if k % 2 else (parse_obj, GOOD_OBJ)
        text = _damage(good, rng)
        tracemalloc.start()
        try:
            parse(text, "bad.file")
        except MeshFileError as exc:
            refused += 1
            assert line_ref.match(str(exc)), str(exc)
        finally:
            peak_max = max(peak_max, tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
    assert refused > n // 3
    assert peak_max < MEMORY_BOUND
    rec("bad input", "mesh files with random damage (OFF and OBJ)", n,
        f"{refused} refused with MeshFileError naming the file (and line), the rest read; no "
        f"other exception; memory peak {peak_max / 1e3:.0f} kB")
