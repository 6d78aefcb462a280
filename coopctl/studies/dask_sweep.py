"""Sweeps on a dask.distributed cluster: the groups of a sweep plan as tasks.

``--dask local`` starts a cluster of worker processes on this machine — one thread each,
scheduler and workers listening on 127.0.0.1 only, no dashboard — and shuts it down when
the sweep ends; ``--dask tcp://HOST:PORT`` sends the tasks to a scheduler the user runs, and
its workers run them.

A task carries plain data: the scenario (scattered to the workers once) and the
:class:`~coopctl.studies.sweep.PlantSpec` of each run of one group. A worker process sets a
scenario up once — models loaded, inverse kinematics, the compiled closed loop loaded from
its cache folder or compiled into it (``COOPCTL_CACHE`` or the user cache; processes on one
host share it) — and keeps it for the tasks that follow. Results come back as they finish
and are handed on in run order, so ``sweep.csv`` is the same bytes as on threads.
Workers must run the same coopctl and casadi and see the scenario's robot models at the
same paths with the same content; this is checked before any task is sent.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import logging
import os
import pickle
import re
import signal
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from coopctl.model_format.errors import CoopctlError, InputError
from coopctl.model_format.manifest import MANIFEST, sha256
from coopctl.sim.description import Scenario
from coopctl.sim.setup import Setup, setup
from coopctl.sim.simulate import check_model_plant_law
from coopctl.studies.sweep import AHEAD, GROUP, GroupResult, PlantSpec, Ran, Sink, SweepPlan, run_specs

LOCAL = "local"
ADDRESS = re.compile(r"(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):(\d{1,5})")
CONNECT_TIMEOUT_S = 10.0
"""How long to try reaching a scheduler, and to wait for it to have a worker."""
POLL_S = 0.05
"""How often the client looks for finished groups and for Ctrl-C."""
KEPT_SETUPS = 4
"""Set-up scenarios a worker process keeps (a long-lived cluster serves many sweeps)."""
WORKER_MMAP_THRESHOLD = 32 << 20
"""glibc's mmap threshold for the local workers (its largest automatic value). Dask's nanny
sets MALLOC_TRIM_THRESHOLD_ for its workers, which freezes the threshold at 128 KiB: each
chunk's arrays (megabytes) would then be fresh pages from the kernel every time, measured
≈ 10 ms of system time per 10 s run (13 %); above it they are reused from the heap."""
DASK_HINT = "dask.distributed is not installed: `pip install 'coopctl[dask]'`"


def dask_address(text: str) -> str:
    """``local`` or a scheduler address ``tcp://HOST:PORT`` (``tls://`` likewise)."""
    match = ADDRESS.fullmatch(text)
    if text != LOCAL and not (match and 0 < int(match.group(3)) < 65536):
        raise ValueError(f"expected `local` or a scheduler address tcp://HOST:PORT, got {text!r}")
    return text


def _distributed():
    try:
        import distributed
    except ModuleNotFoundError as error:
        if not (error.name or "").startswith(("distributed", "dask")):
            raise
        raise CoopctlError(f"cannot run on Dask: {DASK_HINT}") from None
    return distributed


def _cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@contextmanager
def _ignoring_interrupts() -> Iterator[None]:
    """SIGINT ignored while the block runs (in the main thread): processes started meanwhile
    inherit that and keep it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def dask_client(address: str, workers: int | None = None) -> Iterator[tuple[object, str]]:
    """A client of a local cluster of ``workers`` processes (default: one per core) or of
    the scheduler at ``address``, and a description of where the runs go."""
    distributed = _distributed()
    import dask

    if address == LOCAL:
        n = workers or _cores()
        with (tempfile.TemporaryDirectory(prefix="coopctl-dask-") as scratch,
              dask.config.set({"temporary-directory": scratch,          # the scheduler's scratch too
                               "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_":
                                   WORKER_MMAP_THRESHOLD})):
            with _ignoring_interrupts():       # so a terminal's Ctrl-C reaches this process only
                cluster = distributed.LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                    dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    local_directory=scratch, silence_logs=logging.ERROR)
            with cluster, distributed.Client(cluster) as client:
                yield client, f"a local Dask cluster of {n} worker process{'es' if n > 1 else ''}"
        return
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as error:
        raise InputError("option --dask", None, f"cannot reach a Dask scheduler at {address} within "
                                                f"{CONNECT_TIMEOUT_S:g} s ({error})") from None
    with client:
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise InputError("option --dask", None, f"the Dask scheduler at {address} has no workers "
                                                    f"(waited {CONNECT_TIMEOUT_S:g} s)") from None
        yield client, f"the Dask cluster at {address}"


def _model_digests(models: Sequence[str]) -> dict[str, str | None]:
    """SHA-256 of each model folder's manifest (None where it is missing)."""
    out = {}
    for folder in models:
        try:
            out[folder] = sha256(Path(folder) / MANIFEST)
        except OSError:
            out[folder] = None
    return out


