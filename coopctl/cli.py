"""``coopctl``: run, compare, sweep and plot scenarios, check scenario, sweep and robot files, describe
models, write a scenario's MuJoCo scene (see the README).

Exit status: 0 done, 2 bad input (a file, a key or an option, named in the message),
3 a run that stopped (singular, diverging; its results up to the stop are written),
130 interrupted by Ctrl-C (what was computed is written).
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import threading
import time
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path

from coopctl import __version__
from coopctl.model_format.errors import CoopctlError, log_to_stderr
from coopctl.model_format.limits import MAX_RUNS, MAX_SEED

LOG = logging.getLogger(__name__)
RESULTS_DIR = Path("results")
"""Results go to ./results/ of the working folder unless --out says otherwise."""
EXIT_INPUT, EXIT_STOPPED, EXIT_INTERRUPTED = 2, 3, 130
MAX_RECORD_EVERY, MAX_WORKERS = 10**9, 1024
"""Bounds of integer options, refused as "at most N" (a sweep's: coopctl.model_format.limits)."""


def _delay() -> float:
    """Seconds a bar waits before it shows: 1, or ``TQDM_DELAY`` when set to a number ≥ 0
    (tqdm's own environment overrides give way to explicit arguments, so this one is honoured
    here — a log or a test can ask for the bar at once); any other value is ignored."""
    try:
        delay = float(os.environ.get("TQDM_DELAY", 1.0))
    except ValueError:
        return 1.0
    return delay if 0.0 <= delay < math.inf else 1.0


def _bar(**options):
    """A tqdm bar on stderr, shown once it has lasted :func:`_delay` seconds."""
    from tqdm import tqdm

    return tqdm(delay=_delay(), file=sys.stderr, **options)


def _unless_the_bar_fails(method):
    """A progress bar's method that, should tqdm raise (it reads ``TQDM_*`` settings from the
    environment, and a bad one fails in its updates), turns the bar off with a notice instead
    of stopping the run."""
    def guarded(self, *args):
        if getattr(self, "failed", False):
            return None
        try:
            return method(self, *args)
        except Exception as error:
            from coopctl.model_format.errors import notice

            self.failed = True
            notice(f"progress bar off: tqdm failed ({type(error).__name__}: {error}); check the TQDM_* settings")
    return guarded


class Progress:
    """A progress bar on stderr with the simulated time and an ETA, shown only for runs that
    last longer than :func:`_delay`; tqdm is imported only then (a run of a fraction of a
    second would spend a tenth of it importing tqdm)."""

    def __init__(self, label: str):
        self.label = label
        self.bar = None
        self.started = time.monotonic()

    @_unless_the_bar_fails
    def __call__(self, done: float, total: float) -> None:
        if self.bar is None:
            waited = time.monotonic() - self.started
            if waited < _delay():
                return
            self.bar = _bar(total=total, initial=done, desc=self.label, unit="s",
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:g} s "
                                       "simulated [{elapsed}<{remaining}]")
            if not self.bar.disable:                   # TQDM_DISABLE: a bar without a clock
                self.bar.start_t -= waited             # its elapsed time and delay: the run's
        self.bar.update(done - self.bar.n)

    @_unless_the_bar_fails
    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _overrides(args: argparse.Namespace, adaptive: bool | None = None) -> tuple[dict, dict]:
    """The scenario values the options set (nested like the file) and, by dotted key, the
    option each came from."""
    out: dict = {}
    origins: dict[str, str] = {}

    def put(key: str, value, option: str) -> None:
        *path, last = key.split(".")
        table = out
        for part in path:
            table = table.setdefault(part, {})
        table[last] = value
        origins[key] = option

    if getattr(args, "duration", None) is not None:
        put("duration", args.duration, "--duration")
    if getattr(args, "dt", None) is not None:
        put("dt", args.dt, "--dt")
    if getattr(args, "window", None) is not None:
        put("metrics.window", list(args.window), "--window")
    if adaptive is not None:
        out.setdefault("controller", {})["adaptive"] = adaptive
    elif getattr(args, "no_adapt", False):
        put("controller.adaptive", False, "--no-adapt")
    if getattr(args, "gamma", None) is not None:
        put("controller.Gamma", args.gamma, "--gamma")
    if getattr(args, "kappa", None) is not None:
        put("controller.kappa", args.kappa, "--kappa")
    return out, origins


PLOTS_HINT = "matplotlib is not installed: `pip install 'coopctl[plots]'` (or matplotlib)"


class Figures:
    """A command's figures (:mod:`coopctl.report.figures`), drawn into its results folders, or
    none with ``--no-figures``. A figure that cannot be drawn, for want of matplotlib or
    because it raises, is a notice, not a lost run: the numbers are written all the same,
    and ``coopctl plot`` draws the figures later."""

    def __init__(self, wanted: bool):
        self.wanted = wanted

    def _draw(self, make, folder: Path) -> None:
        """Save the figures ``make(figures module)`` gives into ``folder``."""
        from coopctl.model_format.errors import notice

        if not self.wanted:
            return
        try:
            figures = _figures_module()
        except CoopctlError:
            notice(f"figures not drawn: {PLOTS_HINT}; then `coopctl plot RESULTS_DIR` draws them")
            self.wanted = False                             # said once
            return
        try:
            figures.save(make(figures), folder)
        except Exception as error:
            notice(f"figures not drawn ({error}); the results are written without them")

    def of_run(self, arrays: dict, summary: dict, folder: Path) -> None:
        self._draw(lambda figures: figures.run_figures(arrays, summary), folder)

    def of_comparison(self, adaptive: dict, baseline: dict, name: str, folder: Path) -> None:
        self._draw(lambda figures: figures.comparison_figures(adaptive, baseline, name), folder)

    def of_plants(self, runs: dict, name: str, folder: Path) -> None:
        self._draw(lambda figures: figures.plants_figures(runs, name), folder)

    def of_sweep(self, histograms: dict, summary: dict, folder: Path) -> None:
        self._draw(lambda figures: figures.sweep_figures(histograms, summary), folder)


