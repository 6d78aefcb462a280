"""A figure server: the figures of a command drawn in parallel, while the command computes.

A command that will draw figures starts the server first: one process, forked at once
(when the parent has imported little), that imports matplotlib on the other core while the
parent loads, sets up and simulates and, if the parent is still computing then, draws a
warm-up figure and makes the stacked figures it will reuse; the parent itself never imports
matplotlib. When the figures of a
run are ready to be drawn (:mod:`coopctl.figure_jobs`: a function name and plain arrays
each), the server forks helpers of itself, which inherit everything it has imported and
made, splits the jobs among them and itself by their cost, and answers when all are
written. The server and its helpers ignore Ctrl-C: the parent decides what an interrupt
means, and the server ends with the pool.
"""
from __future__ import annotations

import gc
import io
import multiprocessing
import os
import signal
import traceback
from pathlib import Path

WORKERS = 2
STACKED_FIRST_MS = 85
"""What the first stacked figure of a number of panels costs a process beyond the later
ones (its axes made, its texts laid out), in ms on this project's machine, as the costs
below: only their ratios matter."""
COST_MS = {"tracking_error": 60, "top_view": 65, "lateral_slip": 50, "grasp_wrenches": 110}
"""Drawing costs of figures made afresh; ``stacked`` costs 12 ms a panel + 5, estimates
(one line and one name each) 40 + 4 a line, others 65."""


def _cost(job) -> float:
    """A figure's drawing cost when its kind is already warm in the process (ms, roughly)."""
    function, args = job
    if function == "stacked":
        return 12.0 * len(args[2]) + 5.0
    if function == "parameter_estimates":
        return 40.0 + 4.0 * len(args[2])
    return COST_MS.get(function, 65.0)


def _shares(jobs: list, workers: int) -> list[list[int]]:
    """The jobs' indices split into ``workers`` shares of about equal cost. Stacked figures
    of one number of panels go to one share as a bundle (its first costs the process
    ``STACKED_FIRST_MS`` more), split into equal parts only where a bundle alone would cost
    more than a share should; then the bundles and the other figures, the costliest first,
    each to the share that has the least so far."""
    groups: dict[object, list[int]] = {}
    for index, (function, args) in enumerate(jobs):
        groups.setdefault(("stacked", len(args[2])) if function == "stacked" else index, []).append(index)

    def cost(indices: list[int]) -> float:
        first = STACKED_FIRST_MS if jobs[indices[0]][0] == "stacked" else 0.0
        return first + sum(_cost(jobs[i]) for i in indices)

    fair = sum(cost(g) for g in groups.values()) / workers
    bundles = []
    for indices in groups.values():
        parts = 1
        while parts < len(indices) and cost(indices[:-(-len(indices) // parts)]) > fair:
            parts += 1
        size = -(-len(indices) // parts)
        bundles += [indices[k:k + size] for k in range(0, len(indices), size)]
    shares: list[list[int]] = [[] for _ in range(workers)]
    load = [0.0] * workers
    for bundle in sorted(bundles, key=lambda b: -cost(b)):
        lightest = load.index(min(load))
        shares[lightest] += bundle
        load[lightest] += cost(bundle)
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
        gc.freeze()                # the collector would touch, so copy, every page inherited
        pid = os.fork()
        if pid == 0:                                   # the helper
            gc.disable()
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

    try:
        for step in warm_up_steps(io.BytesIO()):       # only while the parent computes: once
            if connection.poll():                      # jobs wait, warming up costs more than
                break                                  # it saves
            step()
    except Exception:                                  # drawing the jobs will say what fails
        pass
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
        gc.freeze()       # no collection in either process touches, so copies, the pages they share
        self._server.start()
        theirs.close()

    def draw(self, jobs: list) -> list[Path]:
        """Draw the jobs; their paths, in the jobs' order."""
        try:
            self._connection.send(jobs)
            ok, answer = self._connection.recv()
        except (OSError, EOFError) as error:
            raise RuntimeError(f"the figure server ended ({type(error).__name__}, exit code "
                               f"{self._server.exitcode})") from None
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
