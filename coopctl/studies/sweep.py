"""Batches of runs with perturbed true parameters, on all cores.

A sweep is a plan of runs (:class:`SweepPlan`): the points of a grid of values — gains
``K_p``, ``K_f`` (× I), ``Gamma`` (γ I on the coupled base set), the object's true mass
``object_mass`` and the perturbation ``spread`` (:data:`AXES`) — each run ``runs_per_point``
times on perturbed plants; a plain sweep is one point, the scenario's own values.

The plant of a run (:func:`perturbed_plant`): every body of every robot gets its mass, its
centre of mass and its inertia about the centre of mass scaled by independent factors
1 + U(−spread, spread) (a scaled inertia tensor stays a physical one), and the object's mass
and inertia likewise; the robots of one plant are thus no longer identical, which the
adaptive law (one shared parameter set) does not model. The controller — nominal model,
coupled base set, and gains other than the point's — is the scenario's. Draw j of a seed
comes from a random generator of its own, seeded by (seed, j): a run's plant depends on its
seed, its draw and its point only — not on the number of runs, on how runs are grouped or
on where they run — and draw j is the same for every point (common random numbers: the
points of a grid differ by their values, not by their sample of plants).

``run_batch`` and ``run_plan`` run plants in groups: the compiled chunk of the closed loop
is mapped over a group's runs, so one call advances every run of the group by a chunk, and
the rollout driver accumulates per-run metrics from each chunk's records without keeping
them; the groups are shared out to threads (:mod:`coopctl.studies.dask_sweep`: to the processes
of a Dask cluster). A group's result depends on its own runs only. A plan's groups go, in run
order, to a sink as they finish (:mod:`coopctl.studies.run_records` writes them to disk), a
bounded number of groups ahead, so that a sweep of any size runs in the memory of a few groups;
its summary is read back from the sink (:mod:`coopctl.studies.run_statistics`).
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import NamedTuple, Protocol

import numpy as np

from coopctl.sim.closed_loop import CompiledClosedLoop
from coopctl.model.robot import JOINT_PARAMETERS, RobotModel
from coopctl.model_format.inertial import body_parameters
from coopctl.sim.held_loop import HeldLoop
from coopctl.sim.rollout import Rollout, drive
from coopctl.sim.description import ObjectSchedule, Scenario
from coopctl.sim.setup import Setup
from coopctl.sim.simulate import check_model_plant_law, run_metrics, run_monitor
from coopctl.studies.run_statistics import Chunks, Histogram, histograms, statistics

METRICS = ("max_e_o_window", "rms_e_o_window", "max_e_I_after_1s", "max_abs_tau_after_1s")
AXES = ("K_p", "K_f", "Gamma", "object_mass", "spread")

"""What a sweep grid may vary: values of the closed loop's parameter vector, of the object
schedule or of the draw, so that one compiled structure serves every point."""

Point = tuple[tuple[str, float], ...]
"""A grid point: (axis, value) pairs in the order of the grid's axes; () is the scenario."""


def perturbed_parameters(rob: RobotModel, parameters: np.ndarray, rng: np.random.Generator,
                         spread: float) -> np.ndarray:
    """``parameters`` with every body's mass, centre of mass and inertia and every joint's
    armature and friction scaled by its own factor 1 + U(−spread, spread)."""
    out = parameters.copy()
    inertials = rob.inertials(parameters)
    for body, params in rob.body_parameter_names.items():
        inertial = inertials[body]
        k_mass, k_com, k_inertia = 1 + rng.uniform(-spread, spread, 3)
        scaled = type(inertial)(mass=inertial.mass * k_mass,
                                com=tuple(k_com * c for c in inertial.com),
                                inertia=tuple(tuple(k_inertia * x for x in row) for row in inertial.inertia))
        for p, v in zip(params, body_parameters(scaled, params, None, body)):
            out[rob.standard_names.index(f"{body}.{p}")] = v
    for index, name in enumerate(rob.standard_names):       # the joints' armature and friction
        if name.rpartition(".")[2] in JOINT_PARAMETERS:
            out[index] = parameters[index] * (1 + rng.uniform(-spread, spread))
    return out


