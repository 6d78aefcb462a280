"""Worker processes that draw figures while the command computes.

A command that will draw figures starts the pool first: its workers are forked at once
(when the parent has imported little) and each imports matplotlib straight away, on the
other core, while the parent loads, sets up and simulates; the parent itself never imports
matplotlib. The figures of a run are then drawn by the workers in parallel
(:mod:`coopctl.plots` jobs: a function name and plain arrays). Workers ignore Ctrl-C (the
parent decides what an interrupt means) and end with the pool.
"""
from __future__ import annotations

import multiprocessing
import signal
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

WORKERS = 2


def _start_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import coopctl.plots  # noqa: F401  (matplotlib, in the worker, while the parent computes)


def _draw(job) -> Path:
    from coopctl.plots import draw

    return draw(job)


class FigurePool:
    """``with FigurePool() as pool: pool.draw(jobs)``."""

    def __init__(self, workers: int = WORKERS):
        self._executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                                             initializer=_start_worker)
        self._warming = [self._executor.submit(int) for _ in range(workers)]     # start them now

    def draw(self, jobs: list) -> list[Path]:
        """Draw the jobs on the workers; their paths, in the jobs' order."""
        return list(self._executor.map(_draw, jobs))

    def close(self) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
