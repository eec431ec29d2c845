#!/usr/bin/env python3
"""The example rows of docs/protocol.md, computed without the Rust code.

Builds each example message from its fields as docs/protocol.md describes them, encodes it
with this file's own postcard subset (LEB128 varints, little-endian f32, variant indices),
frames it with this file's own COBS and zlib's CRC-32 (CRC-32/ISO-HDLC), seals the
authenticated examples with the standard library's HMAC-SHA256, and prints one table row
`| name | `payload` | `frame` |` per example, in the doc's order.

tests/tests/wire_vectors.rs runs it and checks that its rows are exactly the doc's example
rows; the same file checks that the Rust code produces the doc's rows. Standard library only.
"""

import hashlib
import hmac
import struct
import zlib
from fractions import Fraction

VERSION = 4

# Variant indices, in the order of the doc's tables.
TO_ROBOT = ["Hello", "Reset", "LoadWorld", "GetHyper", "SetHyper", "StartEpisode",
            "Feedback", "GetWeights", "Shutdown", "GetFit", "GetWorld"]
FROM_ROBOT = ["Hello", "Done", "Hyper", "Proposal", "Ack", "EpisodeEnd", "Weights", "Error",
              "Fit", "World"]
FEEDBACK = ["Nothing", "Instruction", "Score"]
ERROR_CODES = ["BadCrc", "BadFrame", "Oversize", "Malformed", "UnknownMessage",
               "VersionMismatch", "NoHandshake", "StateOutOfRange", "BadAction",
               "NonFiniteScore", "BadSequence", "NoEpisode", "EpisodeRunning", "BadHyper",
               "BadWorld", "Diverged", "Unauthenticated", "Replayed", "BadTeacher",
               "NonFiniteWeights", "BufferLimit", "ValuesOverflow", "Busy"]
ACTIONS = ["Up", "Right", "Down", "Left", "Stay"]


# --- postcard ------------------------------------------------------------------------------

def varint(n):
    """Unsigned LEB128: 7 bits a byte, low bits first, high bit set on all but the last."""
    assert n >= 0
    out = bytearray()
    while True:
        low = n & 0x7F
        n >>= 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def u8(n):
    assert 0 <= n < 1 << 8
    return bytes([n])


def u16(n):
    assert 0 <= n < 1 << 16
    return varint(n)


def u32(n):
    assert 0 <= n < 1 << 32
    return varint(n)


def u64(n):
    assert 0 <= n < 1 << 64
    return varint(n)


def f32(x):
    """IEEE 754 binary32, little-endian, built from the sign, exponent and mantissa.

    `x` is a decimal string, rounded exactly to the nearest binary32 (ties to even), as a
    Rust `f32` literal is. Only what the examples use: zero and normal numbers.
    """
    sign = 0
    v = Fraction(x)
    if v < 0:
        sign, v = 1, -v
    if v == 0:
        bits = sign << 31
    else:
        e = 0
        while v >= 2:
            v /= 2
            e += 1
        while v < 1:
            v *= 2
            e -= 1
        assert -126 <= e <= 127, "only normal numbers"
        scaled = (v - 1) * (1 << 23)
        m = int(scaled)
        rest = scaled - m
        if rest > Fraction(1, 2) or (rest == Fraction(1, 2) and m & 1):
            m += 1
        if m == 1 << 23:
            m, e = 0, e + 1
        bits = sign << 31 | (e + 127) << 23 | m
    out = bits.to_bytes(4, "little")
    # struct (through a double) is a second encoder: for these values the two must agree.
    assert out == struct.pack("<f", float(x)), x
    return out


def boolean(b):
    return b"\x01" if b else b"\x00"


def byte_slice(bs):
    return varint(len(bs)) + bytes(bs)


def variant(names, name):
    return varint(names.index(name))


def wire_hyper(gamma, beta, horizon, alpha, steps, batch, buffer_limit, max_steps, teachers):
    return (f32(gamma) + f32(beta) + u16(horizon) + f32(alpha) + u16(steps) + u16(batch)
            + u32(buffer_limit) + u16(max_steps) + u8(teachers))