def at_point(scenario: Scenario, point: Point) -> Scenario:
    """The scenario with a grid point's values: ``K_p``, ``K_f`` as that number × I,
    ``Gamma`` as γ (× I on the coupled base set), ``object_mass`` as the true object mass
    (constant; its inertia stays the scenario's). ``spread`` is the draw's, not the
    scenario's (:func:`perturbed_plant`)."""
    values = dict(point)
    gains = scenario.controller.gains
    if "K_p" in values:
        gains = replace(gains, K_p=values["K_p"] * np.eye(len(gains.K_p)))
    if "K_f" in values:
        gains = replace(gains, K_f=values["K_f"] * np.eye(len(gains.K_f)))
    if "Gamma" in values:
        gains = replace(gains, Gamma=values["Gamma"])
    schedule = scenario.plant.object_true
    if "object_mass" in values:
        schedule = ObjectSchedule(schedule.period, tuple((values["object_mass"], inertia)
                                                         for _, inertia in schedule.values))
    return scenario.with_changes(controller=scenario.controller.with_changes(gains=gains),
                                 plant=scenario.plant.with_changes(object_true=schedule))


@dataclass(frozen=True)
class PlantSpec:
    """One run of a sweep as plain data: its grid point, the perturbation spread, and which
    draw of which seed perturbs it."""

    point: Point
    spread: float
    seed: int
    draw: int


def perturbed_plant(setup: Setup, spec: PlantSpec) -> Scenario:
    """The plant of one run around a set-up scenario's (see the module docstring)."""
    rng = np.random.default_rng([spec.seed, spec.draw])
    scenario = at_point(setup.scenario, spec.point)
    robots = tuple(replace(r, true_parameters=perturbed_parameters(rob, r.true_parameters, rng, spec.spread))
                   for r, rob in zip(scenario.plant.robots, setup.team.robots))
    k_mass, k_inertia = 1 + rng.uniform(-spec.spread, spec.spread, 2)
    schedule = ObjectSchedule(scenario.plant.object_true.period,
                              tuple((v[0] * k_mass, *(x * k_inertia for x in v[1:]))
                                    for v in scenario.plant.object_true.values))   # [m_o, its inertia's entries]
    return scenario.with_changes(plant=scenario.plant.with_changes(robots=robots, object_true=schedule))


def perturbed_scenarios(setup: Setup, n: int, spread: float, seed: int) -> list[Scenario]:
    """Draws 0 … n−1 of ``seed`` around a set-up scenario's plant (see the module
    docstring); deterministic in seed."""
    return [perturbed_plant(setup, PlantSpec((), spread, seed, j)) for j in range(n)]


@dataclass(frozen=True)
class SweepPlan:
    """The runs of a sweep: ``runs_per_point`` draws at each point of ``points``, run
    r = point × runs_per_point + draw. ``points`` is ``((),)`` for a plain sweep."""

    points: tuple[Point, ...]
    runs_per_point: int
    spread: float                  # unless a point sets it
    seed: int

    @property
    def runs(self) -> int:
        return len(self.points) * self.runs_per_point

    @property
    def axes(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.points[0])

    def point_of(self, run: int) -> int:
        return run // self.runs_per_point

    def spec(self, run: int) -> PlantSpec:
        point = self.points[self.point_of(run)]
        return PlantSpec(point, dict(point).get("spread", self.spread), self.seed,
                         run % self.runs_per_point)

    def groups(self, size: int) -> Iterator[range]:
        """Consecutive runs, ``size`` at a time (made as they are asked for)."""
        return (range(i, min(i + size, self.runs)) for i in range(0, self.runs, size))


class GroupResult(NamedTuple):
    """Per-run metrics (NaN where a run did not complete), completion and messages of a group."""

    metrics: dict[str, np.ndarray]
    completed: np.ndarray
    messages: list[str]

    @staticmethod
    def joined(parts: Sequence[GroupResult]) -> GroupResult:
        """The runs of consecutive groups, in run order."""
        return GroupResult({k: np.concatenate([p.metrics[k] for p in parts]) for k in METRICS},
                           np.concatenate([p.completed for p in parts]), [m for p in parts for m in p.messages])

    @staticmethod
    def not_run(runs: int, message: str) -> GroupResult:
        return GroupResult({k: np.full(runs, np.nan) for k in METRICS}, np.zeros(runs, dtype=bool),
                           [message] * runs)


Sink = Callable[[GroupResult], None]
"""Where a batch's groups go, in run order, as they finish (:class:`coopctl.studies.run_records.RunRecords`)."""


class RunTable(Protocol):
    """Per-run values of a batch read back over consecutive runs in chunks, each a column by
    name: the metrics of :data:`METRICS`, and ``completed`` (1.0 or 0.0)."""

    def chunks(self, runs: range) -> Iterable[dict[str, np.ndarray]]: ...


@dataclass(frozen=True)
class Ran:
    """How a batch ran: its runs, their wall time, the workers (threads, or the cluster's
    worker processes) and where, for people."""

    runs: int
    wall_time_s: float
    workers: int
    runner: str

    @property
    def runs_per_second(self) -> float:
        return self.runs / self.wall_time_s


