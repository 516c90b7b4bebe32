"""The two cyclic redundancy checks used on tacplan's wires.

- **CRC-16/XMODEM** (poly 0x1021, init 0x0000, no reflection, xorout 0x0000; check value of
  ``b"123456789"`` = 0x31C3). The VESC UART protocol uses it over the payload, and the Pi-ESP32
  control frames over ``version..payload``. It is exactly :func:`binascii.crc_hqx` with a zero
  start value.
- **CRC-8/SMBUS** (poly 0x07, init 0x00, no reflection, xorout 0x00; check value 0xF4). The
  tactile samples from the Nano 33 BLE carry it over their first 11 bytes.

The C twins live in ``firmware/tacplan_frames.h`` (``tp_crc16_xmodem``, ``tp_crc8_smbus``); the
tests check both against the same vectors.
"""

from __future__ import annotations

import binascii

CRC16_XMODEM_CHECK = 0x31C3
"""CRC-16/XMODEM of ``b"123456789"`` (the catalogue's check value)."""

CRC8_SMBUS_CHECK = 0xF4
"""CRC-8/SMBUS of ``b"123456789"`` (the catalogue's check value)."""


def _crc8_table(poly: int) -> bytes:
    table = bytearray(256)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ poly) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[i] = c
    return bytes(table)


_CRC8_SMBUS_TABLE = _crc8_table(0x07)


def crc16_xmodem(data: bytes | bytearray | memoryview, init: int = 0) -> int:
    """CRC-16/XMODEM of ``data`` as an int in [0, 0xFFFF]; ``init`` chains a running CRC."""
    return binascii.crc_hqx(data, init)


def crc8_smbus(data: bytes | bytearray | memoryview, init: int = 0) -> int:
    """CRC-8/SMBUS of ``data`` as an int in [0, 0xFF]; ``init`` chains a running CRC."""
    crc = init & 0xFF
    table = _CRC8_SMBUS_TABLE
    for b in bytes(data):
        crc = table[crc ^ b]
    return crc
