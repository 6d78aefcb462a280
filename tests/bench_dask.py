"""``make bench``, sweeps on Dask: runs per second of a 256-run sweep of the paper scenario
on a local Dask cluster of 1 and of 2 worker processes, and their ratio (target ≥ 1.6).

Both clusters are started and warmed up (every worker sets the scenario up and loads the
compiled loop), then the same sweep is timed ``repeats`` times on each, alternating; medians
and minima, and the workers' CPU time per run (the same for 1 and 2 workers when a second
worker adds no work). The machine may be shared, so its load average before and after, and
how many cores two CPU-bound processes got then, are part of the result.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import ExitStack

import numpy as np

from coopctl.studies.dask_sweep import dask_client, run_plan_on_cluster
from coopctl.scenario.scenario_file import Scenario
from coopctl.sim.setup import setup
from coopctl.studies.sweep import GROUP, SweepPlan

TARGET = 1.6
SPIN = "x = 0\nfor i in range(20_000_000):\n    x += i\n"


def available_parallelism() -> float:
    """How many cores two CPU-bound processes get together right now, against one alone
    (2.0 on an idle machine of two cores): what a shared machine leaves for two workers."""
    def wall(processes: int) -> float:
        start = time.perf_counter()
        for process in [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(processes)]:
            process.wait()
        return time.perf_counter() - start
    return 2 * wall(1) / wall(2)


def bench_dask(scenario: Scenario, n: int = 256, repeats: int = 5) -> dict:
    prepared = setup(scenario)
    plan = SweepPlan(((),), n, 0.3, 1)
    warm_up = SweepPlan(((),), 2 * GROUP, 0.3, 2)          # one group for each of two workers
    out: dict = {"runs": n, "load_average_before": list(os.getloadavg()),
                 "available_parallelism_before": available_parallelism()}
    rates: dict[int, list[float]] = {1: [], 2: []}
    cpu_per_run: dict[int, list[float]] = {1: [], 2: []}     # the workers' CPU seconds per run

    def worker_cpu(client) -> float:
        return sum(client.run(time.process_time).values())
    with ExitStack() as stack:
        clients = {w: stack.enter_context(dask_client("local", w))[0] for w in rates}
        for client in clients.values():
            run_plan_on_cluster(client, prepared, warm_up, sink=lambda part: None)
        for _ in range(repeats):                # alternating, so that a changing load hits both
            for workers, client in clients.items():
                cpu = worker_cpu(client)
                rates[workers].append(run_plan_on_cluster(client, prepared, plan, sink=lambda part: None).runs_per_second)
                cpu_per_run[workers].append((worker_cpu(client) - cpu) / n)
    for workers, values in rates.items():
        out[f"workers_{workers}"] = {"runs_per_second": {"median": float(np.median(values)),
                                                         "min": float(np.min(values)), "n": repeats},
                                     "worker_cpu_s_per_run": float(np.median(cpu_per_run[workers]))}
    out["speedup_2_vs_1"] = (out["workers_2"]["runs_per_second"]["median"]
                             / out["workers_1"]["runs_per_second"]["median"])
    out["load_average_after"] = list(os.getloadavg())
    out["available_parallelism_after"] = available_parallelism()
    out["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    return out


def print_dask(d: dict) -> None:
    print(f"\n== 9. sweep on a local Dask cluster: {d['runs']} runs of the paper scenario, ±30 % ==")
    for workers in (1, 2):
        s = d[f"workers_{workers}"]["runs_per_second"]
        cpu = d[f"workers_{workers}"]["worker_cpu_s_per_run"]
        print(f"  {workers} worker{'s' if workers > 1 else ' '} {s['median']:6.1f} runs/s (min {s['min']:.1f}), "
              f"workers' CPU {cpu * 1e3:.0f} ms per run")
    ok = "ok " if d["speedup_2_vs_1"] >= TARGET else "MISS"
    print(f"  2 workers / 1 worker = {d['speedup_2_vs_1']:.2f}   [{ok}] target ≥ {TARGET}")
    before, after = d["load_average_before"], d["load_average_after"]
    print(f"  load average before {before[0]:.2f}, after {after[0]:.2f} (1 min); {d['uptime']}")
    print(f"  two CPU-bound processes got {d['available_parallelism_before']:.2f} / "
          f"{d['available_parallelism_after']:.2f} cores (before / after; 2.00 on an idle machine)")
