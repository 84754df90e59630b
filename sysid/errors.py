"""
Error classes of sysid, by meaning: every error a user can cause is one of these.

- :class:`ConfigError`: a parameter, option or matrix is invalid (``ValueError`` too).
- :class:`DimensionError`: a matrix, vector or array has the wrong shape.
- :class:`DataError`: recorded data cannot be used: unreadable bags, missing topics,
  too few samples, data that cannot support an identification; :class:`DataFileError`
  for LVM, TDMS, CSV and MAT files.
- :class:`OutputError`: a result cannot be written (params file, plot, bag).

Each carries one message that names what is wrong and how to fix it.
"""
from __future__ import annotations

__all__ = ['BagError', 'ConfigError', 'DataError', 'DataFileError', 'DimensionError',
           'IdentificationError', 'OutputError', 'SysidError']


class SysidError(Exception):
    """Base of all errors that a user's input can cause; carries one message."""


class ConfigError(SysidError, ValueError):
    """A parameter or matrix is invalid; the message names it and says how to fix it."""


class DimensionError(ConfigError):
    """A matrix or vector has the wrong shape."""


class DataError(SysidError):
    """Recorded data cannot be used as it is; the message says what is wrong with it."""


class BagError(DataError):
    """A bag cannot be read, or lacks what was asked for."""


class DataFileError(DataError):
    """A data file (LVM, TDMS, CSV, MAT) cannot be read, or lacks what was asked for."""


class IdentificationError(DataError):
    """The data cannot support the requested identification."""


class OutputError(SysidError):
    """A result (params file, plot, bag) cannot be written where it was asked for."""
