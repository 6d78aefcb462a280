"""Write and read a run's ``trajectory.npz`` and ``summary.json`` (and read the summary of
any results folder).

A results folder is written whole or not at all (:mod:`coopctl.report.output_folder`). A run that
stopped part-way, or was interrupted, is written the same way, with what it computed,
``"completed": false`` and the cause in its summary.
"""
from __future__ import annotations

import csv
import io
import json
import math
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import file_kind
from coopctl.model_format.input_file import open_regular, read_json
from coopctl.model_format.limits import MAX_RUNS
from coopctl.report.checked import check_trajectory, heatmap_fields, npz_headers, summary_fields
from coopctl.report.output_folder import OutputFolder
from coopctl.sim.simulate import RunResult
from coopctl.studies.run_records import CHUNK
from coopctl.studies.run_statistics import Histogram, histograms
from coopctl.studies.sweep import AXES, METRICS

TRAJECTORY = "trajectory.npz"
SUMMARY = "summary.json"


PAPER_TORQUES = ("wheel_left", "wheel_right", "theta_1", "theta_2")
"""What a TOML robot's torques drive (its manifest names none): the wheels, then the arm's joints."""


def trajectory_arrays(result: RunResult) -> dict[str, np.ndarray]:
    """The arrays of ``trajectory.npz`` (one row per recorded step)."""
    s, y = result.states, result.outputs
    arrays = {
        "t": result.t, "x_o": s["x_o"], "xdot_o": s["xdot_o"], "x_od": s["x_od"],
        "xdot_od": y["xdot_od"], "xddot_od": y["xddot_od"], "xddot_o": y["xddot_o"],
        "q": s["q"], "zeta_dot": y["zeta_dot"],
        "lambda_I": y["lambda_I"], "lambda_Id": y["lambda_Id"],
        "tau": y["tau"], "theta_hat": s["theta_hat"], "e_o": y["e_o"],
        "r": y["r"], "closure_residual": y["closure_residual"][:, 0], "cond_J_e": y["cond_J_e"],
        "kappa": y["kappa"][:, 0], "rMr": y["rMr"][:, 0], "dissipation": s["dissipation"][:, 0],
        "object_true": result.schedule,
        "theta_names": np.array(result.structure.theta_names),
        "zeta_dot_names": _padded_names([rob.zeta_dot_names for rob in result.setup.team.robots]),
        "q_names": _padded_names([rob.coordinates for rob in result.setup.team.robots]),
        "tau_names": _padded_names([rob.manifest.get("torques") or PAPER_TORQUES
                                    for rob in result.setup.team.robots]),
    }
    # the integral force law's z and estimate π̂ (its covariance and filters stay internal)
    if "force_integral" in s:
        arrays["force_integral"] = s["force_integral"]
    if "robot_base_estimate" in s:
        arrays["robot_base_estimate"] = s["robot_base_estimate"]
        arrays["robot_base_names"] = np.array(_robot_base_names(result))
    # what another plant records beyond the model plant's outputs, under its own names
    for name in sorted(y.keys() - arrays.keys()):
        arrays[name] = y[name]
    return arrays


def _padded_names(names: list[list[str]]) -> np.ndarray:
    """Per-robot names, one robot a row, "" past a shorter robot's (as its arrays are NaN there)."""
    width = max(len(row) for row in names)
    return np.array([list(row) + [""] * (width - len(row)) for row in names])


def _last(records: np.ndarray) -> list[float] | None:
    """A block's value at the run's last kept record — the last good one, which the rollout
    always keeps — or None (no record, or not finite)."""
    return records[-1].tolist() if len(records) and np.all(np.isfinite(records[-1])) else None


def _robot_base_names(result: RunResult) -> list[str]:
    """The names of the robots' base parameters the integral law estimates (the team's
    parameter names start with them)."""
    return result.setup.team.parameter_names()[:result.states["robot_base_estimate"].shape[1]]


def _force_estimate(result: RunResult) -> dict:
    """The integral law's estimate of the robots' base parameters at the last record."""
    if "robot_base_estimate" not in result.states:
        return {}
    return {"robot_base_names": _robot_base_names(result),
            "robot_base_estimate_final": _last(result.states["robot_base_estimate"])}


def summary(result: RunResult) -> dict:
    """The run's ``summary.json``: what was run, how it ended, its metrics (over every step,
    whatever was recorded) and its timing; ``total_time_s`` is filled in by
    :func:`write_results`."""
    sc = result.scenario
    simulated = float(result.t[-1]) if result.t.size else 0.0
    return {
        "scenario": sc.name, "source": str(sc.source),
        "robots": [rob.name for rob in result.setup.team.robots], **result.plant,
        "completed": result.completed, "interrupted": result.interrupted,
        "message": result.message, "steps": sc.steps, "record_every": result.record_every,
        "records": int(result.t.size), "duration_s": sc.duration, "dt_s": sc.dt,
        "adaptive": sc.controller.adaptive,
        "Gamma": sc.controller.gains.Gamma if np.isscalar(sc.controller.gains.Gamma) else list(map(float, sc.controller.gains.Gamma)),
        "kappa": sc.controller.kappa, "force_law": sc.controller.force_law.law, "window_s": list(sc.window),
        "wheel_friction": sc.plant.wheel_friction,
        **result.metrics,
        "theta_hat_final": _last(result.states["theta_hat"]),
        "theta_names": result.structure.theta_names,
        **_force_estimate(result),
        "wall_time_s": result.wall_time_s,
        "stop_latency_s": result.stop_latency_s,
        "total_time_s": None,
        "sim_seconds_per_wall_second": simulated / result.wall_time_s if result.wall_time_s > 0 else None,
    }


