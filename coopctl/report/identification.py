"""The results folder of an identification (``coopctl identify``): ``identify.json``, the
identified robot file (and its URDF), and a figure of the held-out torques — written whole or
not at all (:mod:`coopctl.report.output_folder`), never over the user's robot file.

``identify.json`` holds, per base parameter (``base_names``): ``base_estimate`` (weighted least
squares), ``base_std``, ``base_relative_std``, ``base_estimate_ols``, ``base_nominal`` (the robot
file's), ``base_consistent`` (the physically consistent fit's, or null); the
``condition_number`` of the weighted stacked regressor (columns scaled to unit norm) and
``condition_number_raw``; per actuator (``actuators``) the held-out torque RMS of the result
(``heldout_torque_rms``: the consistent fit's, else the weighted estimate's), of the weighted
estimate (``heldout_torque_rms_wls``) and of the nominal model (``nominal_torque_rms``) and
their ratio; the consistent fit's standard parameters; what was written and why not; the
logs, the cut-off, the samples and the seconds each stage took.
"""
from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from coopctl.report.output_folder import OutputFolder
from coopctl.studies.identify.identification import Identification

IDENTIFY_JSON = "identify.json"
TORQUE_FIGURE = "heldout_torques.png"


def _finite(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=float)]


def identification_summary(result: Identification, actuators: Sequence[str], standard_names: Sequence[str],
                           robot_file: Path, logs: Sequence[str], heldout: Sequence[str],
                           written: Sequence[str], not_written: str | None) -> dict:
    """The content of ``identify.json`` (module docstring)."""
    consistent = result.consistent
    return {
        "robot": result.robot, "robot_file": str(robot_file), "logs": list(logs),
        "heldout_logs": list(heldout) or f"the last quarter of each log",
        "cutoff_hz": result.cutoff, "fitted_samples": result.fitted_samples,
        "heldout_samples": int(result.heldout_t.size),
        "base_names": result.base_names, "base_estimate": _finite(result.wls.estimate),
        "base_std": _finite(result.wls.std), "base_relative_std": _finite(result.wls.relative_std),
        "base_estimate_ols": _finite(result.ols.estimate), "base_relative_std_ols": _finite(result.ols.relative_std),
        "base_nominal": _finite(result.nominal),
        "base_consistent": None if consistent is None else _finite(consistent.base),
        "condition_number": result.wls.condition_number, "condition_number_raw": result.wls.condition_number_raw,
        "condition_number_ols": result.ols.condition_number,
        "actuators": list(actuators),
        "heldout_torque_rms": _finite(result.heldout_rms),
        "heldout_torque_rms_wls": _finite(result.heldout_rms_wls),
        "nominal_torque_rms": _finite(result.nominal_rms),
        "heldout_to_nominal": _finite(result.heldout_rms / result.nominal_rms),
        "consistent": None if consistent is None else {
            "solver": consistent.solver, "status": consistent.status, "standard_names": list(standard_names),
            "standard_estimate": _finite(consistent.standard)},
        "consistent_note": result.consistent_note,
        "robot_file_written": list(written), "robot_file_not_written": not_written,
        "seconds": result.seconds,
    }


def torque_figure(result: Identification, actuators: Sequence[str]):
    """Per actuator, the held-out log's (filtered) torques against those the identified and the
    nominal model predict from its motion."""
    from matplotlib.figure import Figure

    n = len(actuators)
    fig = Figure(figsize=(8, 1.3 * n + 0.8), dpi=110)
    fig.subplots_adjust(left=0.2, right=0.97, top=1 - 0.5 / (1.3 * n + 0.8), bottom=0.5 / (1.3 * n + 0.8),
                        hspace=0.15)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    order = np.argsort(result.heldout_t, kind="stable")
    t = result.heldout_t[order]
    measured = result.heldout.tau[order]
    predicted = result.heldout.torques(result.base)[order]
    nominal = result.heldout.torques(result.nominal)[order]
    for k, ax in enumerate(axes):
        ax.plot(t, measured[:, k], color="black", lw=1.2, label="measured (filtered)")
        ax.plot(t, predicted[:, k], color="tab:blue", lw=0.9, ls="--", label="identified")
        ax.plot(t, nominal[:, k], color="tab:red", lw=0.8, ls=":", label="nominal (robot file)")
        ax.set_ylabel(actuators[k], fontsize=7, rotation=0, ha="right", va="center")
        ax.tick_params(labelsize=7)
    axes[0].set_title(f"{result.robot}: held-out torques [N m, N], measured and predicted", fontsize=9)
    axes[0].legend(fontsize=7, loc="upper right", ncols=3)
    axes[-1].set_xlabel("t [s]")
    return fig


def write_identification(folder: OutputFolder, summary: dict, files: dict[str, bytes],
                         figure: Callable[[], object] | None) -> Path:
    """identify.json, ``files`` and the figure ``figure()`` makes (when given) into ``folder``."""
    def write(tmp: Path) -> None:
        for name, content in files.items():
            (tmp / name).write_bytes(content)
        if figure is not None:
            figure().savefig(tmp / TORQUE_FIGURE)
        (tmp / IDENTIFY_JSON).write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")

    return folder.write(write)
