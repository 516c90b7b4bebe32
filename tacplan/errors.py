"""The one exception tree of tacplan.

Library code raises these; only the stack (and the CLI's top level, for user errors)
catches them. Every message names the file, field or value at fault.
"""

from __future__ import annotations


class TacplanError(Exception):
    """Raised for any error tacplan itself detects (the root of the tree)."""


class ConfigError(TacplanError):
    """Raised when a TOML config file is unreadable, has an unknown key or an invalid value."""


class InputError(TacplanError):
    """Raised when a user-supplied data file or argument is malformed."""


class MapFormatError(InputError):
    """Raised when a contact-map or ROS map file is corrupt, truncated or of a wrong version."""


class ContactCsvError(InputError):
    """Raised when a contact CSV lacks a column or holds a non-numeric or non-finite value."""


class GeometryError(TacplanError):
    """Raised when a geometric argument is degenerate (empty polygon, non-finite pose)."""


class FrameError(TacplanError):
    """Raised when a wire frame cannot be encoded (a field out of range for its encoding)."""


class TransportError(TacplanError):
    """Raised when a transport cannot be opened, or is used after it was closed."""
