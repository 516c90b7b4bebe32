"""Byte transports: the only module of tacplan that touches sockets and serial ports.

One small protocol, :class:`Transport`, and its implementations:

- :class:`UdpTransport` — one UDP socket (``socket``); a datagram per :meth:`send`, a
  datagram per :meth:`recv`. With a fixed ``remote`` it talks to that peer; without one it
  answers whoever sent it the last datagram (a server, as the SIL endpoint is);
- :class:`SerialTransport` — a serial line through pyserial (the VESC's UART, or a pty);
- :class:`PtyTransport` — the master side of a pseudo-terminal (``os.openpty``) on its raw
  file descriptor: :func:`open_pty` gives it with the slave's path, which a
  :class:`SerialTransport` then opens like any serial port (tests and the SIL endpoint);
- :class:`LoopbackTransport` — an in-process pair of queues (:meth:`LoopbackTransport.pair`),
  with a switch that cuts the link for fault tests;
- :class:`BleTransport` — notifications of one GATT characteristic through bleak (an
  optional extra, ``pip install tacplan[ble]``), its asyncio loop in its own thread,
  reconnecting with exponential back-off.

Every transport is open when constructed; :meth:`Transport.recv` waits at most
``timeout_s`` seconds and returns ``b""`` when nothing came (never raises on a timeout);
:meth:`Transport.close` is safe to call twice. A datagram transport keeps message
boundaries; a stream transport (serial, pty) returns whatever bytes are waiting, so frame
parsers downstream must resynchronise (the codecs do).

Raises :class:`TransportError` when a transport cannot be opened, or when it is used after
:meth:`close`. A send that the operating system refuses (no route, buffer full) is counted in
``send_errors`` and logged, not raised: the links are lossy by nature and the watchdogs on
each input turn silence into a stop.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import os
import select
import socket
import threading
import time
import tty
from typing import Protocol, runtime_checkable

from tacplan.errors import TransportError

log = logging.getLogger(__name__)

MAX_DATAGRAM = 2048
"""Largest datagram :class:`UdpTransport` reads (the biggest tacplan frame is 181 bytes)."""


@runtime_checkable
class Transport(Protocol):
    """A byte link to one device; open when constructed."""

    def send(self, data: bytes) -> None:
        """Send ``data`` (one datagram, or bytes on a stream). Lossy: never blocks long."""
        ...

    def recv(self, timeout_s: float) -> bytes:
        """Bytes that arrived, waiting at most ``timeout_s`` s; ``b""`` when none did."""
        ...

    def close(self) -> None:
        """Release the link; safe to call twice."""
        ...


def parse_address(text: str, where: str = "address") -> tuple[str, int]:
    """``"HOST:PORT"`` as ``(host, port)``; raises TransportError naming ``where``."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host:
        raise TransportError(f"{where} = {text!r}: expected HOST:PORT")
    try:
        p = int(port)
    except ValueError:
        raise TransportError(f"{where} = {text!r}: port {port!r} is not an integer") from None
    if not 0 <= p <= 65535:
        raise TransportError(f"{where} = {text!r}: port must be in 0..65535")
    return host, p


