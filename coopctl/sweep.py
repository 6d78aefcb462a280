"""Batches of runs with perturbed true parameters, on all cores.

``perturbed_scenarios`` draws N plants around a scenario's: every body of every robot gets
its mass, its centre of mass and its inertia about the centre of mass scaled by independent
factors 1 + U(−spread, spread) (a scaled inertia tensor stays a physical one), and the
object's mass and inertia likewise; the robots of one plant are thus no longer identical,
which the adaptive law (one shared parameter set) does not model. The controller — gains,
nominal model, coupled base set — is the scenario's.

``run_batch`` runs them in groups: the compiled chunk of the closed loop is mapped over a
group's runs, so one call advances every run of the group by a chunk, and the rollout
driver accumulates per-run metrics from each chunk's records without keeping them; the
groups are shared out to threads.
"""
from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from dataclasses import replace

from coopctl.closed_loop import CompiledClosedLoop
from coopctl.kernels import RobotModel
from coopctl.model_format.inertial import body_parameters, inertial_from_standard
from coopctl.rollout import drive
from coopctl.scenario import ObjectSchedule, Scenario
from coopctl.setup import Setup
from coopctl.simulate import require_model_plant_law, run_metrics, run_monitor

METRICS = ("max_e_o_window", "rms_e_o_window", "max_e_I_after_1s", "max_abs_tau_after_1s")


def _perturb_robot(rob: RobotModel, parameters: np.ndarray, rng: np.random.Generator,
                   spread: float) -> np.ndarray:
    values = dict(zip(rob.standard_names, parameters))
    out = parameters.copy()
    for body, params in rob.body_parameter_names.items():
        inertial = inertial_from_standard({p: values[f"{body}.{p}"] for p in params})
        k_mass, k_com, k_inertia = 1 + rng.uniform(-spread, spread, 3)
        scaled = type(inertial)(mass=inertial.mass * k_mass,
                                com=tuple(k_com * c for c in inertial.com),
                                inertia=tuple(tuple(k_inertia * x for x in row) for row in inertial.inertia))
        for p, v in zip(params, body_parameters(scaled, params, None, body)):
            out[rob.standard_names.index(f"{body}.{p}")] = v
    return out


def perturbed_scenarios(setup: Setup, n: int, spread: float, seed: int) -> list[Scenario]:
    """N plants around a set-up scenario's (see the module docstring); deterministic in seed."""
    rng = np.random.default_rng(seed)
    scenario = setup.scenario
    plants = []
    for _ in range(n):
        robots = tuple(replace(r, true_parameters=_perturb_robot(rob, r.true_parameters, rng, spread))
                       for r, rob in zip(scenario.robots, setup.team.robots))
        k_mass, k_inertia = 1 + rng.uniform(-spread, spread, 2)
        schedule = ObjectSchedule(scenario.object_true.period,
                                  tuple((m * k_mass, i * k_inertia) for m, i in scenario.object_true.values))
        plants.append(scenario.with_changes(robots=robots, object_true=schedule))
    return plants


@dataclass
class BatchResult:
    metrics: dict[str, np.ndarray]        # per run
    completed: np.ndarray                 # per run
    messages: list[str]
    wall_time_s: float
    threads: int

    @property
    def runs_per_second(self) -> float:
        return len(self.completed) / self.wall_time_s


def _run_group(setups: list[Setup],
               stop: threading.Event | None = None) -> tuple[dict[str, np.ndarray], np.ndarray, list[str]]:
    """One thread's share of a batch: its runs advance together, chunk by chunk, through
    the compiled rollout and outputs mapped over them (the one rollout driver, keeping no
    records); per-run metrics over every step."""
    first = setups[0]
    n, dt = first.scenario.steps, first.scenario.dt
    t = CompiledClosedLoop.time_grid(n, dt)
    schedule = np.stack([su.scenario.object_true.at(t).T for su in setups])
    P = np.column_stack([su.parameters for su in setups])
    s0 = np.column_stack([su.initial_state for su in setups])
    with CompiledClosedLoop(first.structure, P, s0, schedule, n, dt) as source:
        rollout = drive(source, n, dt, run_monitor(first), run_metrics(first, len(setups)), None,
                        stop=stop)
    metrics = rollout.metrics.sweep_metrics()
    for values in metrics.values():
        values[~rollout.completed] = np.nan
    return metrics, rollout.completed, rollout.messages


GROUP = 16
"""Runs advanced together by one compiled call: small enough that a chunk's states and
outputs (runs × 500 records × ~100 numbers) stay in cache, large enough that the Python
work per call is negligible."""


def run_batch(setup: Setup, plants: list[Scenario], threads: int = 2,
              stop: threading.Event | None = None) -> BatchResult:
    """Run plants of one set-up scenario (:func:`perturbed_scenarios`: values changed only)
    in groups of GROUP runs, the groups shared out to ``threads`` threads (the compiled
    calls release Python's lock); per-run metrics. Each group's result depends on its runs
    only, so the result is the same for any number of threads. Setting ``stop`` ends the
    runs under way as interrupted and starts no further group."""
    require_model_plant_law(setup.scenario)
    setups = [setup.for_plant(plant) for plant in plants]
    groups = [setups[i:i + GROUP] for i in range(0, len(setups), GROUP)]

    def run(group: list[Setup]):
        if stop is not None and stop.is_set():
            nan = np.full(len(group), np.nan)
            return ({k: nan.copy() for k in METRICS}, np.zeros(len(group), dtype=bool),
                    ["interrupted before it started"] * len(group))
        return _run_group(group, stop)

    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=threads) as pool:
        parts = list(pool.map(run, groups))
    wall = time.perf_counter() - start
    metrics = {k: np.concatenate([p[0][k] for p in parts]) for k in METRICS}
    return BatchResult(metrics=metrics, completed=np.concatenate([p[1] for p in parts]),
                       messages=[m for p in parts for m in p[2]], wall_time_s=wall, threads=threads)


def sweep_table(result: BatchResult) -> str:
    """CSV: one row per run."""
    lines = ["run,completed," + ",".join(METRICS) + ",message"]
    for i, ok in enumerate(result.completed):
        values = ",".join("" if np.isnan(result.metrics[k][i]) else f"{result.metrics[k][i]:.6g}"
                          for k in METRICS)
        lines.append(f"{i},{int(ok)},{values},\"{result.messages[i]}\"")
    return "\n".join(lines) + "\n"


def sweep_summary(result: BatchResult, scenario: Scenario, seed: int, spread: float) -> dict:
    def stats(v):
        v = v[np.isfinite(v)]
        if not v.size:
            return None
        return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max()),
                "p95": float(np.percentile(v, 95))}
    return {"scenario": scenario.name, "runs": int(len(result.completed)),
            "completed": int(result.completed.sum()), "spread": spread, "seed": seed,
            "adaptive": scenario.adaptive, "window_s": list(scenario.window),
            "threads": result.threads, "wall_time_s": result.wall_time_s,
            "runs_per_second": result.runs_per_second,
            "metrics": {k: stats(result.metrics[k]) for k in METRICS}}
