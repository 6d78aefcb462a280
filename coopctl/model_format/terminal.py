"""Standard output and error that never cost a result.

What a command prints is a report of what it wrote, so printing must not stop it: text the
terminal's encoding cannot show (an ASCII locale, ``PYTHONIOENCODING=latin-1``) is replaced
(``?``), and a stream that cannot be written — a closed pipe (``| head -1``), a full device —
is given up for the rest of the command (once, with a notice on stderr unless stderr itself is
the lost one or the reader just closed the pipe), while the command goes on and exits with the
status of what it did.
"""
from __future__ import annotations

import errno
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


class _Guarded:
    """A text stream whose failures to write end its output instead of the command."""

    def __init__(self, stream, name: str):
        self._stream, self._name = stream, name
        self.lost: OSError | None = None

    def _give_up(self, error: OSError) -> None:
        self.lost = error
        try:                             # later flushes, the interpreter's last one included, succeed
            fd = self._stream.fileno()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, fd)
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass
        if self._name == "stdout" and error.errno != errno.EPIPE:
            try:
                sys.stderr.write(f"coopctl: standard output cannot be written ({error.strerror or error}); "
                                 "the results are written all the same\n")
            except (OSError, ValueError):
                pass

    def write(self, text: str) -> int:
        if self.lost is None:
            try:
                return self._stream.write(text)
            except OSError as error:
                self._give_up(error)
            except ValueError:           # closed
                self.lost = OSError(errno.EBADF, "closed")
        return len(text)

    def flush(self) -> None:
        if self.lost is None:
            try:
                self._stream.flush()
            except OSError as error:
                self._give_up(error)
            except ValueError:
                self.lost = OSError(errno.EBADF, "closed")

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextmanager
def guarded_streams() -> Iterator[None]:
    """``sys.stdout`` and ``sys.stderr`` guarded (see the module docstring) while the block runs."""
    saved = sys.stdout, sys.stderr
    for stream in saved:
        try:
            stream.reconfigure(errors="replace")
        except (AttributeError, ValueError, OSError):
            pass                         # not a text file of the system's (a test's capture)
    sys.stdout, sys.stderr = _Guarded(saved[0], "stdout"), _Guarded(saved[1], "stderr")
    try:
        yield
    finally:
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        sys.stdout, sys.stderr = saved
