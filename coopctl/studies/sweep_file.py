"""Sweep files: a grid of gains, object masses and spreads, each point run on N perturbed
plants (:mod:`coopctl.studies.sweep`), summarised per point and as a heat map over two axes.

A sweep file is TOML::

    name = "gain_study"              # names results/<name>-sweep/ (default: the file name)
    scenario = "paper"               # a scenario name, or a .toml path relative to this file
    runs_per_point = 32              # perturbed plants at each point
    spread = 0.3                     # perturbation of the true parameters, unless an axis
    seed = 0

    [axes]                           # the grid is their product, the last axis varying fastest
    K_p = [5.0, 10.0, 20.0]          # number × I
    Gamma = [0.0, 0.5, 5.0]          # γ, × I on the coupled base set

    [heatmap]                        # optional
    metric = "rms_e_o_window"
    statistic = "median"             # or "p95"
    x = "K_p"
    y = "Gamma"

Axes (:data:`coopctl.studies.sweep.AXES`): ``K_p``, ``K_f`` (> 0, × I), ``Gamma`` (≥ 0),
``object_mass`` (≥ 0, the true mass around which the object is perturbed) and ``spread``
(0 ≤ S < 1). Every key (:mod:`coopctl.studies.sweep_schema`) is checked; the file's errors
are refused together, each naming the file and the key.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import file_kind
from coopctl.scenario.scenario_file import Scenario, read_toml, results_name
from coopctl.scenario.section import Section, collected, depends_on
from coopctl.model_format.limits import MAX_RUNS
from coopctl.studies.run_statistics import statistics
from coopctl.studies.sweep import AXES, METRICS, RunTable, SweepPlan, completed_runs, runs_values
from coopctl.studies.sweep_schema import SWEEP

SWEEP_FILE_KEYS = ("scenario", "runs_per_point", "axes")
"""A TOML file with one of these top-level keys is a sweep file (a scenario has none)."""


@dataclass(frozen=True)
class Heatmap:
    metric: str
    statistic: str
    x: str
    y: str


@dataclass(frozen=True)
class SweepGrid:
    """A sweep file, validated, as plain data."""

    name: str
    source: Path
    scenario: str | Path           # a scenario name or a path
    runs_per_point: int
    spread: float
    seed: int
    axes: tuple[tuple[str, tuple[float, ...]], ...]
    heatmap: Heatmap | None

    def plan(self) -> SweepPlan:
        names = [name for name, _ in self.axes]
        points = tuple(tuple(zip(names, values))
                       for values in itertools.product(*(values for _, values in self.axes)))
        return SweepPlan(points=points, runs_per_point=self.runs_per_point, spread=self.spread,
                         seed=self.seed)

    def check(self, scenario: Scenario) -> None:
        """Refuse axes that would not change what they name in ``scenario``."""
        names = dict(self.axes)
        if "object_mass" in names and len(scenario.plant.object_true.values) > 1:
            raise InputError(self.source, "axes.object_mass",
                             f"scenario {scenario.name} switches its object's mass on a schedule; "
                             "an object_mass axis needs a constant object")
        if "Gamma" in names and not scenario.controller.adaptive:
            raise InputError(self.source, "axes.Gamma", "the runs are non-adaptive (Γ = 0): a Gamma "
                                                        "axis would change nothing")
        if "K_f" in names and scenario.controller.force_law.law != "paper":
            raise InputError(self.source, "axes.K_f", f'scenario {scenario.name} has force_law = '
                                                      f'"{scenario.controller.force_law.law}", which does not use K_f')


def is_sweep_file(name_or_path: str | Path) -> bool:
    """Whether the argument names a readable TOML file with a sweep file's keys."""
    path = Path(name_or_path)
    if file_kind(path) != "a file":
        return False
    try:
        data = read_toml(path, "sweep")
    except InputError:
        return False                     # the scenario loader says what is wrong with it
    return any(key in data for key in SWEEP_FILE_KEYS)


def _axis(section: Section, name: str) -> tuple[float, ...]:
    values = section.vector(name, None)
    if values.size == 0:
        raise section.error(name, "expected at least one value")
    if len(set(values.tolist())) != values.size:
        raise section.error(name, f"repeated values in {values.tolist()}")
    return tuple(values.tolist())


def _scenario(top: Section) -> str | Path:
    reference = top.text("scenario")
    scenario = (top.source.parent / reference) if reference.endswith(".toml") else reference
    kind = file_kind(scenario) if isinstance(scenario, Path) else "a file"
    if kind != "a file":
        raise top.error("scenario", f"scenario file {scenario} " + ("does not exist" if kind is None else f"is {kind}"))
    return scenario


