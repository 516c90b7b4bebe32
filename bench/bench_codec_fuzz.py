"""Fuzz bench for tacplan's wire decoders: no exception may escape any of them.

Pushes N (default 100 000) random and mutated frames through each decoder: the VESC stream
parser, the VESC reply decoder, the tactile notification stream and the control stream
decoder. A quarter of the items are valid frames left intact, half are valid frames with one
mutation (bit flip, truncation, insertion, overwrite, splice with random bytes), a quarter are
random bytes. Stream decoders get all items back to back in one stream, so the intact frames
also measure recovery after resynchronisation.

Prints, per decoder, items/s (decode time only), accepted and rejected counts, intact frames
recovered, and the number of exceptions that escaped; exits 1 if any escaped.

    .venv/bin/python bench/bench_codec_fuzz.py [--frames N] [--seed S]
"""

from __future__ import annotations

import argparse
import struct
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tacplan.hardware import control_codec as cc
from tacplan.hardware import tactile_codec as tc
from tacplan.hardware import vesc


@dataclass(frozen=True, slots=True)
class Item:
    """One fuzz input: its bytes, and the decoded value expected when it is an intact frame."""

    data: bytes
    intact: object | None


@dataclass(frozen=True, slots=True)
class Result:
    """What one decoder did with the items."""

    name: str
    items: int
    seconds: float
    accepted: int
    rejected: int
    intact: int
    recovered: int
    escaped: int


def mutate(rng: np.random.Generator, b: bytes) -> bytes:
    """Apply one random mutation (never returns the input unchanged unless it is empty)."""
    out = bytearray(b)
    op = int(rng.integers(0, 5))
    i = int(rng.integers(0, len(out)))
    if op == 0:
        out[i] ^= 1 << int(rng.integers(0, 8))
    elif op == 1:
        del out[i:]
    elif op == 2:
        out[i:i] = rng.bytes(int(rng.integers(1, 5)))
    elif op == 3:
        out[i] = (out[i] + int(rng.integers(1, 256))) & 0xFF
    else:
        out[i:] = rng.bytes(int(rng.integers(1, 21)))
    return bytes(out)


def make_items(
    rng: np.random.Generator, n: int, valid: Callable[[], tuple[bytes, object]], random_max: int
) -> list[Item]:
    items = []
    for k in range(n):
        kind = k % 4
        if kind == 3:
            items.append(Item(rng.bytes(int(rng.integers(0, random_max))), None))
            continue
        data, value = valid()
        if kind == 0:
            items.append(Item(data, value))
        else:
            items.append(Item(mutate(rng, data), None))
    order = rng.permutation(len(items))
    return [items[i] for i in order]


# ---- generators of valid frames --------------------------------------------------------------


def vesc_frame(rng: np.random.Generator) -> tuple[bytes, object]:
    n = int(rng.integers(1, 600)) if rng.random() < 0.05 else int(rng.integers(1, 80))
    payload = rng.bytes(min(n, vesc.MAX_PAYLOAD_LEN))
    return vesc.pack_frame(payload), payload


_FULL_KW = {n: 0 for n in vesc.VescValues.__dataclass_fields__ if n != "mask"}


def vesc_reply(rng: np.random.Generator) -> tuple[bytes, object]:
    kw = dict(_FULL_KW)
    for name in ("temp_fet_c", "temp_motor_c", "temp_mos1_c", "temp_mos2_c", "temp_mos3_c"):
        kw[name] = round(float(rng.uniform(-20, 90)), 1)
    for name in ("current_motor_a", "current_in_a", "id_a", "iq_a"):
        kw[name] = round(float(rng.uniform(-30, 30)), 2)
    kw["duty"] = round(float(rng.uniform(-0.95, 0.95)), 3)
    kw["erpm"] = float(int(rng.integers(-50_000, 50_000)))
    kw["v_in_v"] = round(float(rng.uniform(9, 12.6)), 1)
    kw["vd_v"] = round(float(rng.uniform(-10, 10)), 3)
    kw["vq_v"] = round(float(rng.uniform(-10, 10)), 3)
    kw["pid_pos_rad"] = float(rng.uniform(0, 6.28))
    kw["tachometer"] = int(rng.integers(-(2**31), 2**31))
    kw["fault_code"] = int(rng.integers(0, 23))
    kw["status"] = int(rng.integers(0, 4))
    selective = rng.random() < 0.5
    mask = int(rng.integers(1, vesc.ALL_FIELDS_MASK + 1)) if selective else vesc.ALL_FIELDS_MASK
    payload = vesc.encode_values_payload(vesc.VescValues(mask=mask, **kw), selective)
    return payload, mask


def tactile_notification(rng: np.random.Generator) -> tuple[bytes, object]:
    n = int(rng.integers(1, 16))
    seq0 = int(rng.integers(0, 65536))
    t0 = int(rng.integers(0, 2**32))
    samples = [
        tc.RawTactileSample(
            (seq0 + i) & 0xFFFF,
            (t0 + 12_048 * i) & 0xFFFFFFFF,
            int(rng.integers(0, 4096)),
            int(rng.integers(-32768, 32768)),
            int(rng.choice([0, 1, 2, 4])),
        )
        for i in range(n)
    ]
    return tc.encode_notification(samples), n


