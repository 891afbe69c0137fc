#!/usr/bin/python3
"""Rewrites the checkpoint fuzz seeds (tests/fuzz/corpus/checkpoint) for a new checkpoint format.

app/checkpoint.cc stores PipelineCounters as one POD block, so a new counter is a new format
version. The seeds are that format with the first byte choosing the reader
(tests/fuzz/fuzz_checkpoint.cc: 0 pipeline, 1 tracking state, 2 BA state, 3 tracker) and without
the trailing checksum (the fuzz target appends it). Nested states (the pipeline's tracking and BA
strings) carry their own checksum, recomputed here.

  scripts/upgrade_checkpoint_seeds.py --to-version 2 --insert-counter-after 12
inserts one zero uint64 counter after counter index 12 (0-based, PipelineCounters field order).
"""
import argparse
import pathlib
import struct

FNV_OFFSET, FNV_PRIME = 14695981039346656037, 1099511628211


def fnv1a(data: bytes) -> int:
    h = FNV_OFFSET
    for b in data:
        h = ((h ^ b) * FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return h


class Reader:
    def __init__(self, data: bytes):
        self.data, self.pos = data, 0

    def take(self, n: int) -> bytes:
        out = self.data[self.pos:self.pos + n]
        if len(out) != n:
            raise ValueError("seed shorter than its format")
        self.pos += n
        return out

    def u64(self) -> int:
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> bytes:
        return self.take(self.u64())


def counters(block: bytes, after: int, count: int) -> bytes:
    cut = 8 * (after + 1)
    return block[:cut] + b"\0" * (8 * count) + block[cut:]


def header(r: Reader, version: int) -> bytes:
    magic = r.take(4)
    r.take(4)
    return magic + struct.pack("<I", version)


def ba_state(body: bytes, a) -> bytes:
    r = Reader(body)
    out = header(r, a.to_version)
    n = r.u64()
    out += struct.pack("<Q", n) + r.take(32 * n) + r.take(8)  # landmarks, since_global
    out += counters(r.take(8 * a.old_counters), a.insert_counter_after, a.count)
    return out + r.data[r.pos:]


def tracking_state(body: bytes, a) -> bytes:
    r = Reader(body)
    return header(r, a.to_version) + r.data[r.pos:]


def nested(blob: bytes, convert, a) -> bytes:
    """A Finish()ed state inside a string: body + checksum; converted and re-summed."""
    if len(blob) < 8:
        return blob
    body = convert(blob[:-8], a)
    return body + struct.pack("<Q", fnv1a(body))


def pipeline(body: bytes, a) -> bytes:
    r = Reader(body)
    out = header(r, a.to_version)
    fp = r.string()
    out += struct.pack("<Q", len(fp)) + fp + r.take(8)  # fingerprint, next_index
    out += counters(r.take(8 * a.old_counters), a.insert_counter_after, a.count)
    n = r.u64()
    out += struct.pack("<Q", n) + r.take(n * (3 * 8 + 2 * 96))
    out += r.take(8 + 96 + 8 + 8)  # reference, T_o_reference, frames / keyframes in grid
    for convert in (tracking_state, ba_state):
        s = nested(r.string(), convert, a)
        out += struct.pack("<Q", len(s)) + s
    return out + r.data[r.pos:]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--corpus", default="tests/fuzz/corpus/checkpoint")
    p.add_argument("--to-version", type=int, required=True)
    p.add_argument("--insert-counter-after", type=int, required=True)
    p.add_argument("--count", type=int, default=1, help="counters inserted")
    p.add_argument("--old-counters", type=int, required=True,
                   help="PipelineCounters fields in the old format")
    a = p.parse_args()
    for path in sorted(pathlib.Path(a.corpus).iterdir()):
        data = path.read_bytes()
        selector, body = data[:1], data[1:]
        convert = {0: pipeline, 1: tracking_state, 2: ba_state}.get(data[0] % 4)
        if convert is None:
            print(f"{path}: tracker state, unchanged")
            continue
        path.write_bytes(selector + convert(body, a))
        print(f"{path}: {len(data)} -> {path.stat().st_size} bytes")


if __name__ == "__main__":
    main()
