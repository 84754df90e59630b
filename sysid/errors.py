"""Error classes of sysid: every error a user can cause is one of these."""
from __future__ import annotations

__all__ = ['BagError', 'ConfigError', 'DimensionError', 'IdentificationError', 'SysidError']


class SysidError(Exception):
    """Base of all errors that a user's input can cause; carries one message."""


class ConfigError(SysidError, ValueError):
    """A parameter or matrix is invalid; the message names it and says how to fix it."""


class DimensionError(ConfigError):
    """A matrix or vector has the wrong shape."""


class BagError(SysidError):
    """A bag cannot be read, or lacks what was asked for."""


class IdentificationError(SysidError):
    """The data cannot support the requested identification."""
