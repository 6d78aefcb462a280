"""Simulate a set-up scenario on the model plant: the compiled closed loop
(:mod:`coopctl.sim.closed_loop`) through the one rollout driver (:mod:`coopctl.sim.rollout`).
"""
from __future__ import annotations

import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from coopctl.sim.closed_loop import ClosedLoopStructure, CompiledClosedLoop
from coopctl.sim.held_loop import HeldLoop
from coopctl.symbolic.layout import Layout
from coopctl.sim.metrics import RunMetrics, Windows
from coopctl.model_format.errors import LOGGER, InputError, notice
from coopctl.model_format.memory import USABLE, available_memory, resident_memory
from coopctl.sim.monitor import Monitor
from coopctl.sim.rollout import Rollout, drive, kept_records
from coopctl.sim.description import Scenario
from coopctl.sim.setup import Setup
from coopctl.sim.setup import setup as prepare


MODEL_PLANT = {"plant": "model", "force": "model"}
"""The model plant: the coupled model, its internal-force loop closed exactly (MODEL §5)."""


RK4_RATE_LIMIT = 2.0
"""λ·dt up to which the model plant's RK4 step follows a decaying mode of rate λ (RK4 is
stable on the negative real axis up to 2.79)."""


def check_model_plant_law(scenario: Scenario) -> None:
    """Refuse integral-law settings with modes faster than the model plant's RK4 step at dt
    can follow: the estimator's (rate below 1/τ_e), its filter's (1/T_e) and the integral
    loop's (the eigenvalues of (I + K_fp)⁻¹ K_fi)."""
    law, dt = scenario.controller.force_law, scenario.dt
    if law.law != "integral":
        return
    rates = [("controller.K_fi", float(np.abs(np.linalg.eigvals(np.linalg.solve(np.eye(len(law.K_fp)) + law.K_fp,
                                                                             law.K_fi))).max()))]
    if law.estimator:
        rates.append(("controller.estimator_time", 1 / law.estimator_time))
        if law.estimator_filter > 0:
            rates.append(("controller.estimator_filter", 1 / law.estimator_filter))
    for key, rate in rates:
        if rate * dt > RK4_RATE_LIMIT:
            raise InputError(scenario.source, key,
                             f"a mode of the integral force law decays at {rate:.4g} 1/s, too fast for the "
                             f"model plant's RK4 step at dt = {dt:g} s (rate · dt = {rate * dt:.3g} > "
                             f"{RK4_RATE_LIMIT:g}): make it slower or dt shorter")


def run_monitor(setup: Setup) -> Monitor:
    """The stop checks of a set-up scenario (MODEL §1, §3, §6a, §11)."""
    return Monitor(setup.scenario.monitor, setup.structure.state_layout, setup.structure.output_layout,
                   setup.team.robots)


def run_metrics(setup: Setup, runs: int, outputs: Layout | None = None) -> RunMetrics:
    """The metrics of ``runs`` runs whose output records have the layout ``outputs`` (default
    the model plant's)."""
    sc = setup.scenario
    return RunMetrics(runs, Windows(sc.duration, sc.window), setup.structure.state_layout,
                      outputs or setup.structure.output_layout, sc.m)


@dataclass
class RunResult:
    """A run's kept records (every ``record_every``-th step from t = 0, and the last good
    one) and its metrics over every step."""

    setup: Setup
    t: np.ndarray
    states: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    schedule: np.ndarray
    metrics: dict[str, object]
    completed: bool
    interrupted: bool
    message: str
    wall_time_s: float
    record_every: int = 1
    stop_latency_s: float | None = None
    plant: Mapping[str, object] = field(default_factory=lambda: dict(MODEL_PLANT))
    """What closed the loop, for the summary: ``plant`` and ``force`` (where the controller's
    λ_I came from), and whatever else that plant reports."""

    @classmethod
    def of_rollout(cls, setup: Setup, rollout: Rollout, outputs: Layout,
                   schedule: Callable[[np.ndarray], np.ndarray], record_every: int,
                   plant: Mapping[str, object] | None = None) -> RunResult:
        """The run of one rollout (:func:`coopctl.sim.rollout.drive`, run 0) whose outputs have
        the layout ``outputs``; ``schedule(index)`` gives the true object at kept records."""
        index = rollout.index
        return cls(setup=setup, t=index * setup.scenario.dt,
                   states=setup.structure.state_layout.unpack(rollout.states),
                   outputs=outputs.unpack(rollout.outputs), schedule=schedule(index),
                   metrics=rollout.metrics.summary(0), completed=bool(rollout.completed[0]),
                   interrupted=rollout.interrupted, message=rollout.messages[0],
                   wall_time_s=rollout.wall_time_s, record_every=record_every,
                   stop_latency_s=rollout.stop_latency_s, plant=plant or dict(MODEL_PLANT))

    @property
    def scenario(self) -> Scenario:
        return self.setup.scenario

    @property
    def structure(self) -> ClosedLoopStructure:
        return self.setup.structure


