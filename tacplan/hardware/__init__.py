"""Eleven's hardware layer: wire codecs, transports, the driver and its safety.

Pure codecs (no I/O):

- :mod:`tacplan.hardware.crc` — CRC-16/XMODEM and CRC-8/SMBUS;
- :mod:`tacplan.hardware.vesc` — the VESC UART protocol (commands, telemetry, stream parser);
- :mod:`tacplan.hardware.tactile_codec` — the Nano 33 BLE's tactile notifications, calibration,
  loss counting and device-to-host clock mapping;
- :mod:`tacplan.hardware.control_codec` — the Pi <-> ESP32 control frames (COBS, CRC-16);
- ``firmware/tacplan_frames.h`` — the same codecs as one portable C header for the sketches.

I/O and the robot:

- :mod:`tacplan.hardware.transports` — UDP, serial, pty, loopback (and BLE with the ``ble``
  extra): the only module doing I/O;
- :mod:`tacplan.hardware.watchdog` — input watchdogs that latch toward stop;
- :mod:`tacplan.hardware.wiring` — the TOML wiring file (devices, transports, calibration);
- :mod:`tacplan.hardware.eleven` — the Eleven driver (the :class:`tacplan.types.Robot`
  protocol, failing toward stop at every layer).

Layering: this package imports only the ground floor (``tacplan.types``, ``errors``,
``config``, ``atomic``, ``logs``), the standard library and numpy; the simulator's SIL
endpoint (:mod:`tacplan.sim.endpoint`) sits above it.
"""
