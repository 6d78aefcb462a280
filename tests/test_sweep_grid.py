"""Sweep grids: a sweep file's axes, their product, per-point plants that do not depend on
how runs are grouped, per-point summaries and the heat map, and the refusal of bad files."""
import csv
import functools
import json

import numpy as np
import pytest

from conftest import run_module, scenario_text, write_scenario
from figure_reading import is_png
from coopctl.cli import main
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate
from coopctl.studies.sweep import (METRICS, BatchResult, PlantSpec, Ran, at_point, perturbed_plant,
                           perturbed_scenarios, run_plan, sweep_table)
from coopctl.studies.sweep_file import heatmap_cells, load_sweep_file, point_summaries

write_grid = functools.partial(write_scenario, name="grid")   # a sweep file, grid.toml

SHORT = {"duration": 1.5, "metrics": {"window": [0.5, 1.5]}}
QUICK = ["--duration", "1.5", "--window", "0.5", "1.5"]


@pytest.fixture(scope="module")
def base():
    return setup(load_scenario("paper", SHORT))


GRID = """
scenario = "paper"
runs_per_point = {n}
seed = 4
[axes]
K_p = [4.0, 12.0]
Gamma = [0.0, 0.5, 5.0]
object_mass = [1.0, 3.0]
"""


