"""The small exception family of dempref.

Every error a user can cause derives from :class:`DemprefError`; errors about
bad input also derive from :class:`ValueError`, so ``except ValueError`` keeps
working for callers who do not know dempref.
"""

from __future__ import annotations


class DemprefError(Exception):
    """Base class of every error raised on purpose by dempref."""


class InputError(DemprefError, ValueError):
    """An argument, array or file does not have the shape or values expected."""


class InputTypeError(InputError, TypeError):
    """An argument is of the wrong kind (a string for a number, a dict for a spec); also a
    :class:`TypeError`."""


class OutputError(DemprefError, OSError):
    """A result could not be written: the disk is full or read-only, or permission is
    missing. The file it was to replace is left as it was."""


class DependencyNotInstalled(DemprefError, ImportError):
    """An optional dependency is missing; the message names the extra to install."""

    def __init__(self, package: str, extra: str) -> None:
        super().__init__(
            f'{package} is not installed; install it with: pip install "dempref[{extra}]"'
        )
        self.package = package
        self.extra = extra