def _figures_module():
    """:mod:`coopctl.report.figures`; without matplotlib, bad input that says how to get it."""
    import importlib

    try:
        return importlib.import_module("coopctl.report.figures")
    except ModuleNotFoundError as error:
        if not (error.name or "").startswith("matplotlib"):
            raise
        raise CoopctlError(f"cannot draw figures: {PLOTS_HINT}") from None


def _load(args: argparse.Namespace, adaptive: bool | None = None):
    from coopctl.scenario.scenario_file import load_scenario

    overrides, origins = _overrides(args, adaptive)
    return load_scenario(args.scenario, overrides, origins)


def _folder(path: Path, kind: str, from_option: bool):
    from coopctl.report.output_folder import OutputFolder

    return OutputFolder(path, kind, "--out" if from_option else None)


def _run_one(scenario, folder, started: float, args: argparse.Namespace, stop,
             figures: Figures) -> tuple[dict, dict]:
    """Set up, simulate and write one run; its summary and the arrays written."""
    from coopctl.report.results import write_results
    from coopctl.sim.setup import setup

    simulate = _plant_simulation(scenario, args)
    set_up = time.perf_counter()
    prepared = setup(scenario)
    LOG.debug("%s set up (models loaded, closed loop compiled or loaded) in %.3g s", scenario.name,
              time.perf_counter() - set_up)
    bar = Progress(f"{scenario.name}{'' if scenario.controller.adaptive else ' (non-adaptive)'}")
    try:
        result = simulate(prepared, progress=bar, record_every=args.record_every, stop=stop)
    finally:
        bar.close()
    data, arrays = write_results(result, folder, started,
                                 figures=figures.of_run,
                                 report=lambda summary: _print_summary(summary, folder.path),
                                 provenance=_provenance(scenario, args, getattr(args, "plant", "model")))
    print(f"  {'whole command, figures included [s]':<34} {data['total_time_s']:.4g}")
    return data, arrays


def _provenance(scenario, args: argparse.Namespace, plant: str, sweep_file: Path | None = None) -> dict:
    """Where the results of ``scenario`` come from (:mod:`coopctl.report.provenance`)."""
    from coopctl.report.provenance import provenance

    return provenance(scenario, args.command_line, args.started_utc, plant, sweep_file)


def _fmt(value) -> str:
    return "—" if value is None else f"{value:.4g}"


def _ratios(runs: dict, first, keys: Sequence[str]) -> dict:
    """Each run's metrics ``keys`` over the run ``first``'s (None where either is missing)."""
    return {run: {key: (data[key] / runs[first][key] if data[key] is not None and runs[first][key] else None)
                  for key in keys} for run, data in runs.items() if run != first}


def _print_summary(data: dict, out: Path) -> None:
    import numpy as np

    print(f"{data['scenario']} ({'adaptive, Γ = ' + str(data['Gamma']) if data['adaptive'] else 'non-adaptive'}"
          f", κ {data['kappa']}): {data['message']}")
    w0, w1 = data["window_s"]
    rows = [("max ‖e_o‖, last half", data["max_e_o_last_half"]),
            ("RMS ‖e_o‖, last half", data["rms_e_o_last_half"]),
            (f"max ‖e_o‖ over [{w0:g}, {w1:g}] s", data["max_e_o_window"]),
            (f"RMS ‖e_o‖ over [{w0:g}, {w1:g}] s", data["rms_e_o_window"]),
            ("max ‖e_I‖ after 1 s [N]", data["max_e_I_after_1s"]),
            ("max closure residual", data["max_closure_residual"]),
            ("max cond(J_e)", data["max_cond_J_e"]),
            ("rollout wall time [s]", data["wall_time_s"]),
            ("simulated s per wall s", data["sim_seconds_per_wall_second"])]
    for label, value in rows + _plant_rows(data):
        print(f"  {label:<34} {_fmt(value)}")
    settled = data["max_abs_tau_after_1s"] is not None
    tau = (data["max_abs_tau_after_1s"] if settled else data["max_abs_tau"]) or []     # rows of the robots' sizes
    when = "after 1 s" if settled else "(whole run)"
    for i, row in enumerate(tau):
        print(f"  {f'max |τ| robot {i + 1} {when} [N m]':<34} " + "  ".join(f"{v:8.3g}" for v in row))
    if data.get("required_wheel_friction") is not None:
        print(f"  {'required wheel μ per robot':<34} {_friction(data['required_wheel_friction'])}")
    if data["record_every"] > 1:
        print(f"  kept every {data['record_every']}th of {data['steps']} steps ({data['records']} records)")
    traction = _traction_line(data)
    if traction:
        print(f"  {traction}")
    print(f"  results in {out}", flush=True)


def _friction(values: Sequence[float | None] | None) -> str:
    """Required μ per robot (MODEL §10): a wheel that would lift as "lifts"."""
    return "—" if values is None else "  ".join("lifts" if v is None else f"{v:.3g}" for v in values)


def _traction_line(data: dict) -> str | None:
    """One line when the model plant's wheels need more friction than the scenario's tyres give."""
    need, mu = data.get("required_wheel_friction"), data.get("wheel_friction")
    if data.get("plant", "model") != "model" or need is None or mu is None:
        return None
    short = [(i, v) for i, v in enumerate(need) if v is None or v > mu]
    if not short:
        return None
    told = ", ".join(f"robot {i + 1} {'a wheel would lift' if v is None else f'μ {v:.3g}'}" for i, v in short)
    return (f"the motion needs more traction than the scenario's wheel_friction μ = {mu:g} gives ({told}): "
            f"real tyres would slip (the model plant's wheels roll at any traction)")


