"""The BLE transport against a fake Nano (a custom bleak backend, REFERENCE.md: unmodified
client code against a fake device): notifications in order, writes, reconnect with back-off
after a dropped connection, a clean failure when nothing connects. Skipped without bleak
(an optional extra: ``pip install tacplan[ble]``)."""

from __future__ import annotations

import asyncio
import time
from typing import ClassVar

import pytest

bleak = pytest.importorskip("bleak")

from bleak.backends.characteristic import BleakGATTCharacteristic  # noqa: E402
from bleak.backends.client import BaseBleakClient  # noqa: E402
from bleak.backends.service import BleakGATTService, BleakGATTServiceCollection  # noqa: E402

from tacplan.hardware.eleven import (  # noqa: E402
    CALIBRATION_UUID,
    TACTILE_NOTIFY_UUID,
    TACTILE_SERVICE_UUID,
)
from tacplan.hardware.tactile_codec import (  # noqa: E402
    RawTactileSample,
    TactileStream,
    encode_notification,
)
from tacplan.hardware.transports import BleTransport, Transport, TransportError  # noqa: E402


class FakeNano(BaseBleakClient):
    """A Nano 33 BLE in-process: notifies a tactile frame every 12 ms once subscribed.

    Class-level knobs: ``drop_after`` notifications per connection (then an unsolicited
    disconnect), ``refuse`` connection attempts to fail first, ``writes`` seen."""

    drop_after: int | None = None
    refuse = 0
    attempts = 0
    writes: ClassVar[list[bytes]] = []
    seq = 0

    def __init__(self, address, **kwargs):
        super().__init__(address, disconnected_callback=kwargs.get("disconnected_callback"),
                         timeout=kwargs.get("timeout", 10.0))
        self._connected = False
        self._task = None

    @property
    def mtu_size(self) -> int:
        return 247

    async def connect(self, pair: bool, **kwargs) -> None:
        FakeNano.attempts += 1
        if FakeNano.refuse > 0:
            FakeNano.refuse -= 1
            raise bleak.exc.BleakError("device not found")
        svc = BleakGATTService(None, 1, TACTILE_SERVICE_UUID)
        coll = BleakGATTServiceCollection()
        coll.add_service(svc)
        for handle, uuid, props in ((2, TACTILE_NOTIFY_UUID, ["notify"]),
                                    (4, CALIBRATION_UUID, ["write-without-response"])):
            coll.add_characteristic(BleakGATTCharacteristic(None, handle, uuid, props,
                                                            lambda: 244, svc))
        self.services = coll
        self._connected = True

    async def disconnect(self) -> None:
        self._connected = False
        if self._task is not None:
            self._task.cancel()

    async def pair(self, *args, **kwargs) -> None:
        return None

    async def unpair(self) -> None:
        return None

    @property
    def is_connected(self) -> bool:
        return self._connected

    async def read_gatt_char(self, characteristic, **kwargs):
        return bytearray()

    async def read_gatt_descriptor(self, descriptor, **kwargs):
        return bytearray()

    async def write_gatt_char(self, characteristic, data, response) -> None:
        FakeNano.writes.append(bytes(data))

    async def write_gatt_descriptor(self, descriptor, data) -> None:
        return None

    async def start_notify(self, characteristic, callback, **kwargs) -> None:
        async def stream():
            n = 0
            while self._connected:
                FakeNano.seq += 1
                s = RawTactileSample(FakeNano.seq & 0xFFFF, FakeNano.seq * 12048, 100, 0)
                callback(bytearray(encode_notification([s])))
                n += 1
                if FakeNano.drop_after is not None and n >= FakeNano.drop_after:
                    self._connected = False
                    FakeNano.drop_after = None
                    if self._disconnected_callback is not None:
                        self._disconnected_callback()
                    return
                await asyncio.sleep(0.012)

        self._task = asyncio.get_running_loop().create_task(stream())

    async def stop_notify(self, characteristic) -> None:
        return None


@pytest.fixture(autouse=True)
def _reset():
    FakeNano.drop_after, FakeNano.refuse, FakeNano.attempts = None, 0, 0
    FakeNano.writes, FakeNano.seq = [], 0


def _collect(t: BleTransport, seconds: float) -> list[bytes]:
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        d = t.recv(0.05)
        if d:
            out.append(d)
    return out


def test_notifications_arrive_in_order_and_writes_go_out():
    t = BleTransport("AA:BB:CC:DD:EE:FF", TACTILE_NOTIFY_UUID, CALIBRATION_UUID,
                     backend=FakeNano)
    try:
        assert isinstance(t, Transport) and t.connected
        got = _collect(t, 0.5)
        stream = TactileStream()
        samples = [s for d in got for s in stream.feed(d, 0.0)]
        assert len(samples) >= 20 and stream.seq.lost == 0
        t.send(b"\x01\x02")
        deadline = time.monotonic() + 1.0
        while not FakeNano.writes and time.monotonic() < deadline:
            time.sleep(0.01)
        assert FakeNano.writes == [b"\x01\x02"]
    finally:
        t.close()
        t.close()
    with pytest.raises(TransportError):
        t.recv(0.0)


def test_reconnects_with_back_off_after_a_drop():
    FakeNano.drop_after = 10
    FakeNano.refuse = 0
    t = BleTransport("AA:BB:CC:DD:EE:FF", TACTILE_NOTIFY_UUID, backoff_s=(0.05, 0.2),
                     backend=FakeNano)
    try:
        FakeNano.refuse = 2  # the next two attempts fail: back-off 0.05, 0.1, 0.2 s
        got = _collect(t, 1.2)
        assert t.reconnects == 3 and t.connects == 2 and t.connected
        assert len(got) > 30  # the stream came back
        stream = TactileStream()
        for d in got:
            stream.feed(d, 0.0)
        assert stream.seq.lost == 0  # the fake keeps its counter across connections
    finally:
        t.close()


def test_no_connection_fails_cleanly():
    FakeNano.refuse = 10**6
    t0 = time.monotonic()
    with pytest.raises(TransportError, match="no connection"):
        BleTransport("AA:BB:CC:DD:EE:FF", TACTILE_NOTIFY_UUID, connect_timeout_s=0.3,
                     backoff_s=(0.05, 0.1), backend=FakeNano)
    assert time.monotonic() - t0 < 2.0
