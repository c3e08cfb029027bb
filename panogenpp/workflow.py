"""Glue for workflow_scripts/: logging to the rule's log file and one-line errors."""

from __future__ import annotations

import sys

from .errors import PanogenError


def run(snakemake, main) -> None:
    """Run main() with stdout/stderr in the rule's log; a PanogenError ends it with one line,
    written to the log and to the terminal, and a non-zero exit status."""
    terminal = sys.stderr
    log = open(snakemake.log[0], "w") if snakemake.log else None
    if log:
        sys.stdout = sys.stderr = log
    try:
        main()
    except PanogenError as exc:
        line = f"panogenpp: error: {exc}"
        print(line, file=sys.stderr)
        if log:
            print(line, file=terminal)
        sys.exit(1)
    finally:
        if log:
            sys.stdout, sys.stderr = sys.__stdout__, terminal
            log.close()