def _exit_status(summaries: list[dict], stop=None) -> int:
    """0, 3 (a run stopped) or 128 + the signal that interrupted the command (``stop``, the
    rollouts' stop event: 130 for Ctrl-C), even when it came after the last rollout."""
    from coopctl.model_format.interrupt import exit_status

    if stop is not None and stop.is_set():
        return exit_status(stop.signal)
    if any(d["interrupted"] for d in summaries):
        return EXIT_INTERRUPTED
    return EXIT_STOPPED if any(not d["completed"] for d in summaries) else 0


def _run(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    from coopctl.sim.rollout import sigint_stops

    scenario = _load(args)
    out = Path(args.out) if args.out else RESULTS_DIR / _run_name(scenario, args.plant, args.force)
    folder = _folder(out, "run", bool(args.out))
    with sigint_stops() as stop:
        data, _ = _run_one(scenario, folder, started, args, stop, Figures(not args.no_figures))
    if not data["completed"]:
        print(f"error: {data['message']}; partial results in {folder.path}", file=sys.stderr)
    return _exit_status([data], stop)


def _compare(args: argparse.Namespace) -> int:
    return _compare_with(args, time.perf_counter(), Figures(not args.no_figures))


def _compare_with(args: argparse.Namespace, started: float, figures: Figures) -> int:
    from coopctl.sim.rollout import sigint_stops

    if args.plants or args.no_adapt:
        return _compare_plants(args, started, figures)
    root = Path(args.out) if args.out else RESULTS_DIR
    scenarios = {adaptive: _load(args, adaptive) for adaptive in (True, False)}
    name = scenarios[True].name
    folders = {adaptive: _folder(root / _run_name(scenarios[adaptive], args.plant, args.force), "run",
                                 bool(args.out)) for adaptive in (True, False)}
    compare_folder = _folder(root / f"{_run_name(scenarios[True], args.plant, args.force)}-compare", "compare",
                             bool(args.out))
    runs, arrays = {}, {}
    with sigint_stops() as stop:
        for adaptive in (True, False):
            if stop.is_set():
                break
            runs[adaptive], arrays[adaptive] = _run_one(scenarios[adaptive], folders[adaptive], started,
                                                        args, stop, figures)
    if len(runs) < 2:
        return _exit_status(list(runs.values()), stop)
    a, b = runs[True], runs[False]
    ratio = _ratios(runs, False, ("max_e_o_last_half", "rms_e_o_last_half", "max_e_o_window",
                                  "rms_e_o_window", "max_e_I_after_1s"))[True]
    comparison = {"scenario": name,
                  "adaptive": os.path.relpath(folders[True].path, compare_folder.path),
                  "non_adaptive": os.path.relpath(folders[False].path, compare_folder.path),
                  "ratio_adaptive_to_non_adaptive": ratio,
                  "adaptive_summary": a, "non_adaptive_summary": b}

    def write(folder: Path) -> None:
        (folder / "comparison.json").write_text(json.dumps(comparison, indent=1) + "\n", encoding="utf-8")
        figures.of_comparison(arrays[True], arrays[False], name, folder)

    compare_folder.write(write)
    w0, w1 = a["window_s"]
    print(f"{name}: adaptive / non-adaptive over [{w0:g}, {w1:g}] s: "
          f"RMS ‖e_o‖ {_fmt(a['rms_e_o_window'])} / {_fmt(b['rms_e_o_window'])} = "
          f"{_fmt(ratio['rms_e_o_window'])}, max ‖e_o‖ {_fmt(a['max_e_o_window'])} / "
          f"{_fmt(b['max_e_o_window'])} = {_fmt(ratio['max_e_o_window'])}; figures in {compare_folder.path}")
    return _exit_status([a, b], stop)


class RunsProgress:
    """A progress bar on stderr of the runs of a sweep done, shown only for sweeps that last
    longer than a second; told from any thread."""

    def __init__(self, label: str, total: int):
        self.bar = None
        self.lock = threading.Lock()
        self._start(label, total)

    @_unless_the_bar_fails
    def _start(self, label: str, total: int) -> None:
        self.bar = _bar(total=total, desc=label, unit="run")

    @_unless_the_bar_fails
    def __call__(self, runs: int) -> None:
        with self.lock:
            self.bar.update(runs)

    @_unless_the_bar_fails
    def close(self) -> None:
        self.bar.close()


SWEEP_DEFAULTS = {"n": 256, "spread": 0.3, "seed": 0, "threads": 2}


def _sweep_plan(args: argparse.Namespace):
    """The sweep file named by the argument (None for a scenario), the scenario, the plan."""
    from coopctl.model_format.errors import InputError
    from coopctl.scenario.scenario_file import load_scenario
    from coopctl.studies.sweep import SweepPlan
    from coopctl.studies.sweep_file import is_sweep_file, load_sweep_file

    if args.workers is not None and args.dask != "local":
        raise InputError("option --workers", None, "sets the worker processes of a local cluster: "
                                                   "give it with --dask local")
    if args.threads is not None and args.dask is not None:
        raise InputError("option --threads", None, "with --dask the cluster's workers run the runs "
                                                   "(--workers N for a local cluster)")
    grid = load_sweep_file(args.scenario) if is_sweep_file(args.scenario) else None
    if grid is None:
        n, spread, seed = (SWEEP_DEFAULTS[k] if getattr(args, k) is None else getattr(args, k)
                           for k in ("n", "spread", "seed"))
        return None, _load(args), SweepPlan(((),), n, spread, seed)
    for option, key in (("n", "runs_per_point"), ("spread", "spread"), ("seed", "seed")):
        if getattr(args, option) is not None:
            raise InputError(f"option --{option}", None, f"the sweep file {grid.source} sets {key}: "
                                                         "change it there")
    if args.gamma is not None and "Gamma" in dict(grid.axes):
        raise InputError("option --gamma", None, f"the sweep file {grid.source} has a Gamma axis")
    overrides, origins = _overrides(args)
    scenario = load_scenario(grid.scenario, overrides, origins)
    grid.check(scenario)
    return grid, scenario, grid.plan()


def _sweep_runs(args: argparse.Namespace, prepared, plan, stop, progress, sink):
    """The runs of a plan on threads, or on a Dask cluster (``--dask``), handed to ``sink``."""
    if args.dask is None:
        from coopctl.studies.sweep import run_plan

        return run_plan(prepared, plan, args.threads or SWEEP_DEFAULTS["threads"], stop, progress=progress,
                        sink=sink)
    from coopctl.studies.dask_sweep import dask_client, run_plan_on_cluster

    with dask_client(args.dask, args.workers) as (client, runner):
        return run_plan_on_cluster(client, prepared, plan, stop, progress=progress, runner=runner, sink=sink)


def _sweep(args: argparse.Namespace) -> int:
    return _sweep_with(args, Figures(not args.no_figures))


def _sweep_with(args: argparse.Namespace, figures: Figures) -> int:
    from coopctl.sim.rollout import sigint_stops
    from coopctl.sim.setup import setup
    from coopctl.sim.simulate import check_model_plant_law
    from coopctl.studies.run_records import RunRecords, check_room
    from coopctl.studies.sweep import METRICS, sweep_histograms, sweep_summary
    from coopctl.studies.sweep_file import grid_summary

    grid, scenario, plan = _sweep_plan(args)
    check_model_plant_law(scenario)
    name = grid.name if grid is not None else scenario.name
    out = Path(args.out) if args.out else RESULTS_DIR / f"{name}-sweep"
    folder = _folder(out, "sweep", bool(args.out))
    check_room(folder.path, plan)
    prepared = setup(scenario)
    summary, stop = {}, None

    def write(tmp: Path) -> None:                   # the runs stream into the staging folder
        nonlocal stop
        bar = RunsProgress(name, plan.runs)
        with RunRecords(tmp / "sweep.csv", plan) as records:
            try:
                with sigint_stops() as stop:
                    ran = _sweep_runs(args, prepared, plan, stop, bar, records.append)
            finally:
                bar.close()
            summary.update(sweep_summary(records, ran, scenario, plan))
            if grid is not None:
                summary.update(grid_summary(records, grid))
            summary["interrupted"] = stop.is_set()
            summary["provenance"] = _provenance(scenario, args, "model", grid.source if grid is not None else None)
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
            figures.of_sweep(sweep_histograms(records, plan.runs), summary, tmp)

    folder.write(write)
    spread = (f"spread {', '.join(f'{s:g}' for s in summary['axes']['spread'])}"
              if grid is not None and "spread" in summary["axes"] else f"±{100 * plan.spread:.0f} %")
    points = f" at {len(plan.points)} points" if grid is not None else ""
    print(f"{name}: {summary['completed']}/{summary['runs']} runs{points} completed, true parameters "
          f"{spread}, {summary['runs_per_second']:.1f} runs/s on {summary['runner']}")
    print(f"  {'metric':<24} {'min':>9} {'median':>9} {'p95':>9} {'max':>9}")
    for key in METRICS:
        st = summary["metrics"][key]
        if st:
            print(f"  {key:<24} {st['min']:9.4g} {st['median']:9.4g} {st['p95']:9.4g} {st['max']:9.4g}")
    print(f"  results in {folder.path}")
    if stop.is_set():
        return _exit_status([], stop)
    return 0 if summary["completed"] == summary["runs"] else EXIT_STOPPED


def _dask_option(text: str) -> str:
    from coopctl.studies.dask_sweep import dask_address

    try:
        return dask_address(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _read_comparison(folder: Path, parse):
    """``parse`` of a comparison folder's ``comparison.json``; a missing file or field is
    refused naming the file."""
    from coopctl.model_format.errors import InputError

    from coopctl.model_format.input_file import read_json

    path = folder / "comparison.json"
    try:
        return parse(read_json(path, "comparison"))
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise InputError(path, None, f"unreadable comparison ({error})") from None


def _plot(args: argparse.Namespace) -> int:
    from coopctl.model_format.errors import InputError
    from coopctl.report.output_folder import OutputFolder, results_kind
    from coopctl.report.results import read_results

    from coopctl.model_format.files import file_kind

    folder = Path(args.results)
    kind = file_kind(folder)
    if kind != "a folder":
        raise InputError(folder, None, "not a results folder: no such folder" if kind is None
                         else f"is {kind}, not a results folder")
    kind = results_kind(folder)
    if kind not in ("run", "compare", "plants", "sweep"):
        raise InputError(folder, None, "not a results folder written by `coopctl run`, `compare` or `sweep`")
    figures = _figures_module()
    if kind == "plants":
        return _plot_plants(folder, figures)
    if kind == "sweep":
        from coopctl.report.results import read_sweep

        histograms, summary = read_sweep(folder)
        written = OutputFolder(folder, "sweep", None).update(
            lambda tmp: figures.save(figures.sweep_figures(histograms, summary), tmp))
    elif kind == "compare":
        runs, name = _read_comparison(folder, lambda c: ([folder / c[key] for key in ("adaptive", "non_adaptive")],
                                                          str(c["scenario"])))
        arrays = [read_results(run)[0] for run in runs]
        written = OutputFolder(folder, "compare", None).update(
            lambda tmp: figures.save(figures.comparison_figures(arrays[0], arrays[1], name), tmp))
    else:
        arrays, data = read_results(folder)
        written = OutputFolder(folder, "run", None).update(
            lambda tmp: figures.save(figures.run_figures(arrays, data), tmp))
    for path in written:
        print(path)
    return 0


PLANTS = ("model", "mujoco")
MUJOCO_HINT = "the MuJoCo plant needs the mujoco package: `pip install 'coopctl[mujoco]'` (or mujoco)"


def _mujoco(module: str):
    """``coopctl.sim.mujoco.<module>``, or a one-line error when mujoco is not installed."""
    import importlib

    try:
        return importlib.import_module(f"coopctl.sim.mujoco.{module}")
    except ModuleNotFoundError as error:
        if not (error.name or "").startswith("mujoco"):
            raise
        raise CoopctlError(MUJOCO_HINT) from None


def _plant_force(plant: str, force: str | None) -> str:
    """Where the controller's λ_I comes from: the model plant's is always the model's."""
    from coopctl.model_format.errors import InputError

    if plant == "model" and force not in (None, "model"):
        raise InputError("option --force", None, "the model plant has no force sensors: "
                                                 f"--force {force} needs --plant mujoco")
    return force or "model"


def _plant_simulation(scenario, args: argparse.Namespace):
    """The run function of ``args.plant`` with its force source, after the checks that need
    no set-up (so that a refusal costs no compilation)."""
    from functools import partial

    plant = getattr(args, "plant", "model")
    force = _plant_force(plant, getattr(args, "force", None))
    if plant == "model":
        from coopctl.sim.simulate import check_model_plant_law, simulate

        check_model_plant_law(scenario)
        return simulate
    from coopctl.sim.mujoco.chunk_source import check_force

    check_force(scenario, force)
    return partial(_mujoco("simulate").simulate_mujoco, force=force)


def _plant_suffix(plant: str, force: str | None) -> str:
    return "" if plant == "model" else f"-{plant}" + ("" if _plant_force(plant, force) == "model" else f"-{force}")


def _run_name(scenario, plant: str, force: str | None) -> str:
    """The default results folder's name: ``<scenario>[-noadapt][-mujoco[-measured]]``."""
    return f"{scenario.name}{'' if scenario.controller.adaptive else '-noadapt'}{_plant_suffix(plant, force)}"


def _plant_rows(data: dict) -> list[tuple[str, object]]:
    """The summary rows of what only a plant other than the model measures."""
    if data.get("plant", "model") == "model":
        return []
    return [("max lateral slip [m/s]", data["max_lateral_slip"]),
            ("max platform tilt [rad]", data["max_tilt"]),
            ("max wheel slip [m/s]", data["max_wheel_slip"]),
            ("max wheel friction used, |f_t|/f_n", data["max_wheel_friction"]),
            ("min wheel load [N]", data["min_wheel_load"]),
            ("max ‖e_I‖ after 1 s, sensors [N]", data["max_e_I_measured_after_1s"])]


def _plants_label(data: dict) -> str:
    return data["plant"] if data["plant"] == "model" else f"{data['plant']}, λ_I {data['force']}"


def _compare_plants(args: argparse.Namespace, started: float, figures: Figures) -> int:
    """``compare --plants A,B``: the scenario on each plant, and one figure of them all."""
    from coopctl.model_format.errors import InputError
    from coopctl.sim.rollout import sigint_stops

    if not args.plants:
        raise InputError("option --no-adapt", None, "compare runs the adaptive and the non-adaptive "
                                                    "controller already; --no-adapt goes with --plants")
    scenario = _load(args)
    root = Path(args.out) if args.out else RESULTS_DIR
    forces = {plant: _plant_force(plant, args.force if plant != "model" else None) for plant in args.plants}
    for plant in args.plants:
        _plant_simulation(scenario, argparse.Namespace(plant=plant, force=forces[plant]))
    folders = {plant: _folder(root / _run_name(scenario, plant, forces[plant]), "run", bool(args.out))
               for plant in args.plants}
    compare_folder = _folder(root / f"{_run_name(scenario, 'model', None)}-plants", "plants", bool(args.out))
    runs: dict[str, dict] = {}
    arrays: dict[str, dict] = {}
    with sigint_stops() as stop:
        for plant in args.plants:
            if stop.is_set():
                break
            run_args = argparse.Namespace(**{**vars(args), "plant": plant, "force": forces[plant]})
            runs[plant], arrays[plant] = _run_one(scenario, folders[plant], started, run_args, stop, figures)
    if len(runs) < len(args.plants):
        return _exit_status(list(runs.values()), stop)
    first = args.plants[0]
    keys = ("max_e_o_window", "rms_e_o_window", "max_e_I_after_1s", "max_closure_residual")
    comparison = {
        "scenario": scenario.name, "kind": "plants",
        "plants": {plant: os.path.relpath(folders[plant].path, compare_folder.path) for plant in args.plants},
        f"ratio_to_{first}": _ratios(runs, first, keys),
        "summaries": runs}
    def write(folder: Path) -> None:
        (folder / "comparison.json").write_text(json.dumps(comparison, indent=1) + "\n", encoding="utf-8")
        figures.of_plants({_plants_label(runs[p]): arrays[p] for p in args.plants}, scenario.name, folder)

    compare_folder.write(write)
    w0, w1 = runs[first]["window_s"]
    print(f"{scenario.name} on " + ", ".join(_plants_label(runs[p]) for p in args.plants)
          + f": max ‖e_o‖ over [{w0:g}, {w1:g}] s " + " / ".join(_fmt(runs[p]["max_e_o_window"]) for p in args.plants)
          + ", max ‖e_I‖ after 1 s " + " / ".join(_fmt(runs[p]["max_e_I_after_1s"]) for p in args.plants)
          + ", wheels' μ per robot (required on the model, |f_t|/f_n used on MuJoCo) "
          + " / ".join(_friction(runs[p].get("required_wheel_friction")) for p in args.plants)
          + f"; figure in {compare_folder.path}")
    return _exit_status(list(runs.values()), stop)


def _plot_plants(folder: Path, figures) -> int:
    """Redraw a comparison of plants from the runs it names (paths relative to it)."""
    from coopctl.report.output_folder import OutputFolder
    from coopctl.report.results import read_results

    runs, name = _read_comparison(folder, lambda c: (
        {_plants_label(c["summaries"][plant]): folder / relative for plant, relative in c["plants"].items()},
        str(c["scenario"])))
    arrays = {label: read_results(run)[0] for label, run in runs.items()}
    for written in OutputFolder(folder, "plants", None).update(
            lambda tmp: figures.save(figures.plants_figures(arrays, name), tmp)):
        print(written)
    return 0


def _mjcf(args: argparse.Namespace) -> int:
    """``coopctl mjcf SCENARIO [--out FILE]``: the scenario's MuJoCo scene at t = 0;
    ``coopctl mjcf --robot ROBOT [--out FILE]``: one robot alone at its home configuration."""
    from coopctl.model_format.errors import InputError
    from coopctl.model_format.files import check_output_file, write_atomically
    from coopctl.sim.mujoco.mjcf import MJCF_HEADER

    if (args.scenario is None) == (args.robot is None):
        raise InputError("option --robot", None, "give a scenario, or --robot ROBOT for one robot alone")
    out = Path(args.out) if args.out else None
    if out is not None:
        check_output_file(out, MJCF_HEADER, "coopctl mjcf")
    if args.robot is not None:
        from coopctl.model.body_tree import body_tree
        from coopctl.model.robot import load_robot
        from coopctl.sim.mujoco.mjcf import SceneRobot, scene_mjcf

        rob = load_robot(args.robot)
        tree = body_tree(rob)
        scene = scene_mjcf([SceneRobot(tree, rob.standard_defaults(), tree.home())],
                           title=f"the model of {rob.name} ({rob.directory})")
        what = f"robot {rob.name} alone, at its home configuration"
    else:
        from coopctl.sim.mujoco.from_scenario import scenario_scene
        from coopctl.sim.setup import setup

        scenario = _load(args)
        scene = scenario_scene(setup(scenario))
        what = f"{scene.robots} robots and the object of {scenario.name}, at the initial closure"
    if out is None:
        sys.stdout.write(scene.xml)
        return 0
    write_atomically(out, scene.xml.encode())
    print(f"wrote {out}: {what}")
    for change in scene.changes:
        print(f"  changed for MuJoCo: {change}")
    return 0


def _check(args: argparse.Namespace) -> int:
    """``coopctl check FILE``: a scenario or sweep file validated — loaded, its poses solved,
    its structure checked, nothing compiled or run; a robot file by the generator's reader."""
    from coopctl.model_format.robot_file import check_robot_file, robot_file_tables
    from coopctl.scenario.schema import SCENARIO
    from coopctl.scenario.scenario_file import load_scenario
    from coopctl.sim.setup import setup
    from coopctl.sim.simulate import check_model_plant_law
    from coopctl.studies.sweep_file import is_sweep_file, load_sweep_file

    tables = robot_file_tables(args.file)
    if tables is not None and not set(tables) & (set(SCENARIO.names()) - {"name", "description"}):
        checked = check_robot_file(args.file)
        print(checked.stdout, end="")
        print(checked.stderr, end="", file=sys.stderr)
        return checked.returncode
    grid = load_sweep_file(args.file) if is_sweep_file(args.file) else None
    scenario = load_scenario(args.file if grid is None else grid.scenario)
    if grid is not None:
        grid.check(scenario)
    check_model_plant_law(scenario)
    setup(scenario, compile=False)
    about = (f"scenario {scenario.name} ({scenario.source}): {scenario.m} robots, {scenario.duration:g} s "
             f"at dt = {scenario.dt:g} s")
    if grid is None:
        print(f"ok: {about}")
    else:
        print(f"ok: sweep file {grid.name} ({grid.source}): {len(grid.plan().points)} points × "
              f"{grid.runs_per_point} runs of {about}")
    return 0


def _export_controller(args: argparse.Namespace) -> int:
    """``coopctl export-controller SCENARIO --out DIR``: the scenario's controller as a C package."""
    from coopctl.deploy.example_run import RecordingStopped
    from coopctl.deploy.export import export_controller

    scenario = _load(args)
    try:
        out = export_controller(scenario, args.out, option="--out")
    except RecordingStopped as stopped:
        print(f"error: {stopped}", file=sys.stderr)
        return EXIT_STOPPED
    print(f"wrote {out}: the controller of {scenario.name} as C; `make -C {out} check` builds it and "
          "checks it against Python")
    return 0


def _plants(text: str) -> list[str]:
    """An argparse type: distinct plants, comma-separated (at least two)."""
    plants = [p.strip() for p in text.split(",") if p.strip()]
    unknown = [p for p in plants if p not in PLANTS]
    if unknown or len(plants) < 2 or len(set(plants)) != len(plants):
        raise argparse.ArgumentTypeError(f"expected two or more distinct plants of {', '.join(PLANTS)}, "
                                         f"comma-separated (e.g. model,mujoco), got {text!r}")
    return plants


def _plant_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plant", choices=PLANTS, default="model",
                        help="what the controller drives: the model (default) or MuJoCo")
    parser.add_argument("--force", choices=("model", "measured"),
                        help="MuJoCo: the controller's internal force from the model at the measured "
                             "state (default) or from the wrist sensors (the grasp constraint forces)")


def _identify_commands():
    """:mod:`coopctl.report.identify_commands`, imported when one of its commands runs."""
    from coopctl.report import identify_commands

    return identify_commands


def _info(args: argparse.Namespace) -> int:
    import numpy as np

    from coopctl.model.robot import load_robot

    rob = load_robot(args.robot)
    print(f"{rob.name}: {rob.manifest['description']}")
    print(f"  model {rob.directory}, library {rob.library}")
    print(f"  quasi-velocities {rob.quasi_velocities}: zeta_dot = [{', '.join(rob.zeta_dot_names)}]")
    print("  geometry: " + ", ".join(f"{k} = {v:g}" for k, v in rob.geometry.items()))
    print(f"  {rob.dims.standard} standard parameters -> {rob.dims.base} base parameters "
          "(value for the robot file's inertials):")
    base = rob.to_base(rob.standard_defaults())
    for (name, definition), value in zip(rob.base_definitions.items(), base):
        print(f"    {name:<20} = {value:10.4g}   {definition}")
    rng = np.random.default_rng(0)
    q, zd = rng.normal(size=rob.dims.coordinates), rng.normal(size=rob.dims.quasi_velocities)
    p = rob.standard_defaults()
    print("  per-call time from Python (median of 5 x 2000 calls):")
    # the gripper's Jacobian: J_e of a two-link robot, the 6-D one of a URDF robot (MODEL §9)
    jacobian = ("J_e", lambda: rob.J_e(q)) if "J_e" in rob.functions else \
        ("gripper_jacobian", lambda: rob.gripper_jacobian(q))
    for name, call in (("M1", lambda: rob.M1(q, p)), ("C1", lambda: rob.C1(q, zd, p)),
                       ("Y", lambda: rob.Y(q, zd, zd, zd)), jacobian):
        times = []
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(2000):
                call()
            times.append((time.perf_counter() - start) / 2000)
        count = rob.manifest["functions"][f"{rob.name}_{name}"]["n_instructions"]
        print(f"    {name:<4} {np.median(times) * 1e6:6.2f} us   ({count} instructions)")
    return 0


def _number(kind: type, minimum: float | None = None, strict: bool = False, below: float | None = None,
            most: int | None = None):
    """An argparse type: a finite number of ``kind`` above ``minimum`` (and below ``below``, or
    at most ``most``)."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, "
                                             f"got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
        if minimum is not None and (value <= minimum if strict else value < minimum):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '≥'} {minimum:g}, got {text}")
        if below is not None and value >= below:
            raise argparse.ArgumentTypeError(f"must be < {below:g}, got {text}")
        if most is not None and value > most:
            raise argparse.ArgumentTypeError(f"must be at most {most}, got {text[:40]}")
        return value
    return parse


def _scenario_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="a shipped scenario's name or a path to a TOML file")
    parser.add_argument("--duration", type=_number(float, 0.0, strict=True),
                        help="simulated seconds (default: the scenario's)")
    parser.add_argument("--dt", type=_number(float, 0.0, strict=True),
                        help="RK4 step [s] (default: the scenario's)")
    parser.add_argument("--window", type=_number(float, 0.0), nargs=2, metavar=("START", "END"),
                        help="window of the max/RMS ‖e_o‖ metrics [s] (default: the scenario's)")
    parser.add_argument("--gamma", type=_number(float, 0.0),
                        help="adaptation gain Γ (× I on the coupled base set)")
    parser.add_argument("--kappa", choices=("paper", "off", "model"), help="internal-force feed-forward")
    parser.add_argument("--out", help="output folder (new, empty, or written by coopctl before)")


def _record_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--record-every", type=_number(int, 1, most=MAX_RECORD_EVERY), default=1, metavar="N",
                        help="keep every N-th step in trajectory.npz (default 1; metrics count every step)")
    _figures_option(parser, "write no figures (`coopctl plot` draws them later)")


def _figures_option(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--no-figures", action="store_true", help=help_text)


def _verbosity_options(parser: argparse.ArgumentParser, defaults: bool) -> None:
    """-q and -v; on a command without defaults, so that they do not undo the same options
    given before the command (``coopctl -q run …``)."""
    kept = {} if defaults else {"default": argparse.SUPPRESS}
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-q", "--quiet", action="store_true", help="show no notices, only errors", **kept)
    group.add_argument("-v", "--verbose", action="store_true", help="show debug messages too", **kept)


def main(argv: list[str] | None = None) -> int:
    """``coopctl ARGV``: its exit status. No terminal, locale or signal costs a result: output
    that cannot be written or encoded is given up or replaced (:mod:`coopctl.model_format.terminal`),
    SIGTERM and SIGHUP stop the command as Ctrl-C does (:mod:`coopctl.model_format.interrupt`)."""
    from coopctl.model_format.interrupt import signals_interrupt
    from coopctl.model_format.terminal import guarded_streams

    with guarded_streams(), signals_interrupt():
        return _command(argv)


def _command(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog="coopctl", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"coopctl {__version__}")
    _verbosity_options(parser, defaults=True)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="simulate a scenario, write results and figures")
    _scenario_options(run)
    _record_option(run)
    run.add_argument("--no-adapt", action="store_true", help="non-adaptive baseline (Γ = 0)")
    _plant_options(run)
    run.set_defaults(run=_run)
    compare = commands.add_parser("compare", help="adaptive vs non-adaptive on the same plant")
    _scenario_options(compare)
    _record_option(compare)
    _plant_options(compare)
    compare.add_argument("--plants", type=_plants, metavar="A,B",
                         help="instead: the scenario on each of these plants (e.g. model,mujoco), one figure")
    compare.add_argument("--no-adapt", action="store_true", help="with --plants: the non-adaptive baseline")
    compare.set_defaults(run=_compare)
    sweep = commands.add_parser("sweep", help="many runs with randomly perturbed true parameters, "
                                              "or a grid of them (a sweep file)")
    _scenario_options(sweep)
    sweep.add_argument("--n", type=_number(int, 1, most=MAX_RUNS), help=f"number of runs (default 256, at most {MAX_RUNS})")
    sweep.add_argument("--spread", type=_number(float, 0.0, below=1.0),
                       help="relative perturbation, 0 ≤ S < 1 (default 0.3)")
    sweep.add_argument("--seed", type=_number(int, 0, most=MAX_SEED), help="random seed ≥ 0 (default 0)")
    sweep.add_argument("--threads", type=_number(int, 1, most=MAX_WORKERS), help="threads (default 2)")
    sweep.add_argument("--dask", type=_dask_option, metavar="ADDRESS",
                       help="run on Dask: `local` (a cluster of worker processes on this machine) "
                            "or a scheduler's tcp://HOST:PORT")
    sweep.add_argument("--workers", type=_number(int, 1, most=MAX_WORKERS),
                       help="worker processes of --dask local (default: one per core)")
    sweep.add_argument("--no-adapt", action="store_true", help="non-adaptive baseline (Γ = 0)")
    _figures_option(sweep, "write no histograms or heat map")
    sweep.set_defaults(run=_sweep)
    plot = commands.add_parser("plot", help="redraw the figures of a results folder")
    plot.add_argument("results", help="a results folder (of run, compare or sweep)")
    plot.set_defaults(run=_plot)
    info = commands.add_parser("info", help="describe a generated robot model")
    info.add_argument("robot", nargs="?", default="paper",
                      help="a model name under generated/ or a model folder (default paper)")
    info.set_defaults(run=_info)
    mjcf = commands.add_parser("mjcf", help="write a scenario's MuJoCo scene (MJCF) at t = 0, or one robot's")
    mjcf.add_argument("scenario", nargs="?", help="a shipped scenario's name or a path to a TOML file")
    mjcf.add_argument("--robot", help="instead: one robot alone (a generated model's name or folder)")
    mjcf.add_argument("--out", help="output file (default: standard output)")
    mjcf.set_defaults(run=_mjcf)
    export = commands.add_parser("export-controller", help="write a scenario's controller as a C package "
                                                           "(sources, build files, an example)")
    export.add_argument("scenario", help="a shipped scenario's name or a path to a TOML file")
    export.add_argument("--out", required=True, help="the package's folder (new, empty, or written by coopctl before)")
    export.set_defaults(run=_export_controller)
    check = commands.add_parser("check", help="validate a scenario, sweep or robot file without running or "
                                              "generating anything")
    check.add_argument("file", help="a shipped scenario's name, a scenario file, a sweep file or a robot file")
    check.set_defaults(run=_check)
    # identification of one robot from its logs (issue 20): coopctl.report.identify_commands
    excite = commands.add_parser("excite", help="an excitation trajectory for one robot, optimised for the "
                                                "condition number of its regressor (a file `coopctl drive` runs)")
    excite.add_argument("robot_file", help="the robot file (its generated model must be current)")
    excite.add_argument("--duration", type=_number(float, 0.0, strict=True),
                        help="seconds to drive it (default 60)")
    excite.add_argument("--dt", type=_number(float, 0.0, strict=True), help="step [s] (default 1 ms)")
    excite.add_argument("--period", type=_number(float, 0.0, strict=True),
                        help="the Fourier series' period [s] (default 10)")
    excite.add_argument("--harmonics", type=_number(int, 1), help="harmonics (default 5)")
    excite.add_argument("--iterations", type=_number(int, 0), help="optimiser steps (default 500)")
    excite.add_argument("--seed", type=_number(int, 0), help="random seed ≥ 0 (default 0)")
    excite.add_argument("--out", help="the excitation file (default ./<robot>_excitation.toml)")
    excite.set_defaults(run=lambda args: _identify_commands().excite_command(args))
    drive = commands.add_parser("drive", help="drive an excitation on one robot of a plant into a log "
                                              "(trajectory.npz)")
    drive.add_argument("excitation", help="an excitation file (`coopctl excite`)")
    drive.add_argument("--plant", choices=PLANTS, default="model", help="the model plant (default) or MuJoCo")
    drive.add_argument("--spread", type=_number(float, 0.0, below=1.0), default=0.0,
                       help="the plant's inertials perturbed by ±S (default 0: the robot file's)")
    drive.add_argument("--seed", type=_number(int, 0), default=0, help="the perturbation's seed (default 0)")
    drive.add_argument("--out", help="output folder (new, empty, or written by coopctl before)")
    drive.set_defaults(run=lambda args: _identify_commands().drive_command(args))
    identify = commands.add_parser("identify", help="identify a robot's base parameters from its logs")
    identify.add_argument("robot_file", help="the robot file (its generated model must be current)")
    identify.add_argument("logs", nargs="+", metavar="LOG", help="logs: trajectory.npz (or its folder) or CSV")
    identify.add_argument("--heldout", nargs="+", metavar="LOG",
                          help="logs to validate on (default: the last quarter of each log)")
    identify.add_argument("--cutoff", type=_number(float, 0.0, strict=True),
                          help="the zero-phase low-pass filter's cut-off [Hz] (default 10)")
    identify.add_argument("--no-lmi", action="store_true", help="least squares only, no physically consistent fit")
    identify.add_argument("--out", help="output folder (new, empty, or written by coopctl before)")
    _figures_option(identify, "draw no figure of the held-out torques")
    identify.set_defaults(run=lambda args: _identify_commands().identify_command(args))
    for command in commands.choices.values():
        _verbosity_options(command, defaults=False)
    started_utc = datetime.now(timezone.utc)
    args = parser.parse_args(argv)
    args.command_line, args.started_utc = ["coopctl", *argv], started_utc
    log_to_stderr(logging.ERROR if args.quiet else logging.DEBUG if args.verbose else logging.INFO)
    LOG.debug("%s", " ".join(args.command_line))
    try:
        return args.run(args)
    except CoopctlError as error:
        for line in str(error).splitlines():
            print(f"error: {line}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as error:
        print(f"error: {': '.join(str(part) for part in (error.filename, error.strerror or error) if part)}",
              file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as error:                    # Ctrl-C, SIGTERM, SIGHUP (Interrupted)
        from coopctl.model_format.interrupt import exit_status

        print("error: interrupted; nothing more was written", file=sys.stderr)
        return exit_status(error)


if __name__ == "__main__":
    sys.exit(main())
