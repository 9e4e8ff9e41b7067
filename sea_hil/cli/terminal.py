"""Terminal output every verb shares: a status line that redraws only on a terminal.

On a TTY the status is one line redrawn in place; into a pipe or a file (``make run | tee``,
CI logs) it is a plain line every :data:`PLAIN_STATUS_INTERVAL` s, never carriage returns or
escape codes.  Lines stay within :data:`COLUMNS` columns.
"""

from __future__ import annotations

import os
import sys
import textwrap
import threading
import time
from collections.abc import Callable
from typing import TextIO

#: terminal lines are kept within this many columns
COLUMNS = 79
#: without a terminal (a pipe, a file) the status is a plain line this often (s)
PLAIN_STATUS_INTERVAL = 5.0


class StatusLine:
    """A live status line on ``stream`` and whole lines printed around it (thread-safe)."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.tty = self.stream.isatty()
        self._next_plain = 0.0
        self._drawn = False  # a redrawn line is open
        self._lock = threading.Lock()

    def update(self, text: str) -> None:
        """The current status: redrawn on a terminal (cut to its width), else printed whole (wrapped)
        every few seconds."""
        with self._lock:
            if self.tty:
                self.stream.write("\r" + text[:COLUMNS].ljust(COLUMNS))
                self._drawn = True
            elif time.monotonic() >= self._next_plain:  # whole, wrapped: a log file keeps all of it
                self._next_plain = time.monotonic() + PLAIN_STATUS_INTERVAL
                self.stream.write("\n".join(textwrap.wrap(text, COLUMNS, subsequent_indent="    ",
                                                           break_on_hyphens=False) or [""]) + "\n")
            self.stream.flush()

    def print(self, text: str) -> None:
        """A whole line (an event, a report) above the status line, wrapped at :data:`COLUMNS`."""
        lines = textwrap.wrap(text, COLUMNS, subsequent_indent="    ", break_on_hyphens=False) or [""]
        with self._lock:
            if self._drawn:  # replace the status line; the next update draws it again below
                self.stream.write("\r" + " " * COLUMNS + "\r")
                self._drawn = False
            self.stream.write("\n".join(lines) + "\n")
            self.stream.flush()

    def end(self) -> None:
        """Close a redrawn line (call once the status stops)."""
        with self._lock:
            if self._drawn:
                self.stream.write("\n")
                self.stream.flush()
                self._drawn = False


def wrapped_printer(indent: str = "    ", stream: TextIO | None = None) -> Callable[[str], None]:
    """``say(text)``: print ``text`` wrapped at :data:`COLUMNS` (no word or path is broken)."""

    def say(text: str) -> None:
        lines = textwrap.wrap(text, COLUMNS, subsequent_indent=indent, break_long_words=False,
                              break_on_hyphens=False) or [""]
        print("\n".join(lines), file=stream if stream is not None else sys.stdout)

    return say


def silence_stdout() -> None:
    """The reader of stdout went away (``| head``): send the rest, and the final flush, nowhere."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    finally:
        os.close(devnull)


def print_out(text: str) -> bool:
    """Print ``text`` to stdout; False (quietly, no traceback) when the reader closed the pipe."""
    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        silence_stdout()
        return False
    return True