@dataclass
class BatchResult:
    """A batch's runs held in memory (:func:`run_batch`; :meth:`collected` of a plan's)."""

    metrics: dict[str, np.ndarray]        # per run
    completed: np.ndarray                 # per run
    messages: list[str]
    ran: Ran

    @staticmethod
    def collected(run: Callable[[Sink], Ran]) -> BatchResult:
        """The groups that ``run`` hands its sink, joined."""
        parts: list[GroupResult] = []
        ran = run(parts.append)
        runs = GroupResult.joined(parts)
        return BatchResult(runs.metrics, runs.completed, runs.messages, ran)

    def chunks(self, runs: range) -> Iterable[dict[str, np.ndarray]]:
        """:class:`RunTable`'s: one slice."""
        yield {**{k: v[runs.start:runs.stop] for k, v in self.metrics.items()},
               "completed": self.completed[runs.start:runs.stop].astype(np.float64)}


def _run_group(setups: list[Setup], stop: threading.Event | None = None) -> GroupResult:
    """One group of a batch: its runs advance together, chunk by chunk, through the
    compiled rollout and outputs mapped over them (the one rollout driver, keeping no
    records); per-run metrics over every step."""
    first = setups[0]
    n, dt = first.scenario.steps, first.scenario.dt
    if first.held is not None:
        return _run_held_group(setups, stop)
    t = CompiledClosedLoop.time_grid(n, dt)
    schedule = np.stack([su.scenario.plant.object_true.at(t).T for su in setups])
    P = np.column_stack([su.parameters for su in setups])
    s0 = np.column_stack([su.initial_state for su in setups])
    with CompiledClosedLoop(first.structure, P, s0, schedule, n, dt) as source:
        rollout = drive(source, n, dt, run_monitor(first), run_metrics(first, len(setups)), None,
                        stop=stop)
    return _group_result(rollout)


def _group_result(rollout: Rollout) -> GroupResult:
    """The per-run metrics of a rollout (NaN where a run did not complete)."""
    metrics = rollout.metrics.sweep_metrics()
    for values in metrics.values():
        values[~rollout.completed] = np.nan
    return GroupResult(metrics, rollout.completed, rollout.messages)


def _run_held_group(setups: list[Setup], stop: threading.Event | None = None) -> GroupResult:
    """A group of held-loop runs (torque limits, :mod:`coopctl.sim.held_loop`): one after the
    other, each its own compiled rollout, on this thread."""
    parts = []
    for su in setups:
        layout = su.held.output_layout
        with HeldLoop(su, su.held, pipeline=False) as source:
            rollout = drive(source, su.scenario.steps, su.scenario.dt, run_monitor(su), run_metrics(su, 1, layout),
                            None, stop=stop)
        parts.append(_group_result(rollout))
    return GroupResult.joined(parts)


def run_specs(setup: Setup, specs: Sequence[PlantSpec], stop: threading.Event | None = None) -> GroupResult:
    """One group of runs given as plain data (what a worker of a cluster is sent)."""
    return _run_group([setup.for_plant(perturbed_plant(setup, spec)) for spec in specs], stop)


GROUP = 16
"""Runs advanced together by one compiled call: small enough that a chunk's states and
outputs (runs × 500 records × ~100 numbers) stay in cache, large enough that the Python
work per call is negligible."""


AHEAD = 4
"""Groups submitted per thread beyond the one awaited: enough to keep every thread busy while
the oldest group finishes, few enough that memory does not grow with the number of groups."""


