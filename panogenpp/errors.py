"""One exception type for bad input, printed as one line by every entry point."""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import threading
from contextlib import contextmanager
from pathlib import Path

from .io import library_bars_on_terminal_only

ID_PATTERN = re.compile(r"^[A-Za-z0-9]+$")
INTERRUPTED = 130  # the shell's status for a process ended by Ctrl-C (128 + SIGINT)
INTERRUPT_GRACE_S = 5  # how long Ctrl-C waits for the usual KeyboardInterrupt before ending the process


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


def rebuild_command(*outputs: str | Path) -> str:
    """The command that rebuilds spoilt outputs of rules. Snakemake does not rerun a job whose
    output exists and is newer than its inputs, so a plain rerun would stop at the same file."""
    return f"snakemake --cores 2 -f {' '.join(map(str, outputs))} (your --configfile after it)"


def read_json(path: str | Path, fix: str):
    """The JSON value in file `path`, or one PanogenError line naming the file, what is wrong with it
    (missing, unreadable or not UTF-8, not valid JSON) and `fix`, what to run or do about it."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PanogenError(f"{path}: file not found; check the path or {fix}") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = str(exc).replace("\n", " ")
        raise PanogenError(f"{path}: cannot be read ({reason}); {fix}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise PanogenError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno}); "
                           f"{fix}") from None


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


@contextmanager
def prompt_interrupt(*streams):
    """Ctrl-C ends the process within INTERRUPT_GRACE_S seconds, also inside one long native call.

    Python raises KeyboardInterrupt only between bytecodes, so a denoising step of a real-size UNet
    on a CPU (minutes) would run to its end first. The signal's byte also reaches a pipe
    (signal.set_wakeup_fd) that a watcher thread reads: if the main thread has not left this block
    within the grace time (the usual way: KeyboardInterrupt, temporaries removed, the one line),
    the watcher writes the one line to `streams` and ends the process with the same status. That is
    safe because every output is written under a temporary name and renamed into place; the rerun
    removes the stale temporaries and resumes."""
    if threading.current_thread() is not threading.main_thread():  # set_wakeup_fd is the main thread's
        yield
        return
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    previous = signal.set_wakeup_fd(write_end)
    left = threading.Event()

    def watch():
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})  # delivered here, it could not interrupt a sleep
        with open(read_end, "rb", buffering=0) as pipe:
            while data := pipe.read(64):  # b"" once the write end is closed
                if signal.SIGINT in data and not left.wait(INTERRUPT_GRACE_S):
                    sys.stdout.flush()  # what the job printed so far stays in its log
                    for stream in streams:
                        print(error_line(KeyboardInterrupt()), file=stream, flush=True)
                    os._exit(INTERRUPTED)

    watcher = threading.Thread(target=watch, name="prompt_interrupt", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        left.set()
        signal.set_wakeup_fd(previous)
        os.close(write_end)
        watcher.join()


def exit_status(exc: BaseException) -> int:
    return INTERRUPTED if isinstance(exc, KeyboardInterrupt) else 1


def exit_on_error(main):
    """Run `main()`; an error with an error_line becomes that line on stderr and a non-zero exit status."""
    library_bars_on_terminal_only()
    try:
        with prompt_interrupt(sys.stderr):
            return main()
    except (Exception, KeyboardInterrupt) as exc:
        line = error_line(exc)
        if line is None:
            raise
        print(line, file=sys.stderr)
        sys.exit(exit_status(exc))
