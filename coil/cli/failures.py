"""How ``coil`` reports a failure: an expected one (bad input, a damaged file, a full disk) as one
line on stderr and status 2, anything else as a bug, with its traceback, and status 1."""

from __future__ import annotations

import sys
import traceback

from coil.errors import CoilError, one_line

#: The longest error line (a message quoting a huge value is cut in its middle).
MAX_LINE = 1000


def fit_line(text: str) -> str:
    """``text`` with whitespace folded, cut in its middle to at most :data:`MAX_LINE`."""
    size = len(text)
    if size > 4 * MAX_LINE:  # never fold a 100 MB message whole
        text = text[: 2 * MAX_LINE] + " " + text[-MAX_LINE:]
    line = " ".join(text.split())
    if len(line) > MAX_LINE:
        line = f"{line[: MAX_LINE - 200]} …[a message of {size:,} characters, cut]… {line[-150:]}"
    return line


def expected_failure(exc: BaseException) -> bool:
    """Failures of input and environment (reported in one line), as opposed to bugs."""
    if isinstance(exc, CoilError | ValueError | FileNotFoundError | FileExistsError):
        return True
    if isinstance(exc, OSError):  # permissions, full disk, not a directory, ...
        return True
    return isinstance(exc, KeyError)


def error_text(exc: BaseException) -> str:
    """An expected failure as the line says it: its message without the exception's type (a
    ``KeyError`` names the missing key, an ``OSError`` has no ``[Errno N]``), fitted to a line."""
    if isinstance(exc, KeyError) and len(exc.args) == 1:
        text = f"missing key {exc.args[0]!r}"
    elif isinstance(exc, OSError) and exc.strerror:  # no "[Errno 28]" prefix
        name = exc.filename
        text = f"{name}: {exc.strerror}" if name and str(name) not in exc.strerror else exc.strerror
    else:
        text = str(exc)
    return fit_line(text) or type(exc).__name__


def report_failure(command: str, exc: Exception, debug: bool) -> int:
    """Print ``exc`` as ``command`` failing and return the exit status; ``debug`` adds the
    traceback of an expected failure (a bug always shows it)."""
    if not expected_failure(exc):
        traceback.print_exc()
        print(
            f"{command}: internal error (a bug in coil, please report it with the traceback "
            f"above): {one_line(exc, limit=MAX_LINE)}",
            file=sys.stderr,
        )
        return 1
    if debug:
        traceback.print_exc()
    print(f"{command}: error: {error_text(exc)}", file=sys.stderr)
    return 2