def test_the_grid_is_the_product_of_its_axes(tmp_path):
    grid = load_sweep_file(write_grid(tmp_path, GRID.format(n=5)))
    plan = grid.plan()
    assert plan.runs == 2 * 3 * 2 * 5 and len(plan.points) == 12
    assert len(set(plan.points)) == 12 and plan.axes == ("K_p", "Gamma", "object_mass")
    for axis, values in grid.axes:
        counts = {v: sum(dict(p)[axis] == v for p in plan.points) for v in values}
        assert set(counts.values()) == {12 // len(values)}
    for run in range(plan.runs):
        spec = plan.spec(run)
        assert spec.point == plan.points[run // 5] and spec.draw == run % 5 and spec.seed == 4
    assert grid.heatmap.x == "K_p" and grid.heatmap.y == "Gamma"     # the first two by default


def test_a_point_means_what_the_scenario_key_means(base):
    """A grid point's K_p, K_f, Γ and object mass reach the closed loop exactly as the same
    values written in the scenario file."""
    values = {"K_p": 7.5, "K_f": 3.0, "Gamma": 2.0, "object_mass": 2.5}
    point = tuple(values.items())
    direct = setup(load_scenario("paper", {**SHORT, "controller": {"K_p": 7.5, "K_f": 3.0, "Gamma": 2.0},
                                           "object": {"mass": 2.5}}))
    moved = base.for_plant(at_point(base.scenario, point))
    assert np.array_equal(moved.parameters, direct.parameters)
    t = np.linspace(0, 1.5, 7)
    assert np.array_equal(moved.scenario.plant.object_true.at(t), direct.scenario.plant.object_true.at(t))
    assert not np.array_equal(moved.parameters, base.parameters)


def test_plants_depend_on_seed_draw_and_point_only(base):
    few, more = perturbed_scenarios(base, 3, 0.3, seed=8), perturbed_scenarios(base, 6, 0.3, seed=8)
    for a, b in zip(few, more):                             # not on the number of runs
        assert all(np.array_equal(x.true_parameters, y.true_parameters) for x, y in zip(a.plant.robots, b.plant.robots))
    assert not np.array_equal(more[0].plant.robots[0].true_parameters, more[1].plant.robots[0].true_parameters)
    # draw j is the same plant at every point of the same spread: only the point's values differ
    here = perturbed_plant(base, PlantSpec((("K_p", 4.0),), 0.3, 8, 2))
    there = perturbed_plant(base, PlantSpec((("K_p", 12.0), ("Gamma", 5.0)), 0.3, 8, 2))
    assert all(np.array_equal(x.true_parameters, y.true_parameters) for x, y in zip(here.plant.robots, there.plant.robots))
    assert here.plant.object_true == there.plant.object_true and not np.array_equal(here.controller.gains.K_p, there.controller.gains.K_p)
    # a spread axis scales the same draw
    wide = perturbed_plant(base, PlantSpec((), 0.2, 8, 2))
    narrow = perturbed_plant(base, PlantSpec((), 0.1, 8, 2))
    m0 = base.scenario.plant.object_true.values[0][0]
    assert np.isclose(wide.plant.object_true.values[0][0] - m0, 2 * (narrow.plant.object_true.values[0][0] - m0))


def test_results_do_not_depend_on_grouping_or_threads(base, tmp_path):
    """Every run's row is the same bytes whether the runs go 16, 5 or 1 at a time, on one
    thread or two: a run's result depends on its own plant only."""
    plan = load_sweep_file(write_grid(tmp_path, GRID.format(n=3).replace("[1.0, 3.0]", "[1.0]"))).plan()
    assert plan.runs == 18
    tables = {(group, threads): sweep_table(BatchResult.collected(lambda sink: run_plan(base, plan, threads, group=group,
                                                                                  sink=sink)), plan)
              for group, threads in ((16, 1), (5, 2), (1, 2))}
    assert len(set(tables.values())) == 1
    rows = list(csv.DictReader(next(iter(tables.values())).splitlines()))
    assert len(rows) == 18 and all(r["completed"] == "1" for r in rows)
    assert len({r["rms_e_o_window"] for r in rows}) == 18          # every point and plant differ


def test_a_grid_sweep_summarises_each_point(tmp_path, base, capsys):
    grid_path = write_grid(tmp_path, GRID.format(n=4).replace("[1.0, 3.0]", "[2.0]")
                           + '[heatmap]\nmetric = "max_e_o_window"\nstatistic = "p95"\nx = "Gamma"\ny = "K_p"\n')
    out = tmp_path / "out"
    status = main(["sweep", str(grid_path), *QUICK, "--out", str(out)])
    printed = capsys.readouterr().out
    assert status == 0 and "24/24 runs at 6 points" in printed
    rows = list(csv.DictReader((out / "sweep.csv").read_text().splitlines()))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["axes"] == {"K_p": [4.0, 12.0], "Gamma": [0.0, 0.5, 5.0], "object_mass": [2.0]}
    assert len(rows) == 24 and len(summary["points"]) == 6
    for point in summary["points"]:
        mine = [r for r in rows if int(r["point"]) == point["point"]]
        assert len(mine) == point["runs"] == 4 and point["completed"] == 4
        assert all(float(r["K_p"]) == point["K_p"] and float(r["Gamma"]) == point["Gamma"] for r in mine)
        for key in METRICS:
            values = np.array([float(r[key]) for r in mine])            # 6 significant digits
            assert np.isclose(point["metrics"][key]["median"], np.median(values), rtol=1e-5)
            assert np.isclose(point["metrics"][key]["p95"], np.percentile(values, 95), rtol=1e-5)
    heat = summary["heatmap"]
    assert (heat["x"], heat["y"], heat["metric"], heat["statistic"]) == ("Gamma", "K_p", "max_e_o_window", "p95")
    for point in summary["points"]:                          # two axes vary: a cell is a point
        cell = heat["values"][heat["y_values"].index(point["K_p"])][heat["x_values"].index(point["Gamma"])]
        assert cell == point["metrics"]["max_e_o_window"]["p95"]
    assert is_png(out / "sweep_heatmap.png") and is_png(out / "sweep_histograms.png")
    (out / "sweep_heatmap.png").unlink()                     # `coopctl plot` draws it again
    assert run_module("coopctl", "plot", str(out)).returncode == 0
    assert is_png(out / "sweep_heatmap.png")
    # a row is the run of its plant: one run again on its own
    r = 13
    plan = load_sweep_file(grid_path).plan()
    alone = simulate(base.for_plant(perturbed_plant(base, plan.spec(r))))
    assert float(rows[r]["rms_e_o_window"]) == pytest.approx(alone.metrics["rms_e_o_window"], rel=1e-5)


def test_a_heat_map_cell_pools_the_points_of_the_other_axes(tmp_path):
    grid = load_sweep_file(write_grid(tmp_path, GRID.format(n=3)))
    plan = grid.plan()
    rng = np.random.default_rng(1)
    metrics = {k: rng.uniform(0, 1, plan.runs) for k in METRICS}
    metrics["rms_e_o_window"][[0, 7, 20]] = np.nan                       # runs that stopped
    result = BatchResult(metrics, np.isfinite(metrics["rms_e_o_window"]), ["completed"] * plan.runs,
                         Ran(plan.runs, 1.0, 1, "test"))
    heat = heatmap_cells(result, grid)
    assert heat["pooled_axes"] == ["object_mass"]
    for i, gamma in enumerate(heat["y_values"]):
        for j, k_p in enumerate(heat["x_values"]):
            runs = [r for r in range(plan.runs) if dict(plan.spec(r).point)["K_p"] == k_p
                    and dict(plan.spec(r).point)["Gamma"] == gamma]
            assert len(runs) == 6
            values = metrics["rms_e_o_window"][runs]
            assert heat["values"][i][j] == np.median(values[np.isfinite(values)])
    points = point_summaries(result, plan)
    assert points[0]["completed"] == 2 and points[2]["completed"] == 2 and points[1]["completed"] == 3


def test_a_sweep_file_names_its_scenario_by_path_and_its_results_folder(tmp_path, capsys, monkeypatch):
    import coopctl.cli as cli
    monkeypatch.setattr(cli, "RESULTS_DIR", tmp_path / "results")
    (tmp_path / "studies").mkdir()
    write_scenario(tmp_path / "studies", scenario_text(('name = "paper"', 'name = "mine"')), "mine")
    path = write_grid(tmp_path / "studies", 'name = "study"\nscenario = "mine.toml"\nruns_per_point = 2\n'
                                            '[axes]\nK_f = [1.0, 4.0]\n')
    assert main(["sweep", str(path), *QUICK]) == 0
    summary = json.loads((tmp_path / "results" / "study-sweep" / "summary.json").read_text())
    assert summary["scenario"] == "mine" and summary["sweep"] == "study" and summary["completed"] == 4
    assert "heatmap" not in summary and not (tmp_path / "results" / "study-sweep" / "sweep_heatmap.png").exists()
    assert "study: 4/4 runs at 2 points" in capsys.readouterr().out


BAD_AXES = [
    ("K_x = [1.0]", "[axes.K_x]", "unknown axis"),
    ("K_p = \"big\"", "[axes.K_p]", "list of numbers"),
    ("K_p = []", "[axes.K_p]", "at least one value"),
    ("K_p = [-1.0, 2.0]", "[axes.K_p]", "values must be positive, got -1"),
    ("K_p = [2.0, 2.0]", "[axes.K_p]", "repeated"),
    ("spread = [0.1, 1.5]", "[axes.spread]", "below 1"),
    ("K_f = [100.0, 1e9]", "[axes.K_f]", "values must be at most 1e8, got 1e9"),
    ("Gamma = [true]", "[axes.Gamma]", "list of numbers"),
]


BAD_KEYS = [
    ('scenario = "paper"\nruns_per_point = "8"\n[axes]\nK_p = [1.0]', "[runs_per_point]", "integer"),
    ('scenario = "paper"\nruns_per_point = 2.5\n[axes]\nK_p = [1.0]', "[runs_per_point]", "integer"),
    ('scenario = "paper"\nruns_per_point = 0\n[axes]\nK_p = [1.0]', "[runs_per_point]", "at least 1"),
    ('scenario = "paper"\nruns_per_point = 2\nseed = -1\n[axes]\nK_p = [1.0]', "[seed]", "at least 0"),
    ('scenario = "paper"\nruns_per_point = 2\nrepeats = 3\n[axes]\nK_p = [1.0]', "[repeats]", "unknown key"),
    ('runs_per_point = 2\n[axes]\nK_p = [1.0]', "[scenario]", "missing key"),
    ('scenario = "paper"\nruns_per_point = 2', "[axes]", "missing table"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]', "[axes]", "at least one axis"),
    ('scenario = "paper"\nruns_per_point = 2\nspread = 0.1\n[axes]\nspread = [0.2]', "[spread]", "also an axis"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]\nK_p = [1.0, 2.0]\nGamma = [0.0]\n[heatmap]\nmetric = "speed"',
     "[heatmap.metric]", "expected one of"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]\nK_p = [1.0, 2.0]\nGamma = [0.0]\n[heatmap]\nx = "K_f"',
     "[heatmap.x]", "expected one of"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]\nK_p = [1.0, 2.0]\nGamma = [0.0]\n[heatmap]\nx = "Gamma"\ny = "Gamma"',
     "[heatmap.y]", "two different axes"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]\nK_p = [1.0, 2.0]\n[heatmap]\nx = "K_p"', "[heatmap]", "two axes"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]\nK_p = [1.0, 2.0]\nGamma = [0.0]\n[heatmap]\nstatistic = "mean"',
     "[heatmap.statistic]", "expected one of"),
    ('scenario = "paper_mass_switch"\nruns_per_point = 2\n[axes]\nobject_mass = [1.0]', "[axes.object_mass]",
     "schedule"),
    ('scenario = "paper_measured_forces"\nruns_per_point = 2\n[axes]\nK_f = [100.0]', "[axes.K_f]",
     'force_law = "integral", which does not use K_f'),
    ('scenario = "missing.toml"\nruns_per_point = 2\n[axes]\nK_p = [1.0]', "[scenario]", "missing.toml does not"),
    ('scenario = "paper"\nruns_per_point = 2\n[axes]\nK_p = [1.0]\n[axes', "grid.toml", "TOML syntax error"),
]


@pytest.mark.parametrize("text, key, reason", BAD_KEYS + [
    (f'scenario = "paper"\nruns_per_point = 2\n[axes]\n{axis}', key, reason) for axis, key, reason in BAD_AXES])
def test_bad_sweep_files_are_refused(text, key, reason, tmp_path, capsys):
    path = write_grid(tmp_path, text)
    status = main(["sweep", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and str(path) in err and key in err and reason in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("options, named", [
    (["--n", "4"], "option --n"), (["--seed", "1"], "option --seed"), (["--spread", "0.1"], "option --spread"),
    (["--gamma", "1"], "option --gamma"), (["--no-adapt"], "[axes.Gamma]"),
])
def test_options_that_the_sweep_file_sets_are_refused(options, named, tmp_path, capsys):
    path = write_grid(tmp_path, GRID.format(n=2))
    status = main(["sweep", str(path), *options, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2 and named in err, err