def _axes(top: Section) -> tuple[tuple[str, tuple[float, ...]], ...]:
    section = top.section("axes")
    axes = tuple((axis, section.attempt(_axis, section, axis)) for axis in section.data if axis in AXES)
    if not axes:
        raise top.error("axes", f"expected at least one axis of {', '.join(AXES)}")
    depends_on(*(values for _, values in axes))
    return axes


def _heatmap(top: Section, axes: tuple[tuple[str, tuple[float, ...]], ...] | None) -> Heatmap | None:
    """The heat map over two of the axes (the first two by default), with two or more."""
    depends_on(axes)
    names = [axis for axis, _ in axes]
    if len(axes) < 2:
        if top.has("heatmap"):
            raise top.error("heatmap", f"a heat map needs two axes; [axes] has only {names[0]}")
        return None
    h = top.section("heatmap")
    metric, statistic = h.attempt(h.choice, "metric"), h.attempt(h.choice, "statistic")
    x, y = h.attempt(h.choice, "x", names, names[0]), h.attempt(h.choice, "y", names, names[1])
    if x is not None and x == y:
        raise h.error("y", f"the heat map needs two different axes, got {x} twice")
    depends_on(metric, statistic, x, y)
    return Heatmap(metric=metric, statistic=statistic, x=x, y=y)


def _spread(top: Section, axes: tuple[tuple[str, tuple[float, ...]], ...] | None) -> float:
    spread = top.number("spread")
    if top.has("spread") and axes is not None and "spread" in dict(axes):
        raise top.error("spread", "spread is also an axis: give it in [axes] only")
    return spread


def load_sweep_file(path: str | Path) -> SweepGrid:
    """Read and validate a sweep file (see the module docstring); a file with errors is
    refused with all of them."""
    source = Path(path)
    data = read_toml(source, "sweep")
    with collected() as problems:
        top = Section(data, source, "", SWEEP, problems)
        name = top.attempt(results_name, top)
        scenario = top.attempt(_scenario, top)
        runs_per_point = top.attempt(top.integer, "runs_per_point")
        seed = top.attempt(top.integer, "seed")
        axes = top.attempt(_axes, top)
        spread = top.attempt(_spread, top, axes)
        heatmap = top.attempt(_heatmap, top, axes)
        depends_on(name, scenario, runs_per_point, seed, axes, spread)
        points = int(np.prod([len(values) for _, values in axes]))
        if points * runs_per_point > MAX_RUNS:
            raise top.error("runs_per_point", f"{points} points × {runs_per_point} runs = {points * runs_per_point} "
                                              f"runs: a sweep has at most {MAX_RUNS}")
    return SweepGrid(name=name, source=source, scenario=scenario, runs_per_point=runs_per_point,
                     spread=spread, seed=seed, axes=axes, heatmap=heatmap)


def _point_runs(plan: SweepPlan, p: int) -> range:
    return range(p * plan.runs_per_point, (p + 1) * plan.runs_per_point)


def point_summaries(table: RunTable, plan: SweepPlan) -> list[dict]:
    """Per point: its values, runs completed, and min / median / p95 / max of each metric."""
    return [{"point": p, **dict(point), "runs": plan.runs_per_point,
             "completed": completed_runs(table, [_point_runs(plan, p)]),
             "metrics": {k: statistics(runs_values(table, k, [_point_runs(plan, p)])) for k in METRICS}}
            for p, point in enumerate(plan.points)]


def heatmap_cells(table: RunTable, grid: SweepGrid) -> dict:
    """The heat map's statistic of its metric over the runs of each (x, y) cell: the runs of
    every point with those two values (a cell pools the points of any other axes)."""
    h = grid.heatmap
    plan = grid.plan()
    axes = dict(grid.axes)
    xs, ys = axes[h.x], axes[h.y]
    values = np.full((len(ys), len(xs)), np.nan)
    for i, y in enumerate(ys):
        for j, x in enumerate(xs):
            cell = [_point_runs(plan, p) for p, point in enumerate(plan.points)
                    if dict(point)[h.x] == x and dict(point)[h.y] == y]
            stats = statistics(runs_values(table, h.metric, cell))
            if stats is not None:
                values[i, j] = stats[h.statistic]
    pooled = [name for name in axes if name not in (h.x, h.y)]
    return {"metric": h.metric, "statistic": h.statistic, "x": h.x, "y": h.y,
            "x_values": list(xs), "y_values": list(ys), "pooled_axes": pooled,
            "values": [[None if np.isnan(v) else float(v) for v in row] for row in values]}


def grid_summary(table: RunTable, grid: SweepGrid) -> dict:
    """What a sweep file adds to a sweep's summary: its axes, each point, the heat map."""
    out = {"sweep": grid.name, "sweep_file": str(grid.source), "runs_per_point": grid.runs_per_point,
           "axes": {name: list(values) for name, values in grid.axes},
           "points": point_summaries(table, grid.plan())}
    if grid.heatmap is not None:
        out["heatmap"] = heatmap_cells(table, grid)
    return out
