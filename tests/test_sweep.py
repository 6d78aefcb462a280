"""Batches of perturbed plants: the batch computes what single runs compute."""
import json

import numpy as np
import pytest

from conftest import random_inertia, run_module
from figure_reading import is_png
from coopctl.model_format.inertial import Inertial, inertial_from_standard, standard_parameters
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate
from coopctl.studies.sweep import METRICS, perturbed_scenarios, run_batch

SHORT = {"duration": 2.5, "metrics": {"window": [1.0, 2.5]}}


@pytest.fixture(scope="module")
def base():
    return setup(load_scenario("paper", SHORT))


def test_inertial_round_trip():
    rng = np.random.default_rng(90)
    for _ in range(50):
        inertial = Inertial(float(rng.uniform(0.1, 5)), tuple(rng.uniform(-1, 1, 3)),
                            tuple(map(tuple, random_inertia(rng))))
        back = inertial_from_standard(standard_parameters(inertial))
        assert np.isclose(back.mass, inertial.mass)
        assert np.allclose(back.com, inertial.com) and np.allclose(back.inertia, inertial.inertia)


def test_perturbation_is_deterministic_bounded_and_physical(base):
    a = perturbed_scenarios(base, 5, 0.3, seed=3)
    b = perturbed_scenarios(base, 5, 0.3, seed=3)
    c = perturbed_scenarios(base, 5, 0.3, seed=4)
    assert all(np.array_equal(x.plant.robots[0].true_parameters, y.plant.robots[0].true_parameters) for x, y in zip(a, b))
    assert not np.array_equal(a[0].plant.robots[0].true_parameters, c[0].plant.robots[0].true_parameters)
    names = base.team.robots[0].standard_names
    mass = names.index("platform.m")
    for plant in a:
        for robot, reference in zip(plant.plant.robots, base.scenario.plant.robots):
            ratio = robot.true_parameters[mass] / reference.true_parameters[mass]
            assert 0.7 <= ratio <= 1.3
        m_o = plant.plant.object_true.values[0][0] / base.scenario.plant.object_true.values[0][0]
        assert 0.7 <= m_o <= 1.3
    assert a[0].plant.robots[0].true_parameters[mass] != a[0].plant.robots[1].true_parameters[mass]


@pytest.mark.parametrize("threads", [1, 2])
def test_batch_metrics_equal_single_runs(base, threads):
    plants = perturbed_scenarios(base, 3, 0.3, seed=5)
    batch = run_batch(base, plants, threads)
    assert batch.completed.all()
    for i, plant in enumerate(plants):
        res = simulate(setup(plant))
        e = np.linalg.norm(res.outputs["e_o"], axis=1)
        window = (res.t >= 1.0) & (res.t <= 2.5 + 1e-12)
        e_I = np.linalg.norm(res.outputs["lambda_I"] - res.outputs["lambda_Id"], axis=1)[res.t >= 1.0]
        expected = {"max_e_o_window": e[window].max(), "rms_e_o_window": np.sqrt(np.mean(e[window] ** 2)),
                    "max_e_I_after_1s": e_I.max(),
                    "max_abs_tau_after_1s": np.abs(res.outputs["tau"][res.t >= 1.0]).max()}
        for key in METRICS:
            assert np.isclose(batch.metrics[key][i], expected[key], rtol=1e-10), key


def test_command_line_sweep(tmp_path):
    result = run_module("coopctl", "sweep", "paper", "--n", "4", "--duration", "1.5", "--window", "0.5", "1.5",
                        "--seed", "2", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("run,completed,") and len(rows) == 5
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"] == summary["completed"] == 4 and summary["seed"] == 2
    assert is_png(tmp_path / "sweep_histograms.png")
    assert "runs/s" in result.stdout
    quiet = run_module("coopctl", "sweep", "paper", "--n", "2", "--duration", "1.5", "--window", "0.5", "1.5",
                       "--no-figures", "--out", str(tmp_path / "quiet"))
    assert quiet.returncode == 0, quiet.stderr
    assert (tmp_path / "quiet" / "sweep.csv").exists() and not list((tmp_path / "quiet").glob("*.png"))
    replot = run_module("coopctl", "plot", str(tmp_path / "quiet"))
    assert replot.returncode == 0, replot.stderr
    assert is_png(tmp_path / "quiet" / "sweep_histograms.png")


def test_plot_reads_a_sweeps_table_and_refuses_a_broken_one(base, tmp_path):
    """``coopctl plot`` of a sweep's folder reads back the metrics the table holds (NaN for
    a run that left one undefined); a table that is not the sweep's is refused, naming it."""
    from coopctl.report.results import read_sweep

    result = run_module("coopctl", "sweep", "paper", "--n", "3", "--duration", "1.5", "--window", "0.5", "1.5",
                        "--seed", "4", "--no-figures", "--out", str(tmp_path / "s"))
    assert result.returncode == 0, result.stderr
    histograms, summary = read_sweep(tmp_path / "s")
    rows = (tmp_path / "s" / "sweep.csv").read_text().splitlines()
    assert summary["runs"] == 3
    for key in METRICS:                         # the table's values, to its digits, binned
        values = [float(row.split(",")[rows[0].split(",").index(key)]) for row in rows[1:]]
        counts, edges = histograms[key]
        assert counts.sum() == 3 and (edges[0], edges[-1]) == (min(values), max(values))
        assert np.array_equal(counts, np.histogram(values, bins=len(counts))[0])
    table = tmp_path / "s" / "sweep.csv"
    cells = rows[1].split(",")
    cells[rows[0].split(",").index("max_e_o_window")] = "x"
    table.write_text("\n".join([rows[0], ",".join(cells), *rows[2:]]) + "\n")
    broken = run_module("coopctl", "plot", str(tmp_path / "s"))
    assert broken.returncode == 2 and "sweep.csv" in broken.stderr and "[max_e_o_window]" in broken.stderr
    table.write_text("\n".join(rows[:2]) + "\n")
    short = run_module("coopctl", "plot", str(tmp_path / "s"))
    assert short.returncode == 2 and "1 rows" in short.stderr and "Traceback" not in short.stderr


def test_sweep_is_byte_identical_for_any_number_of_threads_cold_or_warm(base, tmp_path):
    """Three groups of runs shared out to 1, 2 and 4 threads — and to 2 threads in a fresh
    process compiling into an empty cache — give the same sweep.csv byte for byte."""
    from coopctl.studies.sweep import GROUP, sweep_table
    n = 2 * GROUP + 5
    plants = perturbed_scenarios(base, n, 0.3, seed=11)
    tables = {threads: sweep_table(run_batch(base, plants, threads)) for threads in (1, 2, 4)}
    assert tables[1] == tables[2] == tables[4]
    assert len(tables[1].splitlines()) == n + 1 and tables[1].count(",1,") >= n - 2
    out = tmp_path / "cold"
    result = run_module("coopctl", "sweep", "paper", "--n", str(n), "--seed", "11", "--duration", "2.5",
                        "--window", "1.0", "2.5", "--threads", "2", "--out", str(out),
                        env={"COOPCTL_CACHE": str(tmp_path / "cache")})
    assert result.returncode == 0, result.stderr
    assert (out / "sweep.csv").read_text() == tables[1]
