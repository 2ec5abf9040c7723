"""MotionStar fuzzing: 10^6 mutated packets into reassembler and decoders, ProtocolError only."""

from __future__ import annotations

import random
import struct
import sys
import time
import traceback
from dataclasses import dataclass, field

INPUTS_FULL = 1_000_000
INPUTS_QUICK = 50_000
#: Reassembler memory: what it may hold however hostile the stream (body bound, one header,
#: the largest chunk fed, and the compaction threshold of `feed`).
CHUNK_MAX = 600
INTERESTING = (0, 1, 2, 0x7F, 0x80, 0xFF)
INTERESTING16 = (0, 1, 16, 0x7FFF, 0x8000, 0xFFFF, 4095, 4096, 4097)


@dataclass
class FuzzResult:
    """What a fuzz run found."""

    inputs: int = 0
    decoder_calls: int = 0
    protocol_errors: int = 0
    packets: int = 0
    crashes: list[str] = field(default_factory=list)  # "ExcType: msg | input hex"
    max_input_s: float = 0.0
    max_buffer: int = 0
    buffer_bound: int = 0
    recoveries_tried: int = 0
    recovered: int = 0
    max_good_lost: int = 0
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        """No exception but ProtocolError, buffer within its bound, every recovery made."""
        return (not self.crashes and self.max_buffer <= self.buffer_bound
                and self.recovered == self.recoveries_tried)


def seed_corpus(seed: int = 0) -> list[bytes]:
    """Valid packets of every kind a chassis or a client sends: the mutator's starting points."""
    import numpy as np

    from protocol.motionstar import Format, Msg, TrackerToRoom, encode_packet, encode_records
    from protocol.motionstar.poses import POSE_FORMATS, pose_record
    from protocol.motionstar.status import BirdStatus, encode_rate
    from simulators.chassis import SimulatedChassis
    from simulators.motion import make_script

    rng = np.random.default_rng(seed)
    script = make_script("walk", sensors=3, seed=seed)
    transform = TrackerToRoom()
    corpus = []
    for k, fmt in enumerate(sorted(POSE_FORMATS)):
        p = script.poses(k / 7.0)
        records = [pose_record(2 + s, Format(fmt), p.positions_m[s], p.quaternions_wxyz[s],
                               transform, buttons=int(rng.integers(0, 16)) if s else None)
                   for s in range(3)]
        body = encode_records(records)
        corpus.append(encode_packet(Msg.DATA_PACKET_MULTI, k, body, time=1_700_000_000 + k,
                                    milliseconds=k * 37 % 1000))
        corpus.append(encode_packet(Msg.DATA_PACKET_SINGLE, k, encode_records(records[:1])))
    chassis = SimulatedChassis("still", sensors=3)
    corpus.append(encode_packet(Msg.RSP_GET_STATUS, 3, chassis.system_status().encode()))
    corpus.append(encode_packet(Msg.RSP_GET_STATUS, 4, BirdStatus(fbb_address=2).encode(),
                                xtype=2))
    corpus.append(encode_packet(Msg.SEND_SETUP, 5, chassis.system_status().encode(head_only=True)
                                + encode_rate(80.0)[:0]))
    for code in (Msg.WAKE_UP, Msg.RSP_WAKE_UP, Msg.RUN_CONTINUOUS, Msg.RSP_RUN_CONTINUOUS,
                 Msg.SHUT_DOWN, Msg.RSP_SHUT_DOWN, Msg.STOP_DATA, Msg.GET_STATUS):
        corpus.append(encode_packet(code, 7))
    return corpus


