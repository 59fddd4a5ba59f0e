"""Exceptions raised by imagehead.

Every error imagehead raises on purpose derives from :class:`ImageheadError`, so
an embedding application can catch them all in one place. :class:`InputError`
means the caller gave something wrong (a file, a value, an option); the command
line turns it into one line on stderr and exit status 2.
"""

__all__ = ["ImageheadError", "InputError", "MissingDependencyError"]


class ImageheadError(Exception):
    """Root of every exception imagehead raises deliberately."""


class InputError(ImageheadError, ValueError):
    """Malformed or unusable input: a bad file, value or option.

    The message names the file, the field, the offending value and, where one
    exists, the fix.
    """


class MissingDependencyError(ImageheadError, RuntimeError):
    """An optional program or package that a requested feature needs is missing.

    The message names what to install.
    """
