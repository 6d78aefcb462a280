"""A sweep's summary and histograms from its runs on disk are numpy's to the last bit, in any
chunks; its groups reach the disk in run order, however they finish, with a bounded number
under way; its table is the one the runs held in memory would make."""
from __future__ import annotations

import random
import threading
import time

import numpy as np
import pytest

from coopctl.studies.run_records import COLUMNS, RunRecords
from coopctl.studies.run_statistics import BINS, histograms, order_statistics, statistics
from coopctl.studies.sweep import AHEAD, METRICS, BatchResult, GroupResult, SweepPlan, run_groups, sweep_table


def numpy_statistics(values: np.ndarray) -> dict | None:
    """The oracle: numpy on every finite value at once."""
    v = values[np.isfinite(values)]
    if not v.size:
        return None
    return {"min": float(np.min(v)), "median": float(np.median(v)), "max": float(np.max(v)),
            "p95": float(np.percentile(v, 95))}


def sample(rng: np.random.Generator, n: int, kind: int) -> np.ndarray:
    v = [rng.uniform(-1, 1, n), rng.lognormal(0, 5, n), rng.integers(0, 4, n).astype(float),
         rng.normal(0, 1e-300, n), np.full(n, 0.25)][kind]
    v[rng.random(n) < 0.1] = np.nan
    v[rng.random(n) < 0.02] = np.inf
    return v


def test_selected_statistics_equal_numpys_bit_for_bit():
    """With nothing gathered in memory (``loaded`` 0–2) every statistic is found by selection
    over chunks of any size: signed, tiny, tied and constant values, NaN and inf left out."""
    rng = np.random.default_rng(0)
    for trial in range(300):
        n, kind = int(rng.integers(1, 300)), trial % 5
        v = sample(rng, n, kind)
        size = int(rng.integers(1, 40))
        got = statistics(lambda: (v[i:i + size] for i in range(0, n, size)), loaded=int(rng.integers(0, 3)))
        assert got == numpy_statistics(v), (n, kind)


def test_order_statistics_are_the_sorted_values():
    rng = np.random.default_rng(1)
    v = np.concatenate([rng.normal(0, 1, 5000), -rng.lognormal(0, 3, 3000), [0.0, 1e-310, -1e-310]])
    ranks = [0, 1, 2500, 7999, len(v) - 1]
    assert order_statistics(lambda: np.array_split(v, 7), ranks) == {r: float(np.sort(v)[r]) for r in ranks}


def test_histograms_in_chunks_are_numpys_of_the_whole():
    rng = np.random.default_rng(2)
    values = {"a": sample(rng, 5000, 1), "b": np.full(100, np.nan), "c": np.full(100, 3.0)}
    got = histograms(lambda: ({k: v[i:i + 333] for k, v in values.items()} for i in range(0, 5000, 333)), values)
    finite = values["a"][np.isfinite(values["a"])]
    counts, edges = np.histogram(finite, bins=BINS)
    assert np.array_equal(got["a"][0], counts) and np.array_equal(got["a"][1], edges)
    assert got["b"] is None
    assert got["c"][0].sum() == 100 and (got["c"][1][0], got["c"][1][-1]) == (2.5, 3.5)   # numpy's ± ½


def groups_of(plan: SweepPlan, size: int, seed: int = 0):
    """Drawn groups of a plan that finish in a random order (and record when they run)."""
    under_way, most = [0], [0]
    lock = threading.Lock()
    shuffle = random.Random(seed)

    def group(runs: range) -> GroupResult:
        with lock:
            under_way[0] += 1
            most[0] = max(most[0], under_way[0])
        time.sleep(shuffle.random() * 0.002)
        rng = np.random.default_rng(runs.start)
        metrics = {k: rng.uniform(0, 1, len(runs)) for k in METRICS}
        metrics["max_e_I_after_1s"][::3] = np.nan
        result = GroupResult(metrics, np.arange(runs.start, runs.stop) % 5 != 0,
                             [f"run {r}" for r in runs])
        with lock:
            under_way[0] -= 1
        return result

    return ((len(r), lambda r=r: group(r)) for r in plan.groups(size)), most


def test_groups_reach_the_sink_in_run_order_a_few_at_a_time(tmp_path):
    """In run order, and never more than AHEAD groups a thread taken from the plan and not yet
    handed on: memory does not grow with the plan."""
    plan = SweepPlan(((("K_p", 1.0),), (("K_p", 3.0),)), 500, 0.3, 7)
    seen: list[GroupResult] = []
    taken, ahead = [0], []
    groups, most = groups_of(plan, 7)

    def counted():
        for group in groups:
            taken[0] += 1
            yield group

    def sink(part: GroupResult) -> None:
        seen.append(part)
        ahead.append(taken[0] - len(seen))

    ran = run_groups(counted(), 3, None, None, sink)
    assert ran.runs == plan.runs == 1000 and ran.workers == 3
    assert [m for part in seen for m in part.messages] == [f"run {r}" for r in range(1000)]
    assert 1 < most[0] <= 3                                   # on threads, never more than the threads
    assert max(ahead) <= AHEAD * 3


def test_records_on_disk_are_the_runs_table(tmp_path):
    """The table written as the groups come equals the table of the joined runs, and the
    records read back are the runs' values, in every chunking."""
    plan = SweepPlan(((("K_p", 1.0),), (("K_p", 3.0),)), 70_000, 0.3, 7)
    kept: list[GroupResult] = []
    groups, _ = groups_of(plan, 4096, seed=1)
    with RunRecords(tmp_path / "sweep.csv", plan) as records:
        def both(part: GroupResult) -> None:
            kept.append(part)
            records.append(part)
        ran = run_groups(groups, 2, None, None, both)
        whole = GroupResult.joined(kept)
        for runs in (range(0, plan.runs), range(5, 69_999), range(70_000, 140_000)):
            chunks = list(records.chunks(runs))
            assert len(chunks) == -(-len(runs) // 32768) and set(chunks[0]) == set(COLUMNS)
            for key in METRICS:
                assert np.array_equal(np.concatenate([c[key] for c in chunks]), whole.metrics[key][runs.start:runs.stop],
                                      equal_nan=True)
            assert np.array_equal(np.concatenate([c["completed"] for c in chunks]), whole.completed[runs.start:runs.stop])
    in_memory = BatchResult(whole.metrics, whole.completed, whole.messages, ran)
    assert (tmp_path / "sweep.csv").read_text(encoding="utf-8") == sweep_table(in_memory, plan)
    assert [p.name for p in tmp_path.iterdir()] == ["sweep.csv"]          # the scratch file has no name


@pytest.mark.parametrize("threads", [1, 2])
def test_a_stop_hands_on_every_run_as_interrupted_after_it(threads):
    plan = SweepPlan(((),), 400, 0.3, 0)
    stop = threading.Event()
    seen: list[GroupResult] = []

    def sink(part: GroupResult) -> None:
        seen.append(part)
        if len(seen) == 3:
            stop.set()

    groups, _ = groups_of(plan, 10)
    ran = run_groups(groups, threads, stop, None, sink)
    messages = [m for part in seen for m in part.messages]
    assert ran.runs == len(messages) == 400 and messages[:30] == [f"run {r}" for r in range(30)]
    assert messages[-1] == "interrupted before it started"