def run_groups(groups: Iterable[tuple[int, Callable[[], GroupResult]]], threads: int,
               stop: threading.Event | None, progress: Callable[[int], None] | None, sink: Sink) -> Ran:
    """Run (size, group) pairs on ``threads`` threads (the compiled calls release Python's
    lock), handing each group's result to ``sink`` in the groups' order; at most
    :data:`AHEAD` × ``threads`` groups are under way or waiting, so a batch of any size runs
    in the memory of a few groups. A group not started when ``stop`` is set is not run."""
    def run(size: int, compute: Callable[[], GroupResult]) -> GroupResult:
        if stop is not None and stop.is_set():
            return GroupResult.not_run(size, "interrupted before it started")
        result = compute()
        if progress is not None:
            progress(size)
        return result

    start, runs = time.perf_counter(), 0

    def hand_on(part: GroupResult) -> None:
        nonlocal runs
        sink(part)
        runs += len(part.completed)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: deque = deque()
        try:
            for size, compute in groups:
                if stop is not None and stop.is_set():          # the rest is not run: no thread needed
                    while pending:
                        hand_on(pending.popleft().result())
                    hand_on(GroupResult.not_run(size, "interrupted before it started"))
                    continue
                pending.append(pool.submit(run, size, compute))
                if len(pending) >= AHEAD * threads:
                    hand_on(pending.popleft().result())
            while pending:
                hand_on(pending.popleft().result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise
    return Ran(runs, time.perf_counter() - start, threads, f"{threads} thread{'s' if threads > 1 else ''}")


def run_batch(setup: Setup, plants: list[Scenario], threads: int = 2,
              stop: threading.Event | None = None, group: int = GROUP,
              progress: Callable[[int], None] | None = None) -> BatchResult:
    """Run plants of one set-up scenario (:func:`perturbed_scenarios`: values changed only)
    in groups of ``group`` runs, the groups shared out to ``threads`` threads; per-run
    metrics. Each group's result depends on its runs only, so the result is the same for
    any number of threads. Setting ``stop`` ends the runs under way as interrupted and
    starts no further group; ``progress(k)`` is told of each k runs done."""
    check_model_plant_law(setup.scenario)
    setups = [setup.for_plant(plant) for plant in plants]
    chunks = [setups[i:i + group] for i in range(0, len(setups), group)]
    return BatchResult.collected(lambda sink: run_groups([(len(c), lambda c=c: _run_group(c, stop)) for c in chunks],
                                                         threads, stop, progress, sink))


def run_plan(setup: Setup, plan: SweepPlan, threads: int = 2, stop: threading.Event | None = None,
             group: int = GROUP, progress: Callable[[int], None] | None = None, *, sink: Sink) -> Ran:
    """:func:`run_batch` of a plan's runs, each group's plants made on its thread, the groups'
    results handed to ``sink`` in run order and not kept (:func:`run_groups`)."""
    check_model_plant_law(setup.scenario)
    return run_groups(((len(runs), lambda runs=runs: run_specs(setup, [plan.spec(r) for r in runs], stop))
                       for runs in plan.groups(group)), threads, stop, progress, sink)


def _number(value: float) -> str:
    return f"{value:.12g}"


def table_header(plan: SweepPlan | None = None) -> str:
    """The header line of the sweep's CSV table; for a grid, with a run's point, its draw and
    the point's values."""
    axes = plan.axes if plan is not None else ()
    grid = "point,plant," + "".join(f"{a}," for a in axes) if axes else ""
    return f"run,{grid}completed," + ",".join(METRICS) + ",message\n"


def table_rows(part: GroupResult, first: int, plan: SweepPlan | None = None) -> Iterator[str]:
    """The rows of the sweep's CSV table of consecutive runs from run ``first``, one at a time."""
    axes = plan.axes if plan is not None else ()
    columns = [part.metrics[k].tolist() for k in METRICS]         # Python floats: formatted alike, faster
    for j, ok in enumerate(part.completed.tolist()):
        i = first + j
        values = ",".join("" if math.isnan(column[j]) else f"{column[j]:.6g}" for column in columns)
        where = ""
        if axes:
            spec = plan.spec(i)
            where = f"{plan.point_of(i)},{spec.draw}," + "".join(f"{_number(v)}," for _, v in spec.point)
        yield f"{i},{where}{int(ok)},{values},\"{part.messages[j]}\"\n"


def sweep_table(result: BatchResult, plan: SweepPlan | None = None) -> str:
    """The sweep's CSV table of a batch held in memory, as one text."""
    return table_header(plan) + "".join(table_rows(GroupResult(result.metrics, result.completed, result.messages),
                                                   0, plan))


def runs_values(table: RunTable, column: str, runs: Sequence[range]) -> Chunks:
    """A pass over one column of some ranges of runs of ``table``."""
    return lambda: (chunk[column] for r in runs for chunk in table.chunks(r))


def completed_runs(table: RunTable, runs: Sequence[range]) -> int:
    """How many of the runs completed."""
    return int(sum(chunk.sum() for chunk in runs_values(table, "completed", runs)()))


def sweep_summary(table: RunTable, ran: Ran, scenario: Scenario, plan: SweepPlan) -> dict:
    every = [range(plan.runs)]
    return {"scenario": scenario.name, "runs": plan.runs,
            "completed": completed_runs(table, every), "spread": plan.spread, "seed": plan.seed,
            "adaptive": scenario.controller.adaptive, "window_s": list(scenario.window),
            "runner": ran.runner, "workers": ran.workers, "wall_time_s": ran.wall_time_s,
            "runs_per_second": ran.runs_per_second,
            "metrics": {k: statistics(runs_values(table, k, every)) for k in METRICS}}


def sweep_histograms(table: RunTable, runs: int) -> dict[str, Histogram | None]:
    """Per metric, the histogram of its finite values over the first ``runs`` runs."""
    return histograms(lambda: table.chunks(range(runs)), METRICS)