def write_results(result: RunResult, folder: OutputFolder, started: float | None = None,
                  figures: Callable[[dict, dict, Path], object] | None = None,
                  report: Callable[[dict], None] | None = None,
                  provenance: dict | None = None) -> tuple[dict, dict[str, np.ndarray]]:
    """trajectory.npz, the figures (``figures(arrays, summary, folder)``, when given) and
    summary.json (with ``provenance``, :mod:`coopctl.report.provenance`, when given) into
    ``folder``; then ``report(summary)`` (printing comes after the results are written, so
    that no terminal costs them); ``total_time_s`` counts from ``started``
    (``time.perf_counter()``) to the summary, figures included. Returns the summary and the
    arrays written."""
    arrays = trajectory_arrays(result)
    data = summary(result)
    if provenance is not None:
        data["provenance"] = provenance

    def write(tmp: Path) -> None:
        np.savez(tmp / TRAJECTORY, **arrays)
        if figures is not None and result.t.size:
            figures(arrays, data, tmp)
        if started is not None:
            data["total_time_s"] = time.perf_counter() - started
        (tmp / SUMMARY).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")

    folder.write(write)
    if report is not None:
        report(data)
    return data, arrays


RUN_SUMMARY = {"scenario": str, "adaptive": bool, "plant?": str, "force?": str}
"""What the figures of a run read from its summary (:func:`~coopctl.report.checked.summary_fields`)."""
SWEEP_SUMMARY = {"scenario": str, "runs": "count", "completed": "count", "seed": "count", "spread?": "number",
                 "axes?": dict, "points?": list, "heatmap?": dict}
"""What the figures of a sweep read from its summary."""


def read_results(folder: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and the summary of a run's folder; a missing, truncated or foreign file, or
    arrays of the wrong dtype, shape or size (checked before they are loaded), are refused
    naming the file (:mod:`coopctl.report.checked`)."""
    folder = Path(folder)
    path = folder / TRAJECTORY
    if file_kind(path) is None:
        raise InputError(folder, None, f"not a results folder: no {TRAJECTORY}")
    headers = npz_headers(path, "trajectory")
    check_trajectory(headers, path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise InputError(path, None, f"unreadable or truncated ({error})") from None
    if arrays["t"].size == 0:
        raise InputError(path, "t", "holds no records: nothing to draw")
    return arrays, summary_fields(read_summary(folder), folder / SUMMARY, RUN_SUMMARY)


def read_summary(folder: Path) -> object:
    """``summary.json`` of a results folder, refused naming it when it is missing or not JSON."""
    path = Path(folder) / SUMMARY
    if file_kind(path) is None:
        raise InputError(folder, None, f"not a results folder: no {SUMMARY}")
    return read_json(path, "results summary")


def read_sweep(folder: Path) -> tuple[dict[str, Histogram | None], dict]:
    """The histograms of the metrics of every run (from ``sweep.csv``, to its 6 digits; a run
    that left a metric undefined is not counted) and ``summary.json`` of a sweep's folder; the
    table is read twice, ``CHUNK`` rows at a time, never held whole. A missing, truncated or
    foreign file, or a value the figures cannot use, is refused naming it and what is wrong."""
    folder = Path(folder)
    summary_path = folder / SUMMARY
    summary = summary_fields(read_summary(folder), summary_path, SWEEP_SUMMARY)
    if summary["runs"] > MAX_RUNS:
        raise InputError(summary_path, "runs", f"{summary['runs']} runs: a sweep has at most {MAX_RUNS}")
    if "heatmap" in summary:
        summary_fields(summary, summary_path, {"sweep": str, "runs_per_point": "count"})
        heatmap_fields(summary, summary_path, AXES)
    path = folder / "sweep.csv"
    if file_kind(path) is None:
        raise InputError(folder, None, "not a sweep's folder: no sweep.csv")
    return histograms(lambda: _table_chunks(path, summary["runs"]), METRICS), summary


def _table_chunks(path: Path, runs: int) -> Iterator[dict[str, np.ndarray]]:
    """The metrics of a sweep table's ``runs`` rows, ``CHUNK`` rows at a time."""
    rows = 0
    chunk = {key: [] for key in METRICS}
    try:
        with open_regular(path, "sweep table") as raw, io.TextIOWrapper(raw, encoding="utf-8", newline="") as table:
            for row in csv.DictReader(table):
                if rows == runs:
                    raise InputError(path, None, f"more rows than the {runs} runs summary.json counts")
                for key in METRICS:
                    chunk[key].append(_metric(row, key, path, rows))
                rows += 1
                if rows % CHUNK == 0:
                    yield {key: np.array(values) for key, values in chunk.items()}
                    chunk = {key: [] for key in METRICS}
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise InputError(path, None, f"unreadable ({error})") from None
    if rows != runs:
        raise InputError(path, None, f"{rows} rows, but summary.json counts {runs} runs")
    yield {key: np.array(values, dtype=np.float64) for key, values in chunk.items()}


def _metric(row: dict, key: str, path: Path, index: int) -> float:
    """A metric of a sweep table's row: a number ≥ 0 and finite, or empty (NaN: undefined)."""
    text = row.get(key)
    try:
        value = float(text) if text else math.nan
    except (TypeError, ValueError):
        value = None
    if value is None or not (math.isnan(value) or 0.0 <= value < math.inf):
        raise InputError(path, key, f"row {index + 1}: expected a finite number ≥ 0 or nothing, got "
                                    f"{str(text)[:40]!r}: not a table written by `coopctl sweep`")
    return value
