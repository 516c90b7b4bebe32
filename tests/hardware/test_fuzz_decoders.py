"""Every decoder fuzzed: random bytes and mutated valid frames never raise; corrupt frames are
rejected and counted; valid frames embedded in noise are recovered after resynchronisation."""

from __future__ import annotations

import itertools

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tacplan.hardware import control_codec as cc
from tacplan.hardware import tactile_codec as tc
from tacplan.hardware import vesc

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# ---- strategies ------------------------------------------------------------------------------

payloads = st.binary(min_size=1, max_size=512)
small_payloads = st.binary(min_size=1, max_size=40)
u16 = st.integers(0, 0xFFFF)
f32 = lambda lo, hi: st.floats(lo, hi, width=32, allow_nan=False)  # noqa: E731

messages = st.one_of(
    st.builds(cc.BodyCommand, u16, f32(-5, 5), f32(-10, 10), st.sampled_from(cc.Gait)),
    st.builds(cc.Heartbeat, u16, st.integers(0, 2**32 - 1)),
    st.builds(
        cc.Status,
        u16,
        st.integers(0, 15).map(cc.StatusFlags),
        f32(0, 30),
        f32(-5, 5),
        f32(-10, 10),
        u16,
        u16,
    ),
    st.builds(cc.Telemetry, u16, st.integers(0, 2**32 - 1), u16, u16, st.integers(-128, 127)),
    st.builds(cc.EStop, u16, st.sampled_from(cc.EStopReason)),
)

raw_samples = st.builds(
    tc.RawTactileSample,
    u16,
    st.integers(0, 2**32 - 1),
    st.integers(0, 4095),
    st.integers(-32768, 32767),
    st.sampled_from([0, 1, 2, 4, 7]),
)


@st.composite
def mutations(draw, wire: bytes) -> bytes:
    """One of: bit flip, truncation, insertion, overwrite, splice with random bytes."""
    b = bytearray(wire)
    op = draw(st.sampled_from(["flip", "truncate", "insert", "overwrite", "splice"]))
    i = draw(st.integers(0, len(b) - 1))
    if op == "flip":
        b[i] ^= 1 << draw(st.integers(0, 7))
    elif op == "truncate":
        del b[i:]
    elif op == "insert":
        b[i:i] = draw(st.binary(min_size=1, max_size=4))
    elif op == "overwrite":
        b[i] = draw(st.integers(0, 255).filter(lambda x: x != b[i]))
    else:
        b[i:] = draw(st.binary(min_size=1, max_size=20))
    return bytes(b)


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    idx = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in itertools.pairwise(idx)]


# ---- VESC framing ---------------------------------------------------------------------------


def _vesc_feed(data: bytes, cuts: list[int]) -> tuple[vesc.VescFrameParser, list[bytes]]:
    p = vesc.VescFrameParser()
    out: list[bytes] = []
    for c in chunked(data, cuts):
        out += p.feed(c)
    return p, out


@FUZZ
@given(st.binary(max_size=3000), st.lists(st.integers(0, 3000), max_size=8))
def test_vesc_parser_random_bytes(data, cuts):
    p, out = _vesc_feed(data, cuts)
    assert p.bytes_ok + p.bytes_dropped + p.pending == len(data)
    assert p.frames_ok == len(out)
    for payload in out:
        assert vesc.pack_frame(payload) in data


@FUZZ
@given(payloads.flatmap(lambda pl: mutations(vesc.pack_frame(pl)).map(lambda m: (pl, m))))
def test_vesc_parser_mutated_frames_rejected_and_counted(case):
    payload, mutated = case
    frame = vesc.pack_frame(payload)
    flush = bytes(600)  # zeros never start a frame, and complete any pending candidate
    p, out = _vesc_feed(mutated + flush, [])
    assert p.pending == 0
    assert p.bytes_ok + p.bytes_dropped == len(mutated) + len(flush)
    for got in out:  # only frames whose bytes are intact in the input come out
        assert vesc.pack_frame(got) in mutated
    if mutated and frame not in mutated and not out:
        # the broken frame cost at least one rejected candidate or one dropped byte
        # (the 600 flush zeros are always dropped themselves)
        assert p.errors >= 1 or p.bytes_dropped > len(flush)


@FUZZ
@given(payloads, st.integers(0, 20 * 8 - 1))
def test_vesc_single_bit_flip_never_accepted(payload, bit):
    frame = bytearray(vesc.pack_frame(payload))
    pos = bit // 8 if bit // 8 < len(frame) else len(frame) - 1
    frame[pos] ^= 1 << (bit % 8)
    p, out = _vesc_feed(bytes(frame) + bytes(600), [])
    assert out == []
    assert p.errors + p.bytes_dropped >= 1


