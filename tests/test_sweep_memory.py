"""A sweep's memory does not grow with its number of runs: the whole streaming path of
`coopctl sweep` after the simulation — groups run on threads and handed on in run order, the
table and the records written to disk, the summary of the runs and of each point (exact median
and p95 by selection above 2¹⁸ values), the histograms — peaks at the same resident memory for
N and 4N runs. The groups' metrics are drawn, not simulated (a group's simulation holds its own
runs only, whatever the plan), so that 10⁶ runs take seconds; each size runs in a process of its
own, whose peak (``ru_maxrss``) is read at its end."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from conftest import PROJECT
from coopctl.studies.run_statistics import LOADED

SWEEP = """
import json, resource, sys
from pathlib import Path
from types import SimpleNamespace
import numpy as np
from coopctl.studies.run_records import RunRecords
from coopctl.studies.sweep import METRICS, GroupResult, Ran, SweepPlan, run_groups, sweep_histograms, sweep_summary
from coopctl.studies.sweep_file import point_summaries

runs, folder = int(sys.argv[1]), Path(sys.argv[2])
plan = SweepPlan(((("K_p", 1.0),), (("K_p", 2.0),)), runs // 2, 0.3, 0)


def group(first, size):
    rng = np.random.default_rng(first)
    metrics = {k: rng.lognormal(0.0, 1.0, size) for k in METRICS}
    metrics["max_e_I_after_1s"][rng.random(size) < 0.1] = np.nan
    return GroupResult(metrics, np.isfinite(metrics["max_e_I_after_1s"]), [""] * size)


groups = ((len(r), lambda r=r: group(r.start, len(r))) for r in plan.groups(256))
with RunRecords(folder / "sweep.csv", plan) as records:
    ran = run_groups(groups, 2, None, None, records.append)
    scenario = SimpleNamespace(name="drawn", window=(0.0, 1.0), controller=SimpleNamespace(adaptive=True))
    summary = sweep_summary(records, ran, scenario, plan)
    summary["points"] = point_summaries(records, plan)
    counts = {k: int(h[0].sum()) for k, h in sweep_histograms(records, plan.runs).items()}
print(json.dumps({"peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "summary": summary,
                  "counts": counts, "rows": sum(1 for _ in open(folder / "sweep.csv")) - 1}))
"""


def sweep_of(runs: int, tmp_path) -> dict:
    folder = tmp_path / str(runs)
    folder.mkdir()
    done = subprocess.run([sys.executable, "-c", SWEEP, str(runs), str(folder)], cwd=PROJECT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def test_a_sweeps_memory_does_not_grow_with_its_runs(tmp_path):
    small, large = (sweep_of(runs, tmp_path) for runs in (300_000, 1_200_000))
    assert 300_000 > LOADED                                  # both select rather than sort in memory
    for result, runs in ((small, 300_000), (large, 1_200_000)):
        assert result["rows"] == result["summary"]["runs"] == runs
        assert result["counts"]["max_e_o_window"] == runs
        assert result["counts"]["max_e_I_after_1s"] == result["summary"]["completed"]
        assert 0.85 * runs < result["summary"]["completed"] < 0.95 * runs
        # a lognormal(0, 1) sample: its median near 1, its p95 near e^1.645
        stats = result["summary"]["metrics"]["rms_e_o_window"]
        assert abs(stats["median"] - 1.0) < 0.02 and abs(stats["p95"] - np.exp(1.6449)) < 0.1
    grown = (large["peak_kib"] - small["peak_kib"]) / 1024
    print(f"peak {small['peak_kib'] / 1024:.1f} MiB at 3·10⁵ runs, {large['peak_kib'] / 1024:.1f} MiB at 1.2·10⁶")
    # held in memory, the 9·10⁵ runs more would be ≥ 9·10⁵ × 5 × 8 B = 34 MiB of metrics alone
    assert grown < 4, grown
