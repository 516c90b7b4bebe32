"""The portable C header against the Python codecs, byte for byte.

Compiles ``tests/hardware/c_driver.c`` (which includes ``firmware/tacplan_frames.h``) with
``gcc -std=c99 -Wall -Wextra -Werror -pedantic``, runs the shared vectors through it, and
checks that each side decodes the other's output, including corrupted streams (both sides
must accept and reject the same chunks). Skipped only when gcc is missing.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tacplan.hardware import control_codec as cc
from tacplan.hardware import tactile_codec as tc
from tacplan.hardware import vesc
from tacplan.hardware.control_codec import ControlStreamDecoder, cobs_decode, cobs_encode
from tests.hardware.test_control_codec import control_rows

HERE = Path(__file__).parent
VECTORS = HERE / "vectors"
HEADER_DIR = HERE.parents[1] / "tacplan" / "hardware" / "firmware"
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion", "-O1"]


class Driver:
    """The compiled test driver: one command per line in, one answer per line out."""

    def __init__(self, exe: Path) -> None:
        self.exe = exe

    def run(self, lines: list[str]) -> list[str]:
        res = subprocess.run(
            [str(self.exe)],
            input="\n".join(lines) + "\n",
            capture_output=True,
            text=True,
            check=True,
            timeout=60,
        )
        out = res.stdout.splitlines()
        assert len(out) == len(lines)
        return out


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Driver:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed: the C header cannot be compiled on this host")
    exe = tmp_path_factory.mktemp("c_driver") / "c_driver"
    cmd = [gcc, *C_FLAGS, "-I", str(HEADER_DIR), str(HERE / "c_driver.c"), "-o", str(exe)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    return Driver(exe)


def test_header_compiles_with_the_required_flags(tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed")
    src = tmp_path / "only_header.c"
    src.write_text('#include "tacplan_frames.h"\nint main(void) { return 0; }\n')
    cmd = [gcc, "-std=c99", "-Wall", "-Werror", "-I", str(HEADER_DIR), "-c", str(src)]
    res = subprocess.run(
        [*cmd, "-o", str(tmp_path / "a.o")], capture_output=True, text=True, check=False
    )
    assert res.returncode == 0, res.stderr


def test_header_is_valid_cpp_for_arduino(tmp_path):
    gxx = shutil.which("g++")
    if gxx is None:
        pytest.skip("g++ is not installed: Arduino sketches compile the header as C++")
    src = tmp_path / "sketch.cpp"
    src.write_text(
        '#include "tacplan_frames.h"\n'
        "int main() { uint8_t b[TP_CTRL_MAX_WIRE]; tp_ctrl_msg_t m; memset(&m, 0, sizeof m);\n"
        "  m.type = TP_CTRL_HEARTBEAT; return tp_ctrl_pack(&m, b, sizeof b) < 0; }\n"
    )
    cmd = [gxx, "-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(HEADER_DIR)]
    res = subprocess.run(
        [*cmd, str(src), "-o", str(tmp_path / "sketch")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0, res.stderr
    assert subprocess.run([str(tmp_path / "sketch")], check=False).returncode == 0


# ---- shared vectors through C -------------------------------------------------------------


def _rows(name: str) -> list[list[str]]:
    return [
        line.split()
        for line in (VECTORS / name).read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]


def test_crc_vectors_in_c(driver):
    rows = _rows("crc.txt")
    cmd = {"crc16_xmodem": "crc16", "crc8_smbus": "crc8"}
    out = driver.run([f"{cmd[a]} {d}" for a, d, _ in rows])
    assert out == [c for _, _, c in rows]
    assert driver.run(["crc16 313233343536373839", "crc8 313233343536373839"]) == ["31c3", "f4"]


def test_cobs_vectors_in_c(driver):
    rows = _rows("cobs.txt")
    assert driver.run([f"cobs_enc {d}" for d, _ in rows]) == [e for _, e in rows]
    assert driver.run([f"cobs_dec {e}" for _, e in rows]) == [d for d, _ in rows]


def test_vesc_vectors_in_c(driver):
    rows = _rows("vesc.txt")
    lines = [f"vesc_frame {a}" if n == "frame" else f"vesc {n} {a}" for n, a, _ in rows]
    assert driver.run(lines) == [f for _, _, f in rows]
    unpacked = driver.run([f"vesc_unpack {f}" for _, _, f in rows])
    for (_, _, frame), payload in zip(rows, unpacked, strict=True):
        (py_payload,) = vesc.VescFrameParser().feed(bytes.fromhex(frame))
        assert payload == py_payload.hex()


def test_tactile_vectors_in_c(driver):
    rows = _rows("tactile.txt")
    lines = [("tac_pack " if r[0] == "sample" else "tac_notif ") + " ".join(r[1:-1]) for r in rows]
    assert driver.run(lines) == [r[-1] for r in rows]
    samples = [r for r in rows if r[0] == "sample"]
    back = driver.run([f"tac_unpack {r[-1]}" for r in samples])
    assert back == [",".join(r[1:6]) for r in samples]


def _bits(x: float) -> str:
    return struct.pack(">f", x).hex()


def _ctrl_pack_line(m: cc.Message) -> str:
    mtype, values = cc._validate(m)
    fields = [_bits(v) if isinstance(v, float) else str(v) for v in values]
    return f"ctrl_pack {int(mtype)} {m.seq} {' '.join(fields)}"


def _ctrl_text(m: cc.Message) -> str:
    """A message as the C driver prints it after decoding."""
    mtype, values = cc._validate(m)
    fields = [_bits(v) if isinstance(v, float) else str(v) for v in values]
    return f"{int(mtype)} {m.seq} {' '.join(fields)}"


def test_control_vectors_in_c(driver):
    rows = control_rows()
    assert driver.run([_ctrl_pack_line(m) for m, _ in rows]) == [w.hex() for _, w in rows]
    out = driver.run([f"ctrl_feed {w.hex()}" for _, w in rows])
    assert out == [f"{_ctrl_text(m)}|1 0" for m, _ in rows]


def test_c_encoders_reject_what_python_rejects(driver):
    out = driver.run(
        [
            f"ctrl_pack 1 0 {_bits(float('nan'))} 00000000 1",
            f"ctrl_pack 1 0 {_bits(5.5)} 00000000 1",
            f"ctrl_pack 1 0 00000000 {_bits(float('-inf'))} 1",
            "ctrl_pack 1 0 00000000 00000000 3",
            f"ctrl_pack 3 0 16 {_bits(12.0)} 00000000 00000000 1 0",
            f"ctrl_pack 3 0 0 {_bits(-1.0)} 00000000 00000000 1 0",
            "ctrl_pack 5 0 6",
            "ctrl_pack 9 0 0",
            "tac_pack 0 0 4096 0 0",
            "tac_pack 0 0 0 0 8",
            "tac_notif 0",
            "vesc duty_e5 100001",
            "vesc selective 0",
            "vesc selective 0x400000",
            "vesc estop_ms 0",
            "vesc estop_ms 40000",
        ]
    )
    assert all(line.startswith("ERR") for line in out), out


# ---- each side decodes the other's output -------------------------------------------------


def _f32(x: float) -> float:
    return float(np.float32(x))


def random_messages(rng: np.random.Generator, n: int) -> list[cc.Message]:
    msgs: list[cc.Message] = []
    for _ in range(n):
        seq = int(rng.integers(0, 65536))
        k = int(rng.integers(1, 6))
        if k == 1:
            msgs.append(
                cc.BodyCommand(
                    seq,
                    _f32(rng.uniform(-5, 5)),
                    _f32(rng.uniform(-10, 10)),
                    cc.Gait(int(rng.integers(0, 3))),
                )
            )
        elif k == 2:
            msgs.append(cc.Heartbeat(seq, int(rng.integers(0, 2**32))))
        elif k == 3:
            msgs.append(
                cc.Status(
                    seq,
                    cc.StatusFlags(int(rng.integers(0, 16))),
                    _f32(rng.uniform(0, 30)),
                    _f32(rng.uniform(-5, 5)),
                    _f32(rng.uniform(-10, 10)),
                    int(rng.integers(0, 65536)),
                    int(rng.integers(0, 65536)),
                )
            )
        elif k == 4:
            msgs.append(
                cc.Telemetry(
                    seq,
                    int(rng.integers(0, 2**32)),
                    int(rng.integers(0, 65536)),
                    int(rng.integers(0, 65536)),
                    int(rng.integers(-128, 128)),
                )
            )
        else:
            msgs.append(cc.EStop(seq, cc.EStopReason(int(rng.integers(0, 6)))))
    return msgs


def test_control_cross_decode(driver):
    rng = np.random.default_rng(1)
    msgs = random_messages(rng, 400)
    c_wire = driver.run([_ctrl_pack_line(m) for m in msgs])
    assert c_wire == [cc.encode(m).hex() for m in msgs]
    dec = ControlStreamDecoder()
    assert dec.feed(bytes.fromhex("".join(c_wire))) == msgs
    out = driver.run([f"ctrl_feed {cc.encode(m).hex()}" for m in msgs])
    assert out == [f"{_ctrl_text(m)}|1 0" for m in msgs]


def _mutate(rng: np.random.Generator, wire: bytes) -> bytes:
    b = bytearray(wire)
    op = int(rng.integers(0, 4))
    i = int(rng.integers(0, len(b)))
    if op == 0:
        b[i] ^= 1 << int(rng.integers(0, 8))
    elif op == 1:
        del b[i:]
    elif op == 2:
        b.insert(i, int(rng.integers(0, 256)))
    else:
        b[i] = int(rng.integers(0, 256))
    return bytes(b)


def test_corrupt_control_streams_judged_alike(driver):
    rng = np.random.default_rng(2)
    lines, expected = [], []
    for _ in range(300):
        msgs = random_messages(rng, 4)
        stream = (
            b"".join(
                _mutate(rng, cc.encode(m)) if rng.random() < 0.5 else cc.encode(m) for m in msgs
            )
            + b"\x00"
        )
        dec = ControlStreamDecoder()
        got = dec.feed(stream)
        lines.append(f"ctrl_feed {stream.hex()}")
        expected.append(";".join(_ctrl_text(m) for m in got) + f"|{dec.frames_ok} {dec.rejected}")
    for n in (63, 64, 65, 200):  # around the 64-byte chunk limit
        stream = b"\x07" * n + cc.encode(cc.Heartbeat(1, 2))
        dec = ControlStreamDecoder()
        got = dec.feed(stream)
        lines.append(f"ctrl_feed {stream.hex()}")
        expected.append(";".join(_ctrl_text(m) for m in got) + f"|{dec.frames_ok} {dec.rejected}")
    assert driver.run(lines) == expected


def test_tactile_cross_decode(driver):
    rng = np.random.default_rng(3)
    lines, notifs = [], []
    for _ in range(200):
        n = int(rng.integers(1, 16))
        samples = [
            tc.RawTactileSample(
                int(rng.integers(0, 65536)),
                int(rng.integers(0, 2**32)),
                int(rng.integers(0, 4096)),
                int(rng.integers(-32768, 32768)),
                int(rng.choice([0, 1, 2, 4, 7])),
            )
            for _ in range(n)
        ]
        notifs.append(samples)
        fields = " ".join(f"{s.seq} {s.t_us} {s.fsr_raw} {s.bend_raw} {s.flags}" for s in samples)
        lines.append(f"tac_notif {n} {fields}")
    c_out = driver.run(lines)
    for samples, hexs in zip(notifs, c_out, strict=True):
        assert hexs == tc.encode_notification(samples).hex()
        res = tc.decode_notification(bytes.fromhex(hexs))
        assert isinstance(res, tc.DecodedNotification)
        assert list(res.samples) == samples
    # Python -> C, with single-bit corruption in half of them: per-sample verdicts agree.
    lines, expected = [], []
    for samples in notifs:
        wire = bytearray(tc.encode_notification(samples))
        if rng.random() < 0.5:
            wire[int(rng.integers(0, len(wire)))] ^= 1 << int(rng.integers(0, 8))
        lines.append(f"tac_notif_dec {bytes(wire).hex()}")
        expected.append(_py_notif_text(bytes(wire)))
    assert driver.run(lines) == expected


def _py_notif_text(wire: bytes) -> str:
    codes = {tc.SampleError.CRC: 3, tc.SampleError.RESERVED_FLAGS: 9, tc.SampleError.FSR_RANGE: 2}
    nerr = {
        tc.NotificationError.EMPTY: -4,
        tc.NotificationError.LENGTH: -4,
        tc.NotificationError.VERSION: -5,
    }
    res = tc.decode_notification(wire)
    if isinstance(res, tc.NotificationError):
        return f"ERR {nerr[res]}"
    parts = [str(wire[0] & 0x0F)]
    for i in range(wire[0] & 0x0F):
        r = tc.decode_sample(wire[1 + 12 * i : 13 + 12 * i])
        if isinstance(r, tc.SampleError):
            parts.append(f"E{codes[r]}")
        else:
            parts.append(f"{r.seq},{r.t_us},{r.fsr_raw},{r.bend_raw},{r.flags}")
    return " ".join(parts)


def test_vesc_cross_decode(driver):
    rng = np.random.default_rng(4)
    payloads = [
        rng.integers(0, 256, int(rng.integers(1, 513)), dtype=np.uint8).tobytes()
        for _ in range(150)
    ]
    c_frames = driver.run([f"vesc_frame {p.hex()}" for p in payloads])
    parser = vesc.VescFrameParser()
    assert parser.feed(bytes.fromhex("".join(c_frames))) == payloads
    assert c_frames == [vesc.pack_frame(p).hex() for p in payloads]
    # C commands -> Python command decoder
    vals = rng.integers(-(2**31), 2**31, 50)
    lines = [f"vesc rpm {v}" for v in vals] + [f"vesc current_ma {v}" for v in vals]
    lines += [f"vesc estop_ms {int(v) % 32767 + 1}" for v in vals]
    out = driver.run(lines)
    for line, frame in zip(lines, out, strict=True):
        (payload,) = vesc.VescFrameParser().feed(bytes.fromhex(frame))
        cmd = vesc.decode_command(payload)
        assert isinstance(cmd, vesc.VescCommand)
        arg = int(line.split()[2])
        scale = {"rpm": 1, "current_ma": 1e3, "estop_ms": 1e3}[line.split()[1]]
        assert cmd.value == pytest.approx(arg / scale)
    # corrupted frames: C's single-frame check agrees with the Python parser's verdict
    lines, expected = [], []
    for p in payloads[:60]:
        frame = _mutate(rng, vesc.pack_frame(p))
        lines.append(f"vesc_unpack {frame.hex() if frame else '-'}")
        got = vesc.VescFrameParser().feed(frame)
        ok = bool(got) and vesc.pack_frame(got[0]) == frame
        expected.append(got[0].hex() if ok else "ERR")
    out = driver.run(lines)
    for o, e in zip(out, expected, strict=True):
        assert o == e if e != "ERR" else o.startswith("ERR")


def test_cobs_cross_decode(driver):
    rng = np.random.default_rng(5)
    datas = [
        rng.choice([0, 1, 255, 7], int(rng.integers(0, 700))).astype(np.uint8).tobytes()
        for _ in range(100)
    ]
    enc = driver.run([f"cobs_enc {d.hex() if d else '-'}" for d in datas])
    for d, e in zip(datas, enc, strict=True):
        assert e == cobs_encode(d).hex()
        assert cobs_decode(bytes.fromhex(e)) == d


# ---- the Nano's calibration and device-info payloads ------------------------------------------


def test_calibration_vectors_in_c(driver):
    rows = _rows("calibration.txt")
    out = driver.run([f"cal_check {payload}" for payload, _ in rows])
    for (payload, verdict), got in zip(rows, out, strict=True):
        assert got == (payload if verdict == "ok" else f"ERR {verdict}")
        py = tc.decode_calibration(bytes.fromhex(payload))
        assert (verdict == "ok") == isinstance(py, tc.TactileCalibration)
    assert driver.run(["cal_default"]) == [tc.encode_calibration(tc.TactileCalibration()).hex()]
    assert driver.run(["info 258"]) == [tc.encode_device_info(tc.DeviceInfo(1, 1, 258)).hex()]


def test_calibration_judged_alike_on_random_payloads(driver):
    rng = np.random.default_rng(6)
    good = tc.encode_calibration(tc.TactileCalibration())
    payloads = []
    for _ in range(300):
        b = bytearray(good)
        for _ in range(int(rng.integers(1, 4))):
            b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
        payloads.append(bytes(b))
    out = driver.run([f"cal_check {p.hex()}" for p in payloads])
    for p, got in zip(payloads, out, strict=True):
        py = tc.decode_calibration(p)
        assert (got == p.hex()) == isinstance(py, tc.TactileCalibration), (p.hex(), got)
