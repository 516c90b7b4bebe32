"""CRC-16/XMODEM and CRC-8/SMBUS: catalogue check values, the shared vectors, chaining."""

from __future__ import annotations

import binascii
from pathlib import Path

import pytest

from tacplan.hardware.crc import CRC8_SMBUS_CHECK, CRC16_XMODEM_CHECK, crc8_smbus, crc16_xmodem

VECTORS = Path(__file__).parent / "vectors" / "crc.txt"


def _rows() -> list[tuple[str, bytes, int]]:
    rows = []
    for line in VECTORS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            algo, data, crc = line.split()
            rows.append((algo, b"" if data == "-" else bytes.fromhex(data), int(crc, 16)))
    return rows


def test_catalogue_check_values():
    assert crc16_xmodem(b"123456789") == CRC16_XMODEM_CHECK == 0x31C3
    assert crc8_smbus(b"123456789") == CRC8_SMBUS_CHECK == 0xF4


@pytest.mark.parametrize(("algo", "data", "crc"), _rows())
def test_shared_vectors(algo, data, crc):
    fn = {"crc16_xmodem": crc16_xmodem, "crc8_smbus": crc8_smbus}[algo]
    assert fn(data) == crc


def test_crc16_is_binascii_crc_hqx_from_zero():
    data = bytes(range(256)) * 3
    assert crc16_xmodem(data) == binascii.crc_hqx(data, 0)


@pytest.mark.parametrize("fn", [crc16_xmodem, crc8_smbus])
def test_chaining_equals_one_pass(fn):
    data = b"tacplan touches the world"
    assert fn(data[10:], fn(data[:10])) == fn(data)


def test_crc8_bitwise_reference():
    """The table-driven CRC-8 equals a plain bit-by-bit implementation."""

    def slow(data: bytes) -> int:
        crc = 0
        for b in data:
            crc ^= b
            for _ in range(8):
                crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        return crc

    for n in range(40):
        data = bytes((i * 37 + n) & 0xFF for i in range(n))
        assert crc8_smbus(data) == slow(data)
