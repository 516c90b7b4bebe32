"""Transports: bytes round-trip over UDP (127.0.0.1), a pty (master fd <-> pyserial on the
slave) and the in-process loopback; timeouts, peer learning, the cut switch, close()."""

from __future__ import annotations

import time

import pytest

from tacplan.hardware.transports import (
    LoopbackTransport,
    PtyTransport,
    SerialTransport,
    Transport,
    TransportError,
    UdpTransport,
    open_pty,
    parse_address,
)

ALL_BYTES = bytes(range(256))


def _udp_pair():
    server = UdpTransport(("127.0.0.1", 0))
    client = UdpTransport(("127.0.0.1", 0), remote=server.local_address)
    return client, server


def _pty_pair():
    master, path = open_pty()
    return SerialTransport(path, 115200), master


def _loop_pair():
    return LoopbackTransport.pair()


PAIRS = {"udp": _udp_pair, "pty": _pty_pair, "loopback": _loop_pair}


def _recv_all(t: Transport, n: int, timeout_s: float = 2.0) -> bytes:
    out = b""
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += t.recv(0.05)
    return out


@pytest.mark.parametrize("kind", PAIRS)
def test_round_trip_both_ways_and_close_twice(kind):
    a, b = PAIRS[kind]()
    try:
        assert isinstance(a, Transport) and isinstance(b, Transport)
        a.send(ALL_BYTES)
        assert _recv_all(b, 256) == ALL_BYTES  # every byte value, no line discipline
        b.send(b"\x02\x01\x1e\xf3\xff\x03")  # COMM_ALIVE, REFERENCE.md
        assert _recv_all(a, 6) == b"\x02\x01\x1e\xf3\xff\x03"
    finally:
        for t in (a, b):
            t.close()
            t.close()
    with pytest.raises(TransportError):
        a.send(b"x")
    with pytest.raises(TransportError):
        b.recv(0.0)


@pytest.mark.parametrize("kind", PAIRS)
def test_recv_times_out_with_empty_bytes(kind):
    a, b = PAIRS[kind]()
    try:
        t0 = time.monotonic()
        assert b.recv(0.05) == b""
        dt = time.monotonic() - t0
        assert 0.04 <= dt < 0.5
        assert a.recv(0.0) == b""
    finally:
        a.close()
        b.close()


def test_udp_keeps_datagram_boundaries_and_learns_its_peer():
    client, server = _udp_pair()
    try:
        assert server.peer is None
        server.send(b"lost")  # no peer yet: dropped and counted
        assert server.send_errors == 1
        for k in range(5):
            client.send(bytes([k]) * (k + 1))
        got = [server.recv(1.0) for _ in range(5)]
        assert got == [bytes([k]) * (k + 1) for k in range(5)]
        assert server.peer == client.local_address
        server.send(b"reply")
        assert client.recv(1.0) == b"reply"
        assert client.sent == 5 and server.received == 5
    finally:
        client.close()
        server.close()


def test_loopback_cut_drops_silently():
    a, b = LoopbackTransport.pair()
    a.cut = True
    a.send(b"gone")
    assert b.recv(0.01) == b"" and a.send_errors == 1
    a.cut = False
    a.send(b"back")
    assert b.recv(0.01) == b"back"


def test_pty_slave_path_is_a_device_and_serial_errors_name_the_port(tmp_path):
    t = PtyTransport()
    try:
        assert t.slave_path.startswith("/dev/")
    finally:
        t.close()
    with pytest.raises(TransportError, match="nowhere"):
        SerialTransport(str(tmp_path / "nowhere"), 115200)


def test_udp_bind_failure_and_bad_addresses():
    a = UdpTransport(("127.0.0.1", 0))
    try:
        with pytest.raises(TransportError, match="cannot bind"):
            UdpTransport(a.local_address)
    finally:
        a.close()
    assert parse_address("127.0.0.1:47010") == ("127.0.0.1", 47010)
    for bad in ("47010", "127.0.0.1:", "127.0.0.1:x", "127.0.0.1:70000", ":5"):
        with pytest.raises(TransportError, match="address"):
            parse_address(bad)
