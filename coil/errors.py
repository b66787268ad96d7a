"""coil's expected failures: bad input, damaged or changed files.

Every expected failure is a :class:`CoilError` (a ``ValueError``, so code that caught
``ValueError`` before still does). The ``coil`` command turns one into a single line on stderr and
exit status 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class CoilError(ValueError):
    """An expected failure; the message names the file, setting or option and what is allowed."""


class ConfigError(CoilError):
    """A setting or command-line option has a value that is not allowed."""


class IntegrityError(CoilError):
    """A file coil wrote no longer matches the checksum recorded when it was written."""


class RunDirectoryError(CoilError):
    """A run directory is missing, already used, or not what the command expects."""
