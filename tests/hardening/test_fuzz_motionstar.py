"""MotionStar stream fuzzing at test size (10^4 mutated inputs; the 10^6 run is bench_fuzz):
only ProtocolError, bounded buffer, a good packet after garbage is recovered."""

from __future__ import annotations

import random
import time

from bench.bench_fuzz import FuzzResult, fuzz_motionstar, seed_corpus
from protocol.motionstar import StreamReassembler
from protocol.motionstar.choices import MAX_BODY_BYTES
from protocol.motionstar.header import HEADER_SIZE


def test_ten_thousand_mutated_inputs_only_protocol_errors(rec):
    total = FuzzResult()
    for seed in (11, 12):
        r = fuzz_motionstar(5_000, seed=seed, recover_every=101)
        assert not r.crashes, r.crashes[:3]
        assert r.max_buffer <= r.buffer_bound
        assert r.recovered == r.recoveries_tried > 0
        assert r.protocol_errors > r.inputs  # the mutations really do reach the error paths
        assert r.packets > 0  # ... and some survive as whole packets
        assert r.max_input_s < 1.0
        total.inputs += r.inputs
        total.protocol_errors += r.protocol_errors
        total.recoveries_tried += r.recoveries_tried
        total.recovered += r.recovered
        total.max_buffer = max(total.max_buffer, r.max_buffer)
        total.max_input_s = max(total.max_input_s, r.max_input_s)
    rec("bad input", "MotionStar stream: mutated packets (test size)", total.inputs,
        f"{total.protocol_errors:,} ProtocolErrors, no other exception; buffer max "
        f"{total.max_buffer} B; recovered after garbage {total.recovered}/"
        f"{total.recoveries_tried}; slowest input {total.max_input_s * 1000:.1f} ms")


def test_endless_garbage_keeps_the_buffer_bounded_and_does_not_hang(rec):
    rng = random.Random(5)
    reasm = StreamReassembler()
    good = seed_corpus()[0]
    worst = 0
    start = time.perf_counter()
    fed = 0
    # 4 MB of noise seeded with plausible headers (valid protocol byte and message code), so
    # the resync keeps finding candidates that never complete.
    for _ in range(2_000):
        chunk = bytearray(rng.randbytes(2_000))
        for i in range(0, len(chunk) - HEADER_SIZE, 97):
            chunk[i:i + HEADER_SIZE] = good[:14] + (MAX_BODY_BYTES).to_bytes(2, "big")
        reasm.feed(chunk)
        fed += len(chunk)
        reasm.drain()
        worst = max(worst, reasm.pending)
    elapsed = time.perf_counter() - start
    assert worst <= (1 << 16) + MAX_BODY_BYTES + 2 * HEADER_SIZE + 2_000
    for _ in range(80):
        reasm.feed(good)
    tail = [p.encode() for p in reasm.drain()]
    assert tail[-3:] == [good] * 3
    assert elapsed < 30
    rec("bad input", "MotionStar stream: 4 MB of noise with plausible headers", 2_000,
        f"pending buffer at most {worst} B; {fed / elapsed / 1e6:.1f} MB/s through resync; "
        f"good packets recovered after it")