WRITE_ALLOWANCE = 100 * 2**20
"""Bytes that writing a run's results and drawing its figures take beyond its records (the
figures draw a bounded number of points per line, coopctl.report.figures; measured: 65 MB
for the paper scenario's, tests/test_memory.py)."""


def run_memory(structure: ClosedLoopStructure, records: int) -> int:
    """Bytes a run of ``records`` kept records adds to the process at its peak: the records
    (states, outputs, their index, time and object), the blocks the results unpack into new
    arrays, and :data:`WRITE_ALLOWANCE`."""
    states, outputs = structure.state_layout, structure.output_layout
    numbers = states.size + outputs.size + 3 + states.unpacked_copies() + outputs.unpacked_copies()
    return records * 8 * numbers + WRITE_ALLOWANCE


def check_record_memory(scenario: Scenario, structure: ClosedLoopStructure, record_every: int) -> None:
    """Refuse a run whose peak memory (:func:`run_memory` beyond what the process holds now)
    would not fit in :data:`USABLE` of the memory available, and say when its records take
    more than a gigabyte."""
    records = kept_records(scenario.steps, record_every)
    size = run_memory(structure, records)
    budget = int(USABLE * available_memory())
    LOGGER.debug("memory: the run adds up to %.4g MiB to the %.4g MiB the process holds (peak %.4g MiB)",
                 size / 2**20, resident_memory() / 2**20, (size + resident_memory()) / 2**20)
    suggestion = max(2, int(np.ceil(size / max(budget // 4, 1))) * record_every)
    if size > budget:
        raise InputError(scenario.source, "duration",
                         f"the records of this run ({records:,} records of "
                         f"{structure.state_layout.size + structure.output_layout.size} numbers), with their "
                         f"copies and the results written, would take {size / 2**30:.3g} GiB, more than "
                         f"{USABLE:.0%} of the memory available ({budget / USABLE / 2**30:.3g} GiB); keep fewer "
                         f"with --record-every N (e.g. --record-every {suggestion}) or shorten the run")
    if size > 1 << 30:
        notice(f"the records of this run take {size / 2**30:.3g} GiB of memory; "
               f"--record-every {max(2, 10 * record_every)} keeps a tenth of them")


def simulate(scenario: Scenario | Setup, progress: Callable[[float, float], None] | None = None,
             threads: int = 2, record_every: int = 1,
             stop: threading.Event | None = None) -> RunResult:
    """Run a scenario's closed loop (set up first unless given a :class:`Setup`) with the
    compiled rollout, chunk by chunk (see :mod:`coopctl.sim.rollout`): record k holds the state
    at t_k = k·dt and the outputs there; every ``record_every``-th record is kept (and the last
    good one), the metrics count every step. With two threads the outputs of a chunk overlap
    the next chunk's rollout."""
    setup = scenario if isinstance(scenario, Setup) else prepare(scenario)
    scenario, structure = setup.scenario, setup.structure
    check_model_plant_law(scenario)
    check_record_memory(scenario, structure, record_every)
    n, dt = scenario.steps, scenario.dt
    if setup.held is not None:
        layout = setup.held.output_layout
        with HeldLoop(setup, setup.held, pipeline=threads > 1) as source:
            rollout = drive(source, n, dt, run_monitor(setup), run_metrics(setup, 1, layout), record_every,
                            progress, stop)
        return RunResult.of_rollout(setup, rollout, layout, lambda index: scenario.plant.object_true.at(index * dt),
                                    record_every, {**MODEL_PLANT, "sampling": "held"})
    t = CompiledClosedLoop.time_grid(n, dt)
    schedule = scenario.plant.object_true.at(t).T[None]
    with CompiledClosedLoop(structure, setup.parameters[:, None], setup.initial_state[:, None],
                            schedule, n, dt, pipeline=threads > 1) as source:
        rollout = drive(source, n, dt, run_monitor(setup), run_metrics(setup, 1), record_every,
                        progress, stop)
    return RunResult.of_rollout(setup, rollout, structure.output_layout,
                                lambda index: schedule[0][:, index].T, record_every)