def feedback(kind, value=None):
    tag = variant(FEEDBACK, kind)
    if kind == "Nothing":
        return tag
    if kind == "Instruction":
        return tag + u8(ACTIONS.index(value))
    return tag + f32(value)


def to_robot(name, *fields):
    return variant(TO_ROBOT, name) + b"".join(fields)


def from_robot(name, *fields):
    return variant(FROM_ROBOT, name) + b"".join(fields)


# --- framing -------------------------------------------------------------------------------

def cobs(data, canonical=True):
    """COBS: each block is a code byte (distance to the next zero, at most 0xFF) and the
    non-zero bytes before it; a full block of 254 bytes carries no zero. In the canonical form
    (Cheshire and Baker's, and the examples on Wikipedia's COBS page) data that ends with a
    full block gets no further code byte; `canonical=False` writes the other form, a final
    0x01 (an empty last block), which decodes to the same bytes."""
    out = bytearray()
    block = bytearray()
    ended_full = False
    for b in data:
        ended_full = False
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(0xFF)
                out += block
                block = bytearray()
                ended_full = True
    if not (canonical and ended_full):
        out.append(len(block) + 1)
        out += block
    return bytes(out)


def frame(payload, canonical=True):
    crc = zlib.crc32(payload) & 0xFFFFFFFF
    return cobs(payload + crc.to_bytes(4, "little"), canonical) + b"\x00"


# --- authentication ------------------------------------------------------------------------

def seal(key, direction, session, counter, challenge, message):
    le32 = lambda n: n.to_bytes(4, "little")
    mac = hmac.new(key, b"tutelage-auth-v1" + direction + le32(session) + le32(counter)
                   + le32(challenge) + message, hashlib.sha256).digest()
    return message + le32(session) + le32(counter) + mac[:16]


# --- the examples --------------------------------------------------------------------------

# The paper's hyper-parameters with a buffer limit of 10,000 and 100 steps an episode.
HYPER = dict(gamma="0.9", beta="10", horizon=50, alpha="0.001", steps=100, batch=100,
             buffer_limit=10_000, max_steps=100, teachers=1)
WORLD = "0011000224"  # one row, white white blue blue white white white orange orange green


def plain_examples():
    return [
        ("Hello", to_robot("Hello", u16(VERSION))),
        ("Reset", to_robot("Reset", u64(42))),
        ("LoadWorld", to_robot("LoadWorld", u8(1), u8(len(WORLD)),
                               byte_slice([int(c) for c in WORLD]))),
        ("GetHyper", to_robot("GetHyper")),
        ("SetHyper", to_robot("SetHyper", wire_hyper(**HYPER))),
        ("StartEpisode", to_robot("StartEpisode", u16(40))),
        ("Feedback (instruction Right)",
         to_robot("Feedback", u32(1), feedback("Instruction", "Right"), u8(0))),
        ("Feedback (score -2)", to_robot("Feedback", u32(2), feedback("Score", "-2"), u8(0))),
        ("Feedback (nothing)", to_robot("Feedback", u32(3), feedback("Nothing"), u8(0))),
        ("Feedback (score 1 from teacher 1)",
         to_robot("Feedback", u32(4), feedback("Score", "1"), u8(1))),
        ("GetWeights", to_robot("GetWeights")),
        ("Shutdown", to_robot("Shutdown")),
        ("GetFit (teacher 1)", to_robot("GetFit", u8(1))),
        ("GetWorld", to_robot("GetWorld")),
        ("Hello (robot)", from_robot("Hello", u16(VERSION), u16(64), u32(2048), u32(0),
                                     u32(0), f32("0"))),
        ("Done", from_robot("Done")),
        ("Hyper", from_robot("Hyper", wire_hyper(**HYPER))),
        ("Proposal", from_robot("Proposal", u32(1), u16(40), u8(ACTIONS.index("Up")))),
        ("Ack", from_robot("Ack", u32(1),
                           b"".join(f32(w) for w in ["0.5", "-0.25", "0", "-1", "2"]))),
        ("EpisodeEnd", from_robot("EpisodeEnd", u32(1), u16(12), boolean(True), f32("0.5"),
                                  f32("0.25"), f32("1.5"))),
        ("Weights", from_robot("Weights",
                               b"".join(f32(w) for w in ["0", "0", "0", "0", "1"]))),
        ("Error", from_robot("Error", variant(ERROR_CODES, "BadSequence"), u32(2))),
        # The LoadWorld example's world: 1 x 10 cells, the CRC-32 of its colour digits.
        ("World", from_robot("World", u16(1), u16(len(WORLD)),
                             u32(zlib.crc32(bytes(int(c) for c in WORLD))))),
    ]


