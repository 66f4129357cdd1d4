"""User-facing errors. The CLI prints these without a traceback; everything else is a bug."""

from __future__ import annotations


class UVMSError(Exception):
    """Base of every error caused by user input (a file, an option, a state)."""


class ConfigError(UVMSError, ValueError):
    """A preset, scenario or parameter file is invalid.

    The message always names the file, the field, what was expected and what was found.
    """

    def __init__(self, source: str, field: str, expected: str, actual: object):
        self.source, self.field, self.expected, self.actual = source, field, expected, actual
        super().__init__(f"{source}: field '{field}': expected {expected}, got {actual!r}")


class StateError(UVMSError, ValueError):
    """A state the model cannot represent (for example pitch = +-90 deg, where J_k is singular)."""
