"""coil's expected failures: bad input, damaged or changed files.

Every expected failure is a :class:`CoilError` (a ``ValueError``, so code that caught
``ValueError`` before still does). The ``coil`` command turns one into a single line on stderr and
exit status 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import importlib


class CoilError(ValueError):
    """An expected failure; the message names the file, setting or option and what is allowed."""


class ConfigError(CoilError):
    """A setting or command-line option has a value that is not allowed."""


class IntegrityError(CoilError):
    """A file coil wrote no longer matches the checksum recorded when it was written."""


class RunDirectoryError(CoilError):
    """A run directory is missing, already used, or not what the command expects."""


class MissingDependencyError(CoilError):
    """An optional part of coil needs a package that is not installed (the message says how to
    install it)."""


#: The longest value an error message quotes (a 100 MB setting must not become a 100 MB line).
QUOTE_LIMIT = 80


def quote(value: object, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters, saying how long it was, so an error line
    stays readable whatever the user passed."""
    if isinstance(value, str) and len(value) > limit:  # no repr of a 100 MB string
        return f"{value[:limit]!r}… ({len(value):,} characters)"
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text):,} characters)"


def require_module(module: str, command: str, pip: str) -> object:
    """Import ``module`` for ``command``; a missing package is a one-line
    :class:`MissingDependencyError` naming what to ``pip install``."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        if exc.name is None or exc.name.split(".")[0] != top:
            raise  # the package is there but broken inside: not a missing extra
        raise MissingDependencyError(
            f"{command} needs the package {top!r}, which is not installed; install it with: "
            f"pip install {pip}"
        ) from None


def one_line(exc: BaseException, limit: int = 160) -> str:
    """``exc`` as ``Type: message`` on one line (whitespace folded, at most ``limit`` characters
    of message; ``Type`` alone when it has none), for error messages that quote the library error
    they translate."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:limit]}" if text else type(exc).__name__
