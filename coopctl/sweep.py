"""Batches of runs with perturbed true parameters, on all cores (issue 4).

``perturbed_scenarios`` draws N plants around a scenario's: every body of every robot gets
its mass, its centre of mass and its inertia about the centre of mass scaled by independent
factors 1 + U(−spread, spread) (a scaled inertia tensor stays a physical one), and the
object's mass and inertia likewise; the robots of one plant are thus no longer identical,
which the adaptive law (one shared parameter set) does not model. The controller — gains,
nominal model, coupled base set — is the scenario's.

``run_batch`` runs them together: the compiled chunk of the closed loop is mapped over the
runs with CasADi's thread map, so one call advances every run by a chunk, split over the
threads, and per-run metrics are accumulated from each chunk's records without keeping them.
"""
from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from coopctl.inertial import body_parameters, inertial_from_standard
from coopctl.kernels import Kernel
from coopctl.scenario import ObjectSchedule, RobotSetup, Scenario
from coopctl.simulate import CHUNK, Monitor, closed_loop_structure

METRICS = ("max_e_o_window", "rms_e_o_window", "max_e_I_after_1s", "max_abs_tau_after_1s")


def _perturb_robot(scenario: Scenario, parameters: np.ndarray, rng: np.random.Generator,
                   spread: float) -> np.ndarray:
    rob = scenario.robot
    values = dict(zip(rob.physical_names, parameters))
    out = parameters.copy()
    for body, params in rob.body_parameter_names.items():
        inertial = inertial_from_standard({p: values[f"{body}.{p}"] for p in params})
        k_mass, k_com, k_inertia = 1 + rng.uniform(-spread, spread, 3)
        scaled = type(inertial)(mass=inertial.mass * k_mass,
                                com=tuple(k_com * c for c in inertial.com),
                                inertia=tuple(tuple(k_inertia * x for x in row) for row in inertial.inertia))
        for p, v in zip(params, body_parameters(scaled, params, None, body)):
            out[rob.physical_names.index(f"{body}.{p}")] = v
    return out


def perturbed_scenarios(scenario: Scenario, n: int, spread: float, seed: int) -> list[Scenario]:
    """N plants around the scenario's (see the module docstring); deterministic in seed."""
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(n):
        robots = tuple(RobotSetup(grasp=r.grasp, q0=r.q0, disturbance=r.disturbance,
                                  true_parameters=_perturb_robot(scenario, r.true_parameters, rng, spread))
                       for r in scenario.robots)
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


