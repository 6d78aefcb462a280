"""Write and read a run's ``trajectory.npz`` and ``summary.json``, atomically.

A results directory is written under a temporary name beside its final place and renamed
into place when complete, so a reader never sees half a directory and an interrupted
write leaves the previous results intact. A run that stopped part-way is written the same
way, with what it computed and ``"completed": false`` and the cause in its summary.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from coopctl.simulate import RunResult

TRAJECTORY = "trajectory.npz"
SUMMARY = "summary.json"


def trajectory_arrays(result: RunResult) -> dict[str, np.ndarray]:
    """The arrays of ``trajectory.npz`` (one row per recorded step)."""
    s, y = result.states, result.outputs
    robots_last = (0, 2, 1)                  # (steps, rows, robots) → (steps, robots, rows)
    return {
        "t": result.t, "x_o": s["x_o"], "xdot_o": s["xdot_o"], "x_od": s["x_od"],
        "xdot_od": y["xdot_od"], "xddot_od": y["xddot_od"], "xddot_o": y["xddot_o"],
        "q": s["q"].transpose(robots_last), "zeta_dot": y["zeta_dot"].transpose(robots_last),
        "lambda_I": y["lambda_I"], "lambda_Id": y["lambda_Id"],
        "tau": y["tau"].transpose(robots_last), "theta_hat": s["theta_hat"], "e_o": y["e_o"],
        "r": y["r"], "closure_residual": y["closure_residual"][:, 0], "cond_J_e": y["cond_J_e"],
        "kappa": y["kappa"][:, 0], "rMr": y["rMr"][:, 0], "dissipation": s["dissipation"][:, 0],
        "object_true": result.schedule,
        "theta_names": np.array(result.structure.theta_names),
        "zeta_dot_names": np.array(result.scenario.robot.manifest["quasi_velocities"]["zeta_dot"]),
    }


def _max(values: np.ndarray) -> float | None:
    return float(np.max(values)) if values.size else None


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else None


def summary(result: RunResult, arrays: dict[str, np.ndarray]) -> dict:
    """The metrics of a run from its arrays (:func:`trajectory_arrays`); ``total_time_s`` is
    filled in by :func:`write_results`."""
    sc = result.scenario
    t = result.t
    e_o = np.linalg.norm(arrays["e_o"], axis=1)
    e_I = np.linalg.norm(arrays["lambda_I"] - arrays["lambda_Id"], axis=1)
    tau = np.abs(arrays["tau"])
    half, after_1s = t >= sc.duration / 2, t >= 1.0
    start, end = sc.window
    window = (t >= start) & (t <= end + 1e-12)
    simulated = float(t[-1]) if t.size else 0.0
    out = {
        "scenario": sc.name, "source": str(sc.source), "robot": sc.robot.name,
        "completed": result.completed, "message": result.message, "steps": int(t.size),
        "duration_s": sc.duration, "dt_s": sc.dt, "adaptive": sc.adaptive,
        "Gamma": sc.gains.Gamma if np.isscalar(sc.gains.Gamma) else list(map(float, sc.gains.Gamma)),
        "kappa": sc.kappa,
        "max_e_o_last_half": _max(e_o[half]), "rms_e_o_last_half": _rms(e_o[half]),
        "window_s": [start, end], "max_e_o_window": _max(e_o[window]),
        "rms_e_o_window": _rms(e_o[window]),
        "max_e_I_after_1s": _max(e_I[after_1s]), "max_e_I": _max(e_I),
        "max_abs_tau": tau.max(axis=0).tolist() if t.size else None,
        "max_abs_tau_after_1s": tau[after_1s].max(axis=0).tolist() if after_1s.any() else None,
        "max_closure_residual": _max(arrays["closure_residual"]),
        "max_cond_J_e": _max(arrays["cond_J_e"]),
        "min_abs_sin_heading": float(np.abs(np.sin(arrays["q"][:, :, 2])).min()) if t.size else None,
        "theta_names": result.structure.theta_names,
        "theta_hat_final": arrays["theta_hat"][-1].tolist() if t.size else None,
        "wall_time_s": result.wall_time_s,
        "total_time_s": None,
        "sim_seconds_per_wall_second": simulated / result.wall_time_s if result.wall_time_s > 0 else None,
    }
    return out


def write_directory(out: Path, writer: Callable[[Path], None]) -> Path:
    """Run ``writer(tmp)`` on a temporary directory beside ``out``, then put it in place."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        writer(tmp)
        os.chmod(tmp, 0o755)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, old / out.name)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return out


def write_results(result: RunResult, folder: Path, started: float | None = None,
                  figures: Callable[[dict, dict, Path], None] | None = None) -> dict:
    """trajectory.npz, the figures (``figures(arrays, summary, folder)``, when given) and
    summary.json into ``folder``; ``total_time_s`` counts from ``started``
    (``time.perf_counter()``) to the summary, figures included."""
    arrays = trajectory_arrays(result)
    data = summary(result, arrays)

    def write(tmp: Path) -> None:
        np.savez_compressed(tmp / TRAJECTORY, **arrays)
        if figures is not None:
            figures(arrays, data, tmp)
        if started is not None:
            data["total_time_s"] = time.perf_counter() - started
        (tmp / SUMMARY).write_text(json.dumps(data, indent=1) + "\n")

    write_directory(folder, write)
    return data


def read_results(folder: Path) -> tuple[dict[str, np.ndarray], dict]:
    folder = Path(folder)
    with np.load(folder / TRAJECTORY) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return arrays, json.loads((folder / SUMMARY).read_text())