# A world of 1 x 251 cells: white, then 1 + (i mod 4) for i = 1..250 (blue, orange, yellow,
# goal, ...). Its payload (256 bytes) and CRC (no zero byte) end in 254 non-zero bytes after a
# zero (the first cell), so its frame ends in a full COBS block.
WIDE = [0] + [1 + (i % 4) for i in range(1, 251)]


def rule_examples():
    """Rows that pin down rules of docs/protocol.md: the `seq` of errors other than
    BadSequence, a world's size as a cell count (17 x 1 is taken), and the two COBS forms of
    a final full block."""
    wide = to_robot("LoadWorld", u8(1), u8(len(WIDE)), byte_slice(WIDE))
    body = wide + zlib.crc32(wide).to_bytes(4, "little")
    assert body[-255] == 0 and all(body[-254:]), "the example must end in a full block"
    return [
        ("Error (EpisodeRunning: seq 0)",
         from_robot("Error", variant(ERROR_CODES, "EpisodeRunning"), u32(0)), True),
        ("Fit (teacher 1 of 2)",
         from_robot("Fit", u8(1), u8(2), b"".join(f32(w) for w in ["0", "0", "-1", "-1", "1"])),
         True),
        ("Error (BadTeacher)", from_robot("Error", variant(ERROR_CODES, "BadTeacher"), u32(0)),
         True),
        ("Error (ValuesOverflow)",
         from_robot("Error", variant(ERROR_CODES, "ValuesOverflow"), u32(0)), True),
        ("Error (Busy)", from_robot("Error", variant(ERROR_CODES, "Busy"), u32(0)), True),
        ("LoadWorld 17 x 1", to_robot("LoadWorld", u8(17), u8(1),
                                      byte_slice([0] * 16 + [4])), True),
        ("LoadWorld 1 x 251 (ends in a full COBS block)", wide, True),
        ("LoadWorld 1 x 251 (the other COBS form, also accepted)", wide, False),
    ]


def authenticated_examples():
    """Key 00 01 .. 1f, nonce 0x12345678: the pendant's handshake (session 0, counter and
    challenge the nonce), the robot's answer opening session 1, then one message each way;
    in session 1 each direction counts from 1 and the challenge is the nonce. Last, a busy
    robot's refusal, sealed outside any session (session 0, challenge 0, its first counter)."""
    key = bytes(range(32))
    nonce = 0x12345678
    pendant, robot = b"P", b"R"
    return [
        ("Hello (pendant, handshake)",
         seal(key, pendant, 0, nonce, nonce, to_robot("Hello", u16(VERSION)))),
        ("Hello (robot, session 1)",
         seal(key, robot, 1, 1, nonce,
              from_robot("Hello", u16(VERSION), u16(64), u32(2048), u32(0), u32(0), f32("0")))),
        ("Reset", seal(key, pendant, 1, 1, nonce, to_robot("Reset", u64(42)))),
        ("Done", seal(key, robot, 1, 2, nonce, from_robot("Done"))),
        ("Error (Busy, outside any session)",
         seal(key, robot, 0, 1, 0, from_robot("Error", variant(ERROR_CODES, "Busy"), u32(0)))),
    ]


def hex_bytes(bs):
    return " ".join(f"{b:02x}" for b in bs)


def main():
    rows = [(name, payload, True) for name, payload in plain_examples()]
    rows += rule_examples()
    rows += [(name, payload, True) for name, payload in authenticated_examples()]
    for name, payload, canonical in rows:
        framed = frame(payload, canonical)
        print(f"| {name} | `{hex_bytes(payload)}` | `{hex_bytes(framed)}` |")


if __name__ == "__main__":
    main()
