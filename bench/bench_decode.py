"""MotionStar decoding: packets/s for 3 sensors in POS/QUAT on one core (target >= 200 000/s)."""

from __future__ import annotations

import numpy as np

from bench.timing import best_of

TARGET_PER_S = 200_000


def _packets(n: int) -> tuple[bytes, list]:
    from protocol.motionstar import Format, Msg, TrackerToRoom, encode_packet, encode_records
    from protocol.motionstar.poses import pose_record
    from simulators.motion import make_script

    script = make_script("walk")
    transform = TrackerToRoom()
    bodies = []
    for k in range(64):  # 64 distinct bodies, cycled: real words, not one constant packet
        p = script.poses(k / 80)
        bodies.append(encode_records([
            pose_record(2 + s, Format.POS_QUAT, p.positions_m[s], p.quaternions_wxyz[s],
                        transform) for s in range(3)]))
    data = b"".join(encode_packet(Msg.DATA_PACKET_MULTI, k, bodies[k % 64], time=1_700_000_000,
                                  milliseconds=k % 1000) for k in range(n))
    return data, bodies


def run(quick: bool) -> None:
    """Time reassembly, record decoding, both, and the full path to room-frame Samples."""
    from bench.results import write_results
    from protocol.motionstar import BirdStatus, StreamReassembler, decode_records
    from server.tracking.client import TrackerClient

    n = 20_000 if quick else 200_000
    repeats = 2 if quick else 3
    data, _ = _packets(n)
    chunks = [data[i:i + 1460] for i in range(0, len(data), 1460)]  # TCP-segment sized reads
    packets = []

    def reassemble() -> None:
        packets.clear()
        r = StreamReassembler()
        for c in chunks:
            r.feed(c)
            packets.extend(r.drain())
        assert len(packets) == n

    def decode() -> None:
        for p in packets:
            decode_records(p.body)

    def both() -> None:
        r = StreamReassembler()
        got = 0
        for c in chunks:
            r.feed(c)
            while (p := r.next_packet()) is not None:
                decode_records(p.body)
                got += 1
        assert got == n

    client = TrackerClient("127.0.0.1", 1)
    client.birds = {a: BirdStatus(fbb_address=a) for a in (2, 3, 4)}
    client._full_scale = {a: 144.0 for a in (2, 3, 4)}
    n_sample = min(n, 20_000)

    def to_samples() -> None:
        for p in packets[:n_sample]:
            client.sample_from_packet(p, 0.0)

    t_re = best_of(reassemble, repeats)
    t_de = best_of(decode, repeats)
    t_both = best_of(both, repeats)
    t_s = best_of(to_samples, 1)
    rows = []
    for stage, t, count in [("reassemble (header + body framing)", t_re, n),
                            ("decode records (3 x POS/QUAT)", t_de, n),
                            ("reassemble + decode", t_both, n),
                            ("full path to Sample (room frame, numpy)", t_s, n_sample)]:
        rate = count / t
        rows.append([stage, count, round(rate), round(1e6 / rate, 3)])
    verdict = "PASS" if n / t_both >= TARGET_PER_S else "FAIL"
    write_results(
        "decode", ["stage", "packets", "packets/s", "us/packet"], rows,
        title="MotionStar decoding, 3 sensors POS/QUAT, one core",
        notes=[f"target: reassemble + decode >= {TARGET_PER_S} packets/s: {verdict} "
               f"({n / t_both:.0f}/s)",
               "best of several runs; 1460-byte chunks as TCP delivers them",
               "the Sample path adds the room-frame conversion (vectorised over sensors) and "
               "SensorPose objects; at 80 Hz it costs "
               f"{80 * t_s / n_sample * 100:.2f} % of a core"],
        extra={"packets_per_s": n / t_both, "target": TARGET_PER_S,
               "sample_per_s": n_sample / t_s, "numpy": np.__version__})
