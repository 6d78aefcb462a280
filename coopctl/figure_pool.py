"""A figure server: the figures of a command drawn in parallel, while the command computes.

A command that will draw figures starts the server first: one process, forked at once
(when the parent has imported little), that imports matplotlib, draws a warm-up figure and
makes the stacked figures it will reuse — all on the other core while the parent loads,
sets up and simulates; the parent itself never imports matplotlib. When the figures of a
run are ready to be drawn (:mod:`coopctl.figure_jobs`: a function name and plain arrays
each), the server forks helpers of itself, which inherit everything it has imported and
made, splits the jobs among them and itself by their cost, and answers when all are
written. The server and its helpers ignore Ctrl-C: the parent decides what an interrupt
means, and the server ends with the pool.
"""
from __future__ import annotations

import io
import multiprocessing
import os
import signal
import traceback
from pathlib import Path

WORKERS = 2


def _cost(job) -> int:
    """A figure's drawing cost, roughly in panels."""
    function, args = job
    return len(args[2]) if function == "stacked" else 4


def _shares(jobs: list, workers: int) -> list[list[int]]:
    """The jobs' indices split into ``workers`` shares of about equal cost."""
    shares: list[list[int]] = [[] for _ in range(workers)]
    load = [0] * workers
    for index in sorted(range(len(jobs)), key=lambda i: -_cost(jobs[i])):
        lightest = load.index(min(load))
        shares[lightest].append(index)
        load[lightest] += _cost(jobs[index])
    return shares


def _draw_all(jobs: list, workers: int) -> list[Path]:
    """Draw the jobs: each share but the first in a forked helper, the first here; the
    files' paths in the jobs' order (each helper answers with its paths, one per line)."""
    from coopctl.plots import draw

    paths: list[Path | None] = [None] * len(jobs)
    shares = _shares(jobs, workers)
    helpers = []
    for share in shares[1:]:
        if not share:
            continue
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:                                   # the helper
            os.close(read)
            try:
                answer = "\n".join(str(draw(jobs[index])) for index in share)
                os.write(write, b"ok\n" + answer.encode())
            except BaseException:
                os.write(write, traceback.format_exc(limit=3).encode()[-2000:])
            finally:
                os._exit(0)
        os.close(write)
        helpers.append((pid, read, share))
    failures = []
    try:
        for index in shares[0]:
            paths[index] = draw(jobs[index])
    except Exception:
        failures.append(traceback.format_exc(limit=3))
    for pid, read, share in helpers:
        with os.fdopen(read, "rb") as answer:
            lines = answer.read().decode(errors="replace").split("\n")
        os.waitpid(pid, 0)
        if lines[0] != "ok":
            failures.append("\n".join(lines) or "a helper ended without an answer")
            continue
        for index, path in zip(share, lines[1:]):
            paths[index] = Path(path)
    if failures:
        raise RuntimeError(failures[0].strip().splitlines()[-1])
    return paths


def _serve(connection, workers: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from coopctl.plots import warm_up_steps

    for step in warm_up_steps(io.BytesIO()):           # only while the parent computes: once
        if connection.poll():                          # jobs wait, warming up costs more than
            break                                      # it saves
        step()
    while True:
        jobs = connection.recv()
        if jobs is None:
            return
        try:
            connection.send((True, _draw_all(jobs, workers)))
        except Exception as error:                     # reported to the parent, which raises
            connection.send((False, f"{type(error).__name__}: {error}"))


class FigurePool:
    """``with FigurePool() as pool: pool.draw(jobs)``."""

    def __init__(self, workers: int = WORKERS):
        context = multiprocessing.get_context("fork")
        self._connection, theirs = context.Pipe()
        self._server = context.Process(target=_serve, args=(theirs, workers), daemon=True)
        self._server.start()
        theirs.close()

    def draw(self, jobs: list) -> list[Path]:
        """Draw the jobs; their paths, in the jobs' order."""
        self._connection.send(jobs)
        ok, answer = self._connection.recv()
        if not ok:
            raise RuntimeError(f"drawing the figures failed: {answer}")
        return answer

    def close(self) -> None:
        try:
            self._connection.send(None)
        except OSError:
            pass
        self._server.join(timeout=10)
        if self._server.is_alive():
            self._server.terminate()
            self._server.join()

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
