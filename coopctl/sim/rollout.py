"""The one rollout driver: chunks of records → monitoring, metrics, kept records, progress,
interruption, partial results. It serves single runs and batches of runs alike.

A *chunk source* produces the records of consecutive chunks of steps — for each run the
state at t_k = k·dt and the outputs evaluated there. The driver checks every record
(:class:`~coopctl.sim.monitor.Monitor`), accumulates the metrics over every step
(:class:`~coopctl.sim.metrics.RunMetrics`), keeps every N-th record of the first run (and the
last one) when asked to record, reports progress, and stops a run at its first bad record
with everything before it kept. Setting the stop event (Ctrl-C, see :func:`sigint_stops`)
ends every run after the current chunk, as an interruption.
"""
from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from coopctl.model_format.interrupt import STOP_SIGNALS, Interrupted
from coopctl.sim.metrics import RunMetrics
from coopctl.sim.monitor import Monitor


class ChunkSource(Protocol):
    """Records of ``runs`` runs, chunk by chunk."""

    runs: int
    chunk: int
    widths: tuple[int, int]        # entries of a state and of an output record

    def records(self, begin: int) -> tuple[np.ndarray, np.ndarray]:
        """(states, outputs), each runs × chunk × entries, of records begin … begin+chunk−1
        (called for begin = 0, chunk, 2·chunk, … in order; records past the run's end may
        hold anything finite)."""


@dataclass
class Rollout:
    """What the driver returns: the kept records of the first run and, per run, whether it
    completed and why it stopped."""

    index: np.ndarray              # step number of each kept record
    states: np.ndarray             # kept records × state entries
    outputs: np.ndarray            # kept records × output entries
    metrics: RunMetrics
    completed: np.ndarray          # per run
    messages: list[str]            # per run: "completed" or why it stopped
    interrupted: bool
    wall_time_s: float
    stop_latency_s: float | None = None    # from the stop request to the end of the rollout


def kept_records(steps: int, record_every: int) -> int:
    """How many records a run of ``steps`` steps keeps: every N-th of the steps + 1 records,
    and the last."""
    return steps // record_every + 1 + (steps % record_every != 0)


class _Kept:
    """The kept records of run 0 in arrays allocated once for all of them (``capacity`` rows:
    a run's kept records and its last good one), so that keeping them costs their size and no
    copy at the end — what the memory check before a run counts on."""

    def __init__(self, capacity: int, widths: tuple[int, int]):
        self.index = np.empty(capacity, dtype=int)
        self.states = np.empty((capacity, widths[0]))
        self.outputs = np.empty((capacity, widths[1]))
        self.count = 0

    def add(self, index: np.ndarray, states: np.ndarray, outputs: np.ndarray) -> None:
        end = self.count + len(index)
        self.index[self.count:end], self.states[self.count:end], self.outputs[self.count:end] = index, states, outputs
        self.count = end

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.index[:self.count], self.states[:self.count], self.outputs[:self.count]


def drive(source: ChunkSource, steps: int, dt: float, monitor: Monitor, metrics: RunMetrics,
          record_every: int | None = 1,
          progress: Callable[[float, float], None] | None = None,
          stop: threading.Event | None = None) -> Rollout:
    """Run ``source`` over records 0 … steps (t_k = k·dt); ``record_every`` None keeps no
    records (batches), N keeps every N-th record of run 0 and its last good one."""
    runs, chunk = source.runs, source.chunk
    n_records = steps + 1
    kept = _Kept(kept_records(steps, record_every) + 1 if record_every is not None else 0, source.widths)
    stop_at = np.full(runs, n_records)              # the records before it count
    messages = ["completed"] * runs
    last_good: list[tuple[np.ndarray, np.ndarray] | None] = [None] * runs
    interrupted = False
    total = steps * dt
    start = time.perf_counter()
    for begin in range(0, n_records, chunk):
        states, outputs = source.records(begin)
        count = min(chunk, n_records - begin)
        states, outputs = states[:, :count], outputs[:, :count]
        index = begin + np.arange(count)
        t = index * dt
        for run, problem in enumerate(monitor.first_problems(states, outputs)):
            if problem is None or stop_at[run] < n_records:
                continue
            k, cause = problem
            stop_at[run] = begin + k
            at_start = begin + k == 0
            state, output = ((states[run, k], outputs[run, k]) if at_start else
                             (states[run, k - 1], outputs[run, k - 1]) if k else last_good[run])
            messages[run] = (f"stopped at t = {t[k]:.4f} s: {cause}; "
                             f"{monitor.diagnosis(state, output, at_start)}")
        valid = index[None, :] < stop_at[:, None]
        metrics.add(t, states, outputs, valid)
        counted = valid.sum(axis=1)
        for run in np.flatnonzero(counted):
            last_good[run] = (states[run, counted[run] - 1].copy(), outputs[run, counted[run] - 1].copy())
        if record_every is not None:
            keep = valid[0] & ((index % record_every == 0) | (index == n_records - 1))
            kept.add(index[keep], states[0, keep], outputs[0, keep])
        done = begin + count
        if progress is not None:
            progress(min(done - 1, steps) * dt, total)
        if (stop_at < n_records).all():
            break
        if stop is not None and stop.is_set() and done < n_records:
            running = stop_at == n_records
            stop_at[running] = done
            for run in np.flatnonzero(running):
                messages[run] = f"interrupted at t = {(done - 1) * dt:.4f} s"
            interrupted = True
            break
    wall = time.perf_counter() - start
    requested = getattr(stop, "requested_at", None)
    latency = time.perf_counter() - requested if interrupted and requested is not None else None
    if record_every is not None:
        last = stop_at[0] - 1
        if last >= 0 and (kept.count == 0 or kept.index[kept.count - 1] != last) and last_good[0] is not None:
            kept.add(np.array([last]), last_good[0][0][None], last_good[0][1][None])
    index, states, outputs = kept.arrays()
    return Rollout(index=index, states=states, outputs=outputs, metrics=metrics,
                   completed=stop_at == n_records, messages=messages, interrupted=interrupted,
                   wall_time_s=wall, stop_latency_s=latency)


@contextmanager
def sigint_stops() -> Iterator[threading.Event]:
    """An event set by the first Ctrl-C (SIGINT), SIGTERM or SIGHUP while the block runs, so
    that a rollout stops after its current chunk and keeps what it computed; the event's
    ``signal`` is the signal's number. A second signal interrupts at once. Outside the main
    thread (where signals cannot be caught) the event is never set by a signal."""
    event = threading.Event()
    event.requested_at = None                # when the stop was asked for (perf_counter)
    event.signal = None
    if threading.current_thread() is not threading.main_thread():
        yield event
        return

    def handler(signum, frame):
        if event.is_set():
            raise Interrupted(signum)
        event.requested_at = time.perf_counter()
        event.signal = signum
        event.set()

    previous = {signum: signal.signal(signum, handler) for signum in STOP_SIGNALS}
    try:
        yield event
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
