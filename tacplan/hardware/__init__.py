"""Eleven's hardware layer. This part holds the pure wire codecs (no I/O):

- :mod:`tacplan.hardware.crc` — CRC-16/XMODEM and CRC-8/SMBUS;
- :mod:`tacplan.hardware.vesc` — the VESC UART protocol (commands, telemetry, stream parser);
- :mod:`tacplan.hardware.tactile_codec` — the Nano 33 BLE's tactile notifications, calibration,
  loss counting and device-to-host clock mapping;
- :mod:`tacplan.hardware.control_codec` — the Pi <-> ESP32 control frames (COBS, CRC-16);
- ``firmware/tacplan_frames.h`` — the same codecs as one portable C header for the sketches.

Layering: this package imports only ``tacplan.types``, ``tacplan.errors``, ``tacplan.config``,
the standard library and numpy.
"""
