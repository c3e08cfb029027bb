"""One exception type for bad input, printed as one line by every entry point."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ID_PATTERN = re.compile(r"^[A-Za-z0-9]+$")
INTERRUPTED = 130  # the shell's status for a process ended by Ctrl-C (128 + SIGINT)


class PanogenError(Exception):
    """Bad input or configuration. The message names the file/key and the fix."""


def check_id(value: object, what: str, where: str | Path) -> str:
    """Validate a scan or viewpoint id before it becomes a path or an HDF5/caption key.

    Ids are joined with "_" into keys such as "{scan}_{viewpoint}", so only letters and
    digits are allowed.
    """
    if not isinstance(value, str) or not ID_PATTERN.match(value):
        raise PanogenError(
            f"{where}: {what} {value!r} is not a valid id (letters and digits only, "
            "because ids are joined with '_' into keys)"
        )
    return value


def error_line(exc: BaseException) -> str | None:
    """The one line for bad input (PanogenError), Ctrl-C, or a file the system refused (an
    unwritable output folder, a full disk); None for anything else, a bug, whose traceback is wanted."""
    if isinstance(exc, PanogenError):
        return f"panogenpp: error: {exc}"
    if isinstance(exc, KeyboardInterrupt):
        return "panogenpp: interrupted; run the same command again to resume (finished work is kept)"
    if isinstance(exc, OSError) and exc.errno is not None and exc.strerror:
        files = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        return (f"panogenpp: error: {files + ': ' if files else ''}{exc.strerror}; "
                "check the path, its permissions and the free disk space, or give another path")
    return None


def exit_status(exc: BaseException) -> int:
    return INTERRUPTED if isinstance(exc, KeyboardInterrupt) else 1


def exit_on_error(main):
    """Run `main()`; an error with an error_line becomes that line on stderr and a non-zero exit status."""
    try:
        return main()
    except (Exception, KeyboardInterrupt) as exc:
        line = error_line(exc)
        if line is None:
            raise
        print(line, file=sys.stderr)
        sys.exit(exit_status(exc))