def _environment(models: Sequence[str]) -> dict:
    """What a worker must share with the client for the same results."""
    def version(name: str) -> str | None:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return None
    return {"coopctl": version("coopctl"), "casadi": version("casadi"), "models": _model_digests(models)}


def _check_workers(client, scenario: Scenario) -> dict:
    """Refuse a cluster whose workers would not compute what this process computes; this
    process's environment (:func:`_environment`)."""
    models = sorted({str(robot.model) for robot in scenario.controller.robots})
    mine = _environment(models)
    for worker, theirs in sorted(client.run(_environment, models).items()):
        for name in ("coopctl", "casadi"):
            if theirs[name] != mine[name]:
                raise InputError("option --dask", None, f"worker {worker} runs {name} {theirs[name]}, "
                                                        f"this process {mine[name]}")
        for folder, digest in theirs["models"].items():
            if digest != mine["models"][folder]:
                state = "does not have" if digest is None else "has another version of"
                raise InputError("option --dask", None, f"worker {worker} {state} the robot model "
                                                        f"{folder}; the workers need the scenario's "
                                                        "models at the same paths")
    return mine


def _setup_key(scenario: Scenario, digests: dict[str, str | None]) -> str:
    """Names a scenario and its models' content (``digests``, as :func:`_model_digests`),
    for the workers' kept set-ups."""
    return hashlib.sha256(pickle.dumps((scenario, sorted(digests.items())))).hexdigest()


_SETUPS: dict[str, Setup] = {}
_SETUPS_LOCK = threading.Lock()


def _worker_setup(scenario: Scenario, key: str) -> Setup:
    """The worker process's set-up of ``scenario``, made on its first task."""
    with _SETUPS_LOCK:
        if key not in _SETUPS:
            while len(_SETUPS) >= KEPT_SETUPS:
                _SETUPS.pop(next(iter(_SETUPS)))
            _SETUPS[key] = setup(scenario)
        return _SETUPS[key]


def _run_on_worker(scenario: Scenario, key: str, specs: list[PlantSpec]) -> GroupResult:
    """A task: one group of runs on a worker."""
    return run_specs(_worker_setup(scenario, key), specs)


def _result(future, runs: int) -> GroupResult:
    """A finished task's group; a task the cluster lost (a worker died) is its runs, failed."""
    try:
        return future.result()
    except CoopctlError:
        raise
    except Exception as error:                     # the cluster's, not a run's
        reason = " ".join(f"{type(error).__name__}: {error}".replace('"', "'").split())
        return GroupResult.not_run(runs, f"failed on the cluster: {reason}")


def run_plan_on_cluster(client, setup: Setup, plan: SweepPlan, stop: threading.Event | None = None,
                        group: int = GROUP, progress: Callable[[int], None] | None = None,
                        runner: str = "a Dask cluster", *, sink: Sink) -> Ran:
    """:func:`coopctl.studies.sweep.run_plan` on the workers of a Dask cluster, one task per group
    of ``group`` runs, at most :data:`~coopctl.studies.sweep.AHEAD` per worker sent ahead of the
    oldest unfinished one (so memory does not grow with the plan); the groups go to ``sink`` in
    run order. Setting ``stop`` cancels the groups not finished (their runs count as
    interrupted, as do those never sent)."""
    distributed = _distributed()
    check_model_plant_law(setup.scenario)
    environment = _check_workers(client, setup.scenario)
    stop = stop or threading.Event()
    start, runs = time.perf_counter(), 0
    scenario = client.scatter(setup.scenario, broadcast=True, hash=False)
    key = _setup_key(setup.scenario, environment["models"])
    workers = len(client.scheduler_info()["workers"])
    pending: deque = deque()                                   # (its runs, its task), oldest first

    def hand_on(part: GroupResult) -> None:
        nonlocal runs
        sink(part)
        runs += len(part.completed)

    def oldest() -> GroupResult:
        """The oldest group's result once it finished, or its runs interrupted on ``stop``."""
        size, future = pending.popleft()
        while not future.done() and not stop.is_set():
            try:
                distributed.wait([future], timeout=POLL_S)
            except Exception:          # timed out, or the task was lost: its status says which
                pass
        if future.done():
            if progress is not None:
                progress(size)
            return _result(future, size)
        client.cancel([future])
        return GroupResult.not_run(size, "interrupted: cancelled before it finished")

    try:
        for runs_of_group in plan.groups(group):
            if stop.is_set():
                while pending:
                    hand_on(oldest())
                hand_on(GroupResult.not_run(len(runs_of_group), "interrupted: cancelled before it finished"))
                continue
            pending.append((len(runs_of_group), client.submit(_run_on_worker, scenario, key,
                                                              [plan.spec(r) for r in runs_of_group], pure=False)))
            if len(pending) >= AHEAD * max(workers, 1):
                hand_on(oldest())
        while pending:
            hand_on(oldest())
    finally:
        left = [future for _, future in pending if not future.done()]
        if left:
            client.cancel(left)
    return Ran(runs, time.perf_counter() - start, workers, runner)
