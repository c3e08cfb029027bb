"""One exception type for bad input, printed as one line by every entry point."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ID_PATTERN = re.compile(r"^[A-Za-z0-9]+$")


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


def exit_on_error(main):
    """Run `main()`; a PanogenError becomes one line on stderr and exit status 1."""
    try:
        return main()
    except PanogenError as exc:
        print(f"panogenpp: error: {exc}", file=sys.stderr)
        sys.exit(1)