class Mutator:
    """Seeded structure-aware mutations of valid packets (libFuzzer's usual moves, plus header
    fields and record format bytes set to boundary values)."""

    def __init__(self, corpus: list[bytes], seed: int) -> None:
        self.corpus = corpus
        self.rng = random.Random(seed)

    def mutate(self, data: bytes) -> bytes:
        """One to four mutations of `data`."""
        rng = self.rng
        buf = bytearray(data)
        for _ in range(rng.randint(1, 4)):
            move = rng.randrange(11)
            n = len(buf)
            if move == 0 and n:
                i = rng.randrange(n)
                buf[i] ^= 1 << rng.randrange(8)
            elif move == 1 and n:
                buf[rng.randrange(n)] = rng.choice(INTERESTING) if rng.random() < 0.5 \
                    else rng.randrange(256)
            elif move == 2:
                i = rng.randrange(n + 1)
                buf[i:i] = rng.randbytes(rng.randint(1, 40))
            elif move == 3 and n:
                i = rng.randrange(n)
                del buf[i:i + rng.randint(1, 40)]
            elif move == 4 and n:
                i = rng.randrange(n)
                j = rng.randrange(n + 1)
                buf[j:j] = buf[i:i + rng.randint(1, 40)]
            elif move == 5 and n:
                del buf[rng.randrange(n):]  # truncated
            elif move == 6:
                buf += rng.choice(self.corpus)  # spliced
            elif move == 7 and n >= 16:  # number_bytes
                struct.pack_into(">H", buf, 14, rng.choice(INTERESTING16) if rng.random() < 0.6
                                 else rng.randrange(65536))
            elif move == 8 and n >= 16:  # message code, known or not
                from protocol.motionstar.codes import KNOWN_CODES

                buf[8] = rng.choice(sorted(KNOWN_CODES)) if rng.random() < 0.7 \
                    else rng.randrange(256)
            elif move == 9 and n > 17:  # a record's format byte (records start at 16)
                i = 16 + rng.randrange(0, n - 16)
                buf[i] = rng.randrange(16) if rng.random() < 0.8 else rng.randrange(256)
            elif move == 10 and n >= 4:  # a 16-bit word anywhere to a boundary value
                i = rng.randrange(n - 1)
                struct.pack_into(">H", buf, i, rng.choice(INTERESTING16))
        return bytes(buf)

    def next_input(self) -> bytes:
        """A mutated packet, sometimes two glued, sometimes pure noise."""
        r = self.rng.random()
        if r < 0.05:
            return self.rng.randbytes(self.rng.randint(0, 300))
        data = self.mutate(self.rng.choice(self.corpus))
        if r > 0.85:
            data += self.mutate(self.rng.choice(self.corpus))
        return data


def _decode_all(data: bytes, result: FuzzResult) -> None:
    """Every decoder on one input; only ProtocolError may come out."""
    from protocol.motionstar import (
        ProtocolError,
        decode_bird_status,
        decode_header,
        decode_records,
        decode_system_status,
        record_values,
    )
    from protocol.motionstar.header import HEADER_SIZE
    from protocol.motionstar.stream import validate_body

    body = data[HEADER_SIZE:]
    try:
        header = decode_header(data)
        validate_body(header, body[:header.number_bytes])
    except ProtocolError:
        result.protocol_errors += 1
    for strict in (False, True):
        try:
            for rec in decode_records(body, strict=strict):
                try:
                    record_values(rec)
                except ProtocolError:
                    result.protocol_errors += 1
        except ProtocolError:
            result.protocol_errors += 1
    for decode in (decode_system_status, decode_bird_status):
        try:
            decode(body)
        except ProtocolError:
            result.protocol_errors += 1
    result.decoder_calls += 6


def fuzz_motionstar(inputs: int, seed: int = 0, recover_every: int = 997) -> FuzzResult:
    """Feed `inputs` mutated packets to every decoder and, in random chunks, to one long-lived
    reassembler; every `recover_every` inputs, garbage then good packets must come out whole."""
    from protocol.motionstar import ProtocolError, StreamReassembler, decode_records
    from protocol.motionstar.choices import MAX_BODY_BYTES
    from protocol.motionstar.codes import DATA_CODES
    from protocol.motionstar.header import HEADER_SIZE

    corpus = seed_corpus(seed)
    good = corpus[0]
    mut = Mutator(corpus, seed)
    reasm = StreamReassembler()
    result = FuzzResult()
    result.buffer_bound = reasm._max_buffer + MAX_BODY_BYTES + HEADER_SIZE + CHUNK_MAX + 8192
    # Enough good packets after garbage to outlast a bogus header's declared body.
    n_good = (MAX_BODY_BYTES + HEADER_SIZE) // len(good) + 4
    start = time.perf_counter()
    rng = mut.rng
    for k in range(inputs):
        data = mut.next_input()
        t0 = time.perf_counter()
        try:
            _decode_all(data, result)
            pos = 0
            while pos < len(data):
                step = rng.randint(1, 64) if rng.random() < 0.5 else len(data)
                reasm.feed(data[pos:pos + step])
                pos += step
                for packet in reasm.drain():
                    result.packets += 1
                    if packet.type in DATA_CODES:
                        try:
                            decode_records(packet.body)
                        except ProtocolError:
                            result.protocol_errors += 1
                result.max_buffer = max(result.max_buffer, len(reasm._buf))
        except Exception as exc:  # noqa: BLE001 - a crash is what we are looking for
            if len(result.crashes) < 20:
                where = traceback.extract_tb(exc.__traceback__)[-1]
                result.crashes.append(f"{type(exc).__name__}: {exc} at {where.filename}:"
                                      f"{where.lineno} | {data.hex()}")
            reasm = StreamReassembler()
        result.max_input_s = max(result.max_input_s, time.perf_counter() - t0)
        if recover_every and k % recover_every == recover_every - 1:
            result.recoveries_tried += 1
            reasm.feed(rng.randbytes(rng.randint(1, 200)))
            reasm.drain()
            out = []
            for _ in range(n_good):
                reasm.feed(good)
                out += reasm.drain()
            bodies = [p.encode() for p in out]
            # The last packets must come out exactly; how many good ones the garbage ate.
            if bodies[-3:] == [good] * 3:
                result.recovered += 1
            result.max_good_lost = max(result.max_good_lost,
                                       n_good - sum(1 for b in bodies if b == good))
        result.inputs += 1
    result.seconds = time.perf_counter() - start
    return result