class UdpTransport:
    """One UDP socket bound to ``local`` (port 0 picks a free one).

    ``remote`` fixes the peer; with ``remote=None`` the transport sends to the source of the
    last datagram it received, and drops sends until one came (``peer`` is None until then).
    Counters: ``sent``, ``received``, ``send_errors``.
    """

    def __init__(self, local: tuple[str, int] = ("127.0.0.1", 0),
                 remote: tuple[str, int] | None = None) -> None:
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind(local)
        except OSError as exc:
            raise TransportError(f"cannot bind UDP {local[0]}:{local[1]}: {exc}") from exc
        self._sock.setblocking(False)
        self.remote = remote
        self.peer: tuple[str, int] | None = remote
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self._closed = False

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound ``(host, port)``."""
        host, port = self._sock.getsockname()[:2]
        return host, port

    def _check(self) -> None:
        if self._closed:
            raise TransportError("UDP transport used after close()")

    def send(self, data: bytes) -> None:
        """Send one datagram to the peer (dropped, and counted, when there is none yet)."""
        self._check()
        if self.peer is None:
            self.send_errors += 1
            return
        try:
            self._sock.sendto(data, self.peer)
            self.sent += 1
        except OSError as exc:
            self.send_errors += 1
            log.debug("UDP send to %s failed: %s", self.peer, exc)

    def recv(self, timeout_s: float) -> bytes:
        """One datagram, waiting at most ``timeout_s``; ``b""`` on timeout."""
        self._check()
        try:
            ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return b""
        if not ready:
            return b""
        try:
            data, src = self._sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, ConnectionRefusedError, OSError):
            return b""
        if self.remote is None:
            self.peer = src[:2]
        self.received += 1
        return data

    def close(self) -> None:
        """Close the socket; safe to call twice."""
        if not self._closed:
            self._closed = True
            self._sock.close()


class SerialTransport:
    """A serial line opened through pyserial (``port`` a device path, e.g. a pty's slave).

    Counters: ``sent``, ``received`` (bytes), ``send_errors``.
    """

    def __init__(self, port: str, baud: int = 115200) -> None:
        try:
            import serial  # pyserial: imported here so the rest of tacplan runs without it
        except ImportError as exc:
            raise TransportError("the serial transport needs pyserial: pip install pyserial"
                                 ) from exc
        self._serial_mod = serial
        try:
            self._ser = serial.Serial(port, baudrate=baud, timeout=0, write_timeout=0.05)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise TransportError(f"cannot open serial port {port} at {baud} baud: {exc}"
                                 ) from exc
        self.port = port
        self.baud = baud
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self._closed = False

    def _check(self) -> None:
        if self._closed:
            raise TransportError(f"serial transport {self.port} used after close()")

    def send(self, data: bytes) -> None:
        """Write ``data``; a failed or timed-out write is counted, not raised."""
        self._check()
        try:
            self._ser.write(data)
            self.sent += len(data)
        except (self._serial_mod.SerialException, OSError) as exc:
            self.send_errors += 1
            log.debug("serial write to %s failed: %s", self.port, exc)

    def recv(self, timeout_s: float) -> bytes:
        """The bytes waiting, after waiting at most ``timeout_s`` for the first one."""
        self._check()
        try:
            fd = self._ser.fileno()
            ready, _, _ = select.select([fd], [], [], max(0.0, timeout_s))
            if not ready:
                return b""
            data = self._ser.read(max(1, self._ser.in_waiting))
        except (self._serial_mod.SerialException, OSError, ValueError) as exc:
            log.debug("serial read from %s failed: %s", self.port, exc)
            return b""
        self.received += len(data)
        return bytes(data)

    def close(self) -> None:
        """Close the port; safe to call twice."""
        if not self._closed:
            self._closed = True
            with contextlib.suppress(Exception):
                self._ser.close()


class PtyTransport:
    """The master side of a pseudo-terminal, on its raw file descriptor.

    The slave (``slave_path``) is set raw (no echo, no line discipline) and is the device a
    :class:`SerialTransport` opens. The slave's fd is kept open here so that the pty stays
    valid while the peer opens and closes it. Counters: ``sent``, ``received`` (bytes).
    """

    def __init__(self) -> None:
        try:
            self._master, self._slave = os.openpty()
        except OSError as exc:
            raise TransportError(f"cannot open a pty: {exc}") from exc
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.slave_path = os.ttyname(self._slave)
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self._closed = False

    def _check(self) -> None:
        if self._closed:
            raise TransportError("pty transport used after close()")

    def send(self, data: bytes) -> None:
        """Write ``data`` to the master side (bytes the slave's reader will see)."""
        self._check()
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                self.send_errors += 1
                return
            except OSError as exc:
                self.send_errors += 1
                log.debug("pty write failed: %s", exc)
                return
            self.sent += n
            view = view[n:]

    def recv(self, timeout_s: float) -> bytes:
        """Bytes the slave's writer sent, waiting at most ``timeout_s`` for the first."""
        self._check()
        try:
            ready, _, _ = select.select([self._master], [], [], max(0.0, timeout_s))
            if not ready:
                return b""
            data = os.read(self._master, 4096)
        except (BlockingIOError, OSError):
            return b""
        self.received += len(data)
        return data

    def close(self) -> None:
        """Close both ends; safe to call twice."""
        if not self._closed:
            self._closed = True
            for fd in (self._master, self._slave):
                with contextlib.suppress(OSError):
                    os.close(fd)


def open_pty() -> tuple[PtyTransport, str]:
    """A fresh pty: its master as a transport, and the slave's device path."""
    t = PtyTransport()
    return t, t.slave_path


class _Pipe:
    """One direction of a loopback link: a deque and a condition."""

    def __init__(self) -> None:
        self.items: collections.deque[bytes] = collections.deque()
        self.cond = threading.Condition()


class LoopbackTransport:
    """One end of an in-process link; build both ends with :meth:`pair`.

    Datagram semantics (one ``send`` = one ``recv``). Setting ``cut = True`` on an end
    silently drops everything it sends (a dead radio); thread-safe.
    """

    def __init__(self, tx: _Pipe | None = None, rx: _Pipe | None = None) -> None:
        self._tx = tx if tx is not None else _Pipe()
        self._rx = rx if rx is not None else self._tx
        self.cut = False
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self._closed = False

    @classmethod
    def pair(cls) -> tuple[LoopbackTransport, LoopbackTransport]:
        """Two connected ends: what one sends, the other receives."""
        a_to_b, b_to_a = _Pipe(), _Pipe()
        return cls(a_to_b, b_to_a), cls(b_to_a, a_to_b)

    def _check(self) -> None:
        if self._closed:
            raise TransportError("loopback transport used after close()")

    def send(self, data: bytes) -> None:
        """Queue ``data`` for the other end (dropped while ``cut``)."""
        self._check()
        if self.cut:
            self.send_errors += 1
            return
        with self._tx.cond:
            self._tx.items.append(bytes(data))
            self._tx.cond.notify()
        self.sent += 1

    def recv(self, timeout_s: float) -> bytes:
        """The oldest queued message, waiting at most ``timeout_s``; ``b""`` on timeout."""
        self._check()
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._rx.cond:
            while not self._rx.items:
                left = deadline - time.monotonic()
                if left <= 0:
                    return b""
                self._rx.cond.wait(left)
            data = self._rx.items.popleft()
        self.received += 1
        return data

    def close(self) -> None:
        """Mark this end closed; safe to call twice."""
        self._closed = True


class BleTransport:
    """Notifications from one GATT characteristic, one per :meth:`recv`; writes to another.

    bleak runs on its own asyncio loop in a daemon thread. A supervisor connects, enables
    notifications on ``notify_uuid`` and waits; on a disconnect (or a failed attempt) it
    retries after a back-off that doubles from ``backoff_s[0]`` to at most ``backoff_s[1]``
    seconds, and resets once connected (``reconnects`` counts the retries). Notifications
    arriving while nobody reads are kept up to ``max_queue`` (the oldest dropped, counted in
    ``dropped``). :meth:`send` writes ``data`` without response to ``write_uuid`` (the
    calibration characteristic); without a connection or a ``write_uuid`` it is counted in
    ``send_errors``. ``backend`` is passed to ``bleak.BleakClient`` (tests use a fake Nano).

    Ready when constructed: raises :class:`TransportError` when bleak is not installed or no
    connection is made within ``connect_timeout_s``.
    """

    def __init__(self, address: str, notify_uuid: str, write_uuid: str | None = None,
                 connect_timeout_s: float = 10.0, backoff_s: tuple[float, float] = (0.5, 8.0),
                 max_queue: int = 4096, backend: type | None = None) -> None:
        try:
            import bleak
        except ImportError as exc:
            raise TransportError("the BLE transport needs bleak: pip install 'tacplan[ble]'"
                                 ) from exc
        self._bleak = bleak
        self.address = address
        self.notify_uuid = notify_uuid
        self.write_uuid = write_uuid
        self.backoff_s = backoff_s
        self._backend = backend
        self._items: collections.deque[bytes] = collections.deque()
        self._max_queue = max_queue
        self._cond = threading.Condition()
        self._connected = threading.Event()
        self._client = None
        self.sent = 0
        self.received = 0
        self.send_errors = 0
        self.dropped = 0
        self.reconnects = 0
        self.connects = 0
        self._closed = False
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="ble-" + address,
                                        daemon=True)
        self._thread.start()
        self._closing = asyncio.Event()
        self._task = asyncio.run_coroutine_threadsafe(self._supervise(), self._loop)
        if not self._connected.wait(connect_timeout_s):
            self.close()
            raise TransportError(f"BLE device {address}: no connection within "
                                 f"{connect_timeout_s:g} s")

    @property
    def connected(self) -> bool:
        """True while the device is connected and notifying."""
        return self._connected.is_set()

    def _on_notify(self, _sender: object, data: bytearray) -> None:
        with self._cond:
            if len(self._items) >= self._max_queue:
                self._items.popleft()
                self.dropped += 1
            self._items.append(bytes(data))
            self._cond.notify()

    async def _supervise(self) -> None:
        delay = self.backoff_s[0]
        first = True
        while not self._closing.is_set():
            if not first:
                self.reconnects += 1
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self._closing.wait(), delay)
                delay = min(delay * 2.0, self.backoff_s[1])
                if self._closing.is_set():
                    break
            first = False
            lost = asyncio.Event()
            kw = {} if self._backend is None else {"backend": self._backend}
            client = self._bleak.BleakClient(self.address,
                                             disconnected_callback=lambda _c, e=lost: e.set(), **kw)
            try:
                await client.connect()
                await client.start_notify(self.notify_uuid, self._on_notify)
            except Exception as exc:  # bleak raises many kinds; all mean "retry later"
                log.info("BLE %s: connection failed: %s", self.address, exc)
                with contextlib.suppress(Exception):
                    await client.disconnect()
                continue
            self._client = client
            self.connects += 1
            self._connected.set()
            delay = self.backoff_s[0]
            log.info("BLE %s: connected", self.address)
            waits = [asyncio.ensure_future(lost.wait()),
                     asyncio.ensure_future(self._closing.wait())]
            await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
            for w in waits:
                w.cancel()
            self._connected.clear()
            self._client = None
            with contextlib.suppress(Exception):
                await client.disconnect()
            if not self._closing.is_set():
                log.warning("BLE %s: disconnected, reconnecting", self.address)

    def _check(self) -> None:
        if self._closed:
            raise TransportError(f"BLE transport {self.address} used after close()")

    def send(self, data: bytes) -> None:
        """Write ``data`` (without response) to ``write_uuid``; lossy, never blocks."""
        self._check()
        client = self._client
        if client is None or self.write_uuid is None:
            self.send_errors += 1
            return
        fut = asyncio.run_coroutine_threadsafe(
            client.write_gatt_char(self.write_uuid, bytes(data), response=False), self._loop)

        def done(f: object) -> None:
            if fut.cancelled() or fut.exception() is not None:
                self.send_errors += 1
            else:
                self.sent += 1

        fut.add_done_callback(done)

    def _client_for(self, what: str):  # -> a bleak client
        self._check()
        client = self._client
        if client is None:
            raise TransportError(f"BLE device {self.address}: not connected ({what})")
        return client

    def _await(self, coro: object, what: str, timeout_s: float) -> object:
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)  # type: ignore[arg-type]
        try:
            return fut.result(timeout_s)
        except Exception as exc:  # bleak raises many kinds; a timeout too
            fut.cancel()
            raise TransportError(f"BLE device {self.address}: {what} failed: {exc!r}") from exc

    def read_char(self, uuid: str, timeout_s: float = 5.0) -> bytes:
        """Read a characteristic's value (a GATT read, long reads included); raises
        :class:`TransportError` when not connected, on failure or after ``timeout_s``."""
        what = f"reading {uuid}"
        client = self._client_for(what)
        return bytes(self._await(client.read_gatt_char(uuid), what, timeout_s))  # type: ignore

    def write_char(self, uuid: str, data: bytes, timeout_s: float = 5.0) -> None:
        """Write a characteristic with response (acknowledged, long writes included);
        raises :class:`TransportError` when not connected, on failure or after ``timeout_s``."""
        what = f"writing {uuid}"
        client = self._client_for(what)
        self._await(client.write_gatt_char(uuid, bytes(data), response=True), what, timeout_s)

    def recv(self, timeout_s: float) -> bytes:
        """The oldest notification, waiting at most ``timeout_s``; ``b""`` on timeout."""
        self._check()
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._cond:
            while not self._items:
                left = deadline - time.monotonic()
                if left <= 0:
                    return b""
                self._cond.wait(left)
            data = self._items.popleft()
        self.received += 1
        return data

    def close(self) -> None:
        """Disconnect, stop the loop and its thread; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            self._loop.call_soon_threadsafe(self._closing.set)
            self._task.result(timeout=5.0)
        with contextlib.suppress(Exception):
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()
