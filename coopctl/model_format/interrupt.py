"""Signals that stop a command as Ctrl-C does: SIGINT, SIGTERM (what ``timeout`` and batch
schedulers send) and SIGHUP (a closed terminal).

Outside a rollout (which stops itself after its current chunk and keeps its results, see
:func:`coopctl.sim.rollout.sigint_stops`) each raises :class:`Interrupted` in the main thread,
so that what is being written is cleaned up (``finally`` blocks, a compiler child killed by
:mod:`subprocess`) and the command exits with 128 + the signal's number.
"""
from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


class Interrupted(KeyboardInterrupt):
    """A command stopped by ``signal`` (its number)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signal = signum


def exit_status(error: BaseException | int | None) -> int:
    """The exit status of a command stopped by a signal (an :class:`Interrupted`, a plain
    KeyboardInterrupt — Ctrl-C — or a signal number): 128 + the signal's number."""
    signum = error if isinstance(error, int) else getattr(error, "signal", signal.SIGINT)
    return 128 + int(signum)


def _raise(signum, frame) -> None:
    raise Interrupted(signum)


@contextmanager
def signals_interrupt(signals: tuple[int, ...] = tuple(s for s in STOP_SIGNALS if s != signal.SIGINT)
                      ) -> Iterator[None]:
    """``signals`` (by default SIGTERM and SIGHUP: SIGINT raises Python's KeyboardInterrupt
    already) raise :class:`Interrupted` while the block runs, whatever handled them before;
    outside the main thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _raise) for signum in signals}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