@FUZZ
@given(
    st.lists(
        st.tuples(
            small_payloads,
            st.binary(max_size=30).map(lambda n: n.replace(b"\x02", b"").replace(b"\x03", b"")),
        ),
        min_size=1,
        max_size=20,
    ),
    st.lists(st.integers(0, 5000), max_size=10),
)
def test_vesc_frames_in_noise_recovered_exactly(items, cuts):
    """Noise without start bytes cannot open a candidate: recovery is exact."""
    stream = b"".join(noise + vesc.pack_frame(pl) for pl, noise in items)
    p, out = _vesc_feed(stream, cuts)
    assert out == [pl for pl, _ in items]
    assert p.pending == 0


@FUZZ
@given(
    st.lists(st.tuples(small_payloads, st.binary(max_size=30)), min_size=1, max_size=15),
    st.lists(st.integers(0, 5000), max_size=10),
)
def test_vesc_frames_in_arbitrary_noise_recovered(items, cuts):
    """With any noise (start bytes too) every embedded frame still comes out, in order."""
    stream = b"".join(noise + vesc.pack_frame(pl) for pl, noise in items) + bytes(600)
    _, out = _vesc_feed(stream, cuts)
    it = iter(out)
    assert all(any(got == pl for got in it) for pl, _ in items)


# ---- VESC payload decoders ------------------------------------------------------------------


def _full_values() -> vesc.VescValues:
    kw = {n: 1.5 for n in vesc.VescValues.__dataclass_fields__ if n != "mask"}
    for n in ("tachometer", "tachometer_abs", "fault_code", "controller_id", "status"):
        kw[n] = 1
    return vesc.VescValues(mask=vesc.ALL_FIELDS_MASK, **kw)


@FUZZ
@given(
    st.one_of(
        st.binary(max_size=200),
        st.binary(max_size=120).map(lambda b: b"\x04" + b),
        st.binary(max_size=120).map(lambda b: b"\x32" + b),
        mutations(vesc.encode_values_payload(_full_values())),
        st.integers(1, vesc.ALL_FIELDS_MASK).flatmap(
            lambda m: mutations(
                vesc.encode_values_payload(vesc.VescValues(**{**_kw(), "mask": m}), selective=True)
            )
        ),
    )
)
def test_values_decoder_never_raises_and_counts(payload):
    dec = vesc.VescReplyDecoder()
    res = dec.decode(payload)
    assert dec.ok + dec.rejected == 1
    if isinstance(res, vesc.VescValues):
        assert -273.2 <= (res.temp_fet_c if res.temp_fet_c is not None else 0.0) <= 250.0
        assert abs(res.duty if res.duty is not None else 0.0) <= 1.0
    else:
        assert isinstance(res, vesc.VescRejection)


def _kw() -> dict:
    v = _full_values()
    return {n: getattr(v, n) for n in vesc.VescValues.__dataclass_fields__}


@FUZZ
@given(st.binary(max_size=20))
def test_command_decoder_never_raises(payload):
    res = vesc.decode_command(payload)
    assert isinstance(res, vesc.VescCommand | vesc.VescRejection)


# ---- tactile notifications ------------------------------------------------------------------


@FUZZ
@given(st.lists(st.binary(max_size=200), max_size=20))
def test_tactile_stream_random_bytes(notifs):
    s = tc.TactileStream()
    n_out = 0
    for k, n in enumerate(notifs):
        n_out += len(s.feed(n, host_rx_s=0.01 * k))
    assert s.notifications_ok + s.notifications_rejected == len(notifs)
    assert n_out <= s.samples_ok


@FUZZ
@given(
    st.lists(raw_samples, min_size=1, max_size=15).flatmap(
        lambda ss: mutations(tc.encode_notification(ss)).map(lambda m: (ss, m))
    )
)
def test_tactile_mutated_notifications(case):
    _samples, mutated = case
    s = tc.TactileStream()
    res = tc.decode_notification(mutated)
    s.feed(mutated, 1.0)
    if isinstance(res, tc.DecodedNotification):
        assert len(res.samples) + len(res.sample_errors) == mutated[0] & 0x0F
        assert s.samples_rejected == len(res.sample_errors)
    else:
        assert isinstance(res, tc.NotificationError)
        assert s.notifications_rejected == 1


@FUZZ
@given(st.lists(raw_samples, min_size=1, max_size=15), st.data())
def test_tactile_single_byte_overwrite_always_rejected(samples, data):
    """CRC-8 catches every error burst of up to 8 bits, so one bad byte never passes."""
    wire = bytearray(tc.encode_notification(samples))
    pos = data.draw(st.integers(1, len(wire) - 1))
    wire[pos] = data.draw(st.integers(0, 255).filter(lambda x: x != wire[pos]))
    res = tc.decode_notification(bytes(wire))
    assert isinstance(res, tc.DecodedNotification)
    k = (pos - 1) // 12
    assert len(res.sample_errors) == 1
    assert list(res.samples) == samples[:k] + samples[k + 1 :]