def _run_group(scenarios: list[Scenario]) -> tuple[dict[str, np.ndarray], np.ndarray, list[str]]:
    """One thread's share of a batch: its runs advance together, chunk by chunk, through
    the compiled rollout and outputs mapped over them; per-run metrics accumulate. The
    outputs of a chunk are those of the records the chunk's steps reach (after each step),
    so the rollout's result feeds them as it is."""
    first = scenarios[0]
    structure = closed_loop_structure(first)
    n_runs, n, dt = len(scenarios), first.steps, first.dt
    rollout = Kernel(structure.rollout_over_runs(n_runs))
    outputs_of = structure.outputs_over_steps(runs=n_runs)
    single_output = Kernel(structure.compiled["outputs"])
    monitor = Monitor(first, structure)
    P = np.column_stack([structure.parameters(sc) for sc in scenarios])
    s = np.column_stack([structure.initial_state(sc) for sc in scenarios])
    padded = -(-n // CHUNK) * CHUNK
    t_all = np.arange(padded + 1) * dt
    u_all = np.stack([sc.object_true.at(t_all).T for sc in scenarios])        # runs × 2 × steps
    y = structure.outputs
    e_o, lam, lam_d, tau = (y.slice(b) for b in ("e_o", "lambda_I", "lambda_Id", "tau"))
    start_w, end_w = first.window
    sums = {"peak_e": np.zeros(n_runs), "sum_sq": np.zeros(n_runs), "count": 0,
            "peak_I": np.zeros(n_runs), "peak_tau": np.zeros(n_runs)}
    completed = np.ones(n_runs, dtype=bool)
    messages = ["completed"] * n_runs

    def accumulate(t: np.ndarray, states: np.ndarray, records: np.ndarray) -> None:
        """Monitor and metrics of records (runs × records × entries) at times t."""
        for run, problem in enumerate(monitor.first_problems(states, records)):
            if problem is not None and completed[run]:
                completed[run] = False
                messages[run] = f"stopped at t = {t[problem[0]]:.4f} s: {problem[1]}"
        in_window = (t >= start_w) & (t <= end_w + 1e-12)
        if in_window.any():
            norm_e = np.linalg.norm(records[:, in_window, e_o], axis=2)
            sums["peak_e"] = np.maximum(sums["peak_e"], norm_e.max(axis=1))
            sums["sum_sq"] += (norm_e ** 2).sum(axis=1)
            sums["count"] += int(in_window.sum())
        after_1s = t >= 1.0
        if after_1s.any():
            rec = records[:, after_1s]
            e_I = np.linalg.norm(rec[:, :, lam] - rec[:, :, lam_d], axis=2)
            sums["peak_I"] = np.maximum(sums["peak_I"], e_I.max(axis=1))
            sums["peak_tau"] = np.maximum(sums["peak_tau"], np.abs(rec[:, :, tau]).max(axis=(1, 2)))

    initial = np.stack([single_output(0.0, s[:, r], u_all[r, :, 0], P[:, r]) for r in range(n_runs)])
    accumulate(t_all[:1], s.T[:, None, :], initial[:, None, :])
    for begin in range(0, padded, CHUNK):
        block = slice(begin, begin + CHUNK)
        after = slice(begin + 1, begin + CHUNK + 1)
        u = u_all[:, :, block].transpose(1, 0, 2).reshape(2, -1)
        X, = rollout.views(s, np.tile(t_all[block], n_runs), u, P)           # states × (runs·steps)
        Y, = outputs_of.views(np.tile(t_all[after], n_runs), X,
                              u_all[:, :, after].transpose(1, 0, 2).reshape(2, -1), P)
        taken = min(CHUNK, n - begin)
        # column r·CHUNK + k of X, Y is step k of run r: F-order views as runs × steps × entries
        states = X.reshape((X.shape[0], CHUNK, n_runs), order="F").transpose(2, 1, 0)[:, :taken]
        records = Y.reshape((Y.shape[0], CHUNK, n_runs), order="F").transpose(2, 1, 0)[:, :taken]
        accumulate(t_all[after][:taken], states, records)
        s = X.reshape((X.shape[0], CHUNK, n_runs), order="F")[:, -1, :].copy()
    count = max(sums["count"], 1)
    metrics = {"max_e_o_window": sums["peak_e"], "rms_e_o_window": np.sqrt(sums["sum_sq"] / count),
               "max_e_I_after_1s": sums["peak_I"], "max_abs_tau_after_1s": sums["peak_tau"]}
    if sums["count"] == 0:                  # the window lies beyond the run
        metrics["max_e_o_window"][:] = metrics["rms_e_o_window"][:] = np.nan
    for values in metrics.values():
        values[~completed] = np.nan
    return metrics, completed, messages


GROUP = 16
"""Runs advanced together by one compiled call: small enough that a chunk's states and
outputs (runs × 500 records × ~100 numbers) stay in cache, large enough that the Python
work per call is negligible."""


def run_batch(scenarios: list[Scenario], threads: int = 2) -> BatchResult:
    """Run scenarios of one structure and one duration in groups of GROUP runs, the groups
    shared out to ``threads`` threads (the compiled calls release Python's lock); per-run
    metrics."""
    groups = [list(range(i, min(i + GROUP, len(scenarios)))) for i in range(0, len(scenarios), GROUP)]
    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=threads) as pool:
        parts = list(pool.map(lambda g: _run_group([scenarios[i] for i in g]), groups))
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