def atheris_main(runs: int) -> None:
    """Coverage-guided run with atheris (libFuzzer): `python -m bench.bench_fuzz --atheris N`."""
    import atheris

    with atheris.instrument_imports():
        from protocol.motionstar import ProtocolError, StreamReassembler

    def one_input(data: bytes) -> None:
        result = FuzzResult()
        _decode_all(data, result)
        reasm = StreamReassembler()
        half = len(data) // 2
        for chunk in (data[:half], data[half:]):
            reasm.feed(chunk)
            try:
                reasm.drain()
            except ProtocolError:
                pass

    corpus_dir = "bench/results/fuzz_corpus"
    import os

    os.makedirs(corpus_dir, exist_ok=True)
    for i, packet in enumerate(seed_corpus()):
        with open(f"{corpus_dir}/seed{i}", "wb") as f:
            f.write(packet)
    atheris.Setup([sys.argv[0], f"-runs={runs}", "-max_len=600", corpus_dir], one_input)
    atheris.Fuzz()


def _atheris_run(runs: int, timeout_s: float) -> tuple[str, bool] | None:
    """Run the atheris harness in a subprocess (libFuzzer exits the process); None without it."""
    import importlib.util
    import re
    import subprocess

    if importlib.util.find_spec("atheris") is None:
        return None
    try:
        proc = subprocess.run([sys.executable, "-m", "bench.bench_fuzz", "--atheris", str(runs)],
                              capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return f"did not finish {runs} runs in {timeout_s:.0f} s", False
    log = proc.stderr
    done = re.findall(r"Done (\d+) runs in (\d+) second", log)
    cov = re.findall(r"cov: (\d+) ft: (\d+)", log)
    text = (f"{done[-1][0] if done else '?'} runs in {done[-1][1] if done else '?'} s, "
            f"cov {cov[-1][0] if cov else '?'} edges / {cov[-1][1] if cov else '?'} features, "
            f"exit {proc.returncode}")
    if proc.returncode:
        text += " | " + " ".join(log.strip().splitlines()[-6:])
    return text, proc.returncode == 0


def run(quick: bool) -> None:
    """The seeded mutation fuzzer (10^6 inputs; --quick 5*10^4) and, when atheris is installed,
    a coverage-guided run; results in the table and in docs/reliability.md's records."""
    from bench.bench_reliability import record
    from bench.results import write_results

    n = INPUTS_QUICK if quick else INPUTS_FULL
    r = fuzz_motionstar(n, seed=1)
    rows = [["mutation fuzzer (seeded)", r.inputs, r.decoder_calls, r.protocol_errors, r.packets,
             len(r.crashes), round(r.max_input_s * 1000, 2), r.max_buffer, r.buffer_bound,
             f"{r.recovered}/{r.recoveries_tried}", r.max_good_lost, round(r.seconds, 1)]]
    record("bad input", "MotionStar stream: mutated packets into reassembler + decoders",
           r.inputs, f"{r.protocol_errors:,} ProtocolErrors, {len(r.crashes)} other exceptions, "
           f"slowest input {r.max_input_s * 1000:.1f} ms, reassembler buffer max {r.max_buffer} "
           f"B (bound {r.buffer_bound}), good packet after garbage recovered "
           f"{r.recovered}/{r.recoveries_tried} (at most {r.max_good_lost} good packets lost "
           f"to a bogus header)", ok=r.ok, source="bench/bench_fuzz.py")
    notes = [f"crash: {c[:300]}" for c in r.crashes[:5]]
    runs = 20_000 if quick else 300_000
    ath = _atheris_run(runs, 120 if quick else 900)
    if ath is not None:
        text, ok = ath
        record("bad input", "MotionStar decoders: coverage-guided (atheris/libFuzzer)", runs,
               text, ok=ok, source="bench/bench_fuzz.py --atheris")
        notes.append(f"atheris: {text}")
    else:
        notes.append("atheris not installed: coverage-guided run skipped")
    write_results("fuzz_motionstar", ["engine", "inputs", "decoder calls", "ProtocolErrors",
                                      "packets out", "other exceptions", "slowest input ms",
                                      "max buffer B", "buffer bound B", "recovered",
                                      "max good lost", "s"], rows,
                  title="MotionStar fuzzing (target: 10^6 inputs, only ProtocolError)",
                  notes=notes)


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--atheris":
        atheris_main(int(sys.argv[2]))