@FUZZ
@given(st.lists(raw_samples, min_size=1, max_size=15), st.data())
def test_tactile_single_bit_flip_always_rejected(samples, data):
    wire = bytearray(tc.encode_notification(samples))
    pos = data.draw(st.integers(0, len(wire) - 1))
    wire[pos] ^= 1 << data.draw(st.integers(0, 7))
    res = tc.decode_notification(bytes(wire))
    if pos == 0:
        assert isinstance(res, tc.NotificationError)
    else:
        assert isinstance(res, tc.DecodedNotification)
        k = (pos - 1) // 12
        assert len(res.sample_errors) == 1
        assert list(res.samples) == samples[:k] + samples[k + 1 :]


def _garbage_notification(b: bytes) -> bool:
    return isinstance(tc.decode_notification(b), tc.NotificationError)


@FUZZ
@given(
    st.lists(
        st.one_of(
            st.integers(1, 15).map(lambda n: (True, n)),
            st.binary(max_size=60).filter(_garbage_notification).map(lambda b: (False, b)),
        ),
        min_size=1,
        max_size=30,
    ),
    st.integers(0, 0xFFFF),
)
def test_tactile_valid_notifications_recovered_among_garbage(items, seq0):
    """Every sample of every valid notification comes out, in order; garbage is counted."""
    s = tc.TactileStream()
    expected, out, seq, n_garbage = [], [], seq0, 0
    for k, (valid, item) in enumerate(items):
        if valid:
            batch = [
                tc.RawTactileSample((seq + i) & 0xFFFF, 12_048 * (seq + i), 100, 0)
                for i in range(item)
            ]
            seq += item
            expected += [r.seq for r in batch]
            out += s.feed(tc.encode_notification(batch), 1.0 + 0.05 * k)
        else:
            n_garbage += 1
            assert s.feed(item, 1.0 + 0.05 * k) == []
    assert [o.seq for o in out] == expected
    assert s.notifications_rejected == n_garbage
    assert s.seq.lost == 0


# ---- control frames -------------------------------------------------------------------------


def _chunks_terminated(data: bytes) -> int:
    """Non-empty zero-delimited chunks that the data closes."""
    parts = data.split(b"\x00")[:-1]
    return sum(1 for part in parts if part)


@FUZZ
@given(st.binary(max_size=3000), st.lists(st.integers(0, 3000), max_size=8))
def test_control_decoder_random_bytes(data, cuts):
    dec = cc.ControlStreamDecoder()
    out = []
    for c in chunked(data, cuts):
        out += dec.feed(c)
    assert dec.frames_ok == len(out)
    assert dec.frames_ok + dec.rejected == _chunks_terminated(data)


@FUZZ
@given(messages.flatmap(lambda m: mutations(cc.encode(m)).map(lambda w: (m, w))))
def test_control_mutated_frames_rejected_and_counted(case):
    msg, mutated = case
    dec = cc.ControlStreamDecoder()
    out = dec.feed(mutated + b"\x00")
    assert dec.frames_ok + dec.rejected == _chunks_terminated(mutated + b"\x00")
    wire = cc.encode(msg)
    for got in out:  # a message can survive only if its bytes survived intact
        assert cc.encode(got)[1:-1] in mutated
    if wire[1:-1] not in mutated:
        assert out == []
        assert dec.rejected == _chunks_terminated(mutated + b"\x00")


@FUZZ
@given(messages, st.data())
def test_control_single_bit_flip_never_accepted(msg, data):
    wire = bytearray(cc.encode(msg))
    pos = data.draw(st.integers(1, len(wire) - 2))
    wire[pos] ^= 1 << data.draw(st.integers(0, 7))
    dec = cc.ControlStreamDecoder()
    assert dec.feed(bytes(wire)) == []
    assert dec.rejected >= 1


@FUZZ
@given(
    st.lists(st.tuples(messages, st.binary(max_size=40)), min_size=1, max_size=20),
    st.lists(st.integers(0, 3000), max_size=10),
)
def test_control_messages_in_noise_recovered(items, cuts):
    stream = b"".join(noise + cc.encode(m) for m, noise in items)
    dec = cc.ControlStreamDecoder()
    out = []
    for c in chunked(stream, cuts):
        out += dec.feed(c)
    assert out == [m for m, _ in items]
    assert dec.frames_ok == len(items)