def control_message(rng: np.random.Generator) -> tuple[bytes, object]:
    seq = int(rng.integers(0, 65536))
    k = int(rng.integers(0, 5))
    f32 = lambda lo, hi: struct.unpack("<f", struct.pack("<f", rng.uniform(lo, hi)))[0]  # noqa: E731
    if k == 0:
        m: cc.Message = cc.BodyCommand(
            seq, f32(-5, 5), f32(-10, 10), cc.Gait(int(rng.integers(0, 3)))
        )
    elif k == 1:
        m = cc.Heartbeat(seq, int(rng.integers(0, 2**32)))
    elif k == 2:
        m = cc.Status(
            seq,
            cc.StatusFlags(int(rng.integers(0, 16))),
            f32(0, 30),
            f32(-5, 5),
            f32(-10, 10),
            int(rng.integers(0, 65536)),
            int(rng.integers(0, 65536)),
        )
    elif k == 3:
        m = cc.Telemetry(
            seq,
            int(rng.integers(0, 2**32)),
            int(rng.integers(0, 65536)),
            int(rng.integers(0, 65536)),
            int(rng.integers(-128, 128)),
        )
    else:
        m = cc.EStop(seq, cc.EStopReason(int(rng.integers(0, 6))))
    return cc.encode(m), m


# ---- runners --------------------------------------------------------------------------------


def run_vesc_stream(items: list[Item]) -> Result:
    parser = vesc.VescFrameParser()
    out: list[bytes] = []
    escaped = 0
    t0 = time.perf_counter()
    for it in items:
        try:
            out += parser.feed(it.data)
        except Exception:
            escaped += 1
            traceback.print_exc()
    try:
        out += parser.feed(bytes(600))  # complete any pending candidate
    except Exception:
        escaped += 1
        traceback.print_exc()
    dt = time.perf_counter() - t0
    intact = [it.intact for it in items if it.intact is not None]
    got = set(out)
    return Result(
        "vesc frame parser",
        len(items),
        dt,
        parser.frames_ok,
        parser.errors,
        len(intact),
        sum(1 for p in intact if p in got),
        escaped,
    )


def run_vesc_replies(items: list[Item]) -> Result:
    dec = vesc.VescReplyDecoder()
    escaped = recovered = 0
    t0 = time.perf_counter()
    for it in items:
        try:
            res = dec.decode(it.data)
        except Exception:
            escaped += 1
            traceback.print_exc()
            continue
        if it.intact is not None and isinstance(res, vesc.VescValues) and res.mask == it.intact:
            recovered += 1
    dt = time.perf_counter() - t0
    intact = sum(1 for it in items if it.intact is not None)
    return Result(
        "vesc reply decoder", len(items), dt, dec.ok, dec.rejected, intact, recovered, escaped
    )


def run_tactile(items: list[Item]) -> Result:
    stream = tc.TactileStream()
    escaped = recovered = 0
    t0 = time.perf_counter()
    for k, it in enumerate(items):
        try:
            ok_before = stream.notifications_ok
            stream.feed(it.data, host_rx_s=0.012 * k)
        except Exception:
            escaped += 1
            traceback.print_exc()
            continue
        if it.intact is not None and stream.notifications_ok == ok_before + 1:
            recovered += 1
    dt = time.perf_counter() - t0
    intact = sum(1 for it in items if it.intact is not None)
    return Result(
        "tactile notification stream",
        len(items),
        dt,
        stream.notifications_ok,
        stream.notifications_rejected,
        intact,
        recovered,
        escaped,
    )


def run_control(items: list[Item]) -> Result:
    dec = cc.ControlStreamDecoder()
    out: list[cc.Message] = []
    escaped = 0
    t0 = time.perf_counter()
    for it in items:
        try:
            out += dec.feed(it.data)
        except Exception:
            escaped += 1
            traceback.print_exc()
    try:
        out += dec.feed(b"\x00")
    except Exception:
        escaped += 1
        traceback.print_exc()
    dt = time.perf_counter() - t0
    intact = [it.intact for it in items if it.intact is not None]
    got = set(out)
    return Result(
        "control stream decoder",
        len(items),
        dt,
        dec.frames_ok,
        dec.rejected,
        len(intact),
        sum(1 for m in intact if m in got),
        escaped,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000, help="items per decoder")
    ap.add_argument("--seed", type=int, default=20260512)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    n = args.frames
    plans = [
        (run_vesc_stream, lambda: vesc_frame(rng), 120),
        (run_vesc_replies, lambda: vesc_reply(rng), 100),
        (run_tactile, lambda: tactile_notification(rng), 200),
        (run_control, lambda: control_message(rng), 40),
    ]
    print(f"fuzzing {n} items per decoder (seed {args.seed}): 1/4 intact, 1/2 mutated, 1/4 random")
    header = (
        f"{'decoder':<30}{'items/s':>10}{'accepted':>10}{'rejected':>10}"
        f"{'intact':>9}{'recovered':>11}{'escaped':>9}"
    )
    print(header)
    total_escaped = 0
    t_all = time.perf_counter()
    for runner, valid, random_max in plans:
        items = make_items(rng, n, valid, random_max)
        r = runner(items)
        total_escaped += r.escaped
        print(
            f"{r.name:<30}{r.items / r.seconds:>10.0f}{r.accepted:>10}{r.rejected:>10}"
            f"{r.intact:>9}{r.recovered:>11}{r.escaped:>9}"
        )
        if r.recovered < r.intact:
            print(
                f"  note: {r.intact - r.recovered} intact frames were not recovered: for VESC,"
                " a truncated frame that kept its CRC but lost its stop byte borrows the"
                " next long frame's 0x03 start byte (VESC framing property, firmware alike)"
            )
    print(f"total {time.perf_counter() - t_all:.1f} s; exceptions escaped: {total_escaped}")
    return 1 if total_escaped else 0


if __name__ == "__main__":
    sys.exit(main())
