"""Glue for workflow_scripts/: logging to the rule's log file and one-line errors."""

from __future__ import annotations

import sys
import traceback

from .errors import error_line, exit_status, prompt_interrupt
from .io import library_bars_on_terminal_only, remove_stale_temps


def run(snakemake, main) -> None:
    """Run main() with stdout/stderr in the rule's log. Every error ends it with a non-zero exit
    status and is written to the log before the log is closed (on a cluster the log is what a user
    is pointed to): bad input, Ctrl-C and file-system errors as their one line, also on the
    terminal; anything else (a bug) with its traceback in the log and one line on the terminal."""
    terminal, out = sys.stderr, sys.stdout
    log = open(snakemake.log[0], "w") if snakemake.log else None
    if log:
        sys.stdout = sys.stderr = log
    library_bars_on_terminal_only()  # a rule's log is never a terminal
    try:
        # a rerun after a kill: the killed job's half-written temporaries go, not only its outputs
        remove_stale_temps(getattr(snakemake, "output", []))
        with prompt_interrupt(*([log, terminal] if log else [terminal])):
            main()
    except (Exception, KeyboardInterrupt) as exc:
        line = error_line(exc)
        if line is None:
            traceback.print_exc()
            why = " ".join(str(exc).split())[:300]
            line = (f"panogenpp: error: unexpected {type(exc).__name__}: {why}"
                    + (f" (traceback in {snakemake.log[0]})" if log else ""))
        print(line, file=sys.stderr)
        if log:
            print(line, file=terminal)
        sys.exit(exit_status(exc))
    finally:
        if log:
            sys.stdout, sys.stderr = out, terminal
            log.close()
