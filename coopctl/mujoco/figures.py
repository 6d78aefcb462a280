"""Figures of the MuJoCo plant: the platforms' lateral slip, and one run on both plants side
by side (tracking error, internal force). Inputs are a run's arrays, as ``trajectory.npz``
holds them (``t``, ``e_o``, ``lambda_I``, ``lambda_Id``, ``lateral_slip``)."""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from coopctl.plots import _lambda_labels, _save, plt


def lateral_slip_figure(arrays: Mapping[str, np.ndarray], path: Path) -> Path:
    """|ẋ sin θ − ẏ cos θ| of each platform [mm/s]: the no-slip constraint the model assumes,
    as the soft wheel contacts keep it."""
    fig, ax = plt.subplots(figsize=(7, 2.8))
    slip = np.abs(np.asarray(arrays["lateral_slip"])) * 1e3
    for i in range(slip.shape[1]):
        ax.plot(arrays["t"], slip[:, i], lw=0.8, label=f"robot {i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("lateral slip [mm/s]")
    ax.set_title(f"platforms' lateral slip (max {slip.max():.2f} mm/s)")
    ax.grid(alpha=0.3)
    ax.legend()
    _save(fig, path)
    return path


def plants_figure(runs: Mapping[str, Mapping[str, np.ndarray]], path: Path) -> Path:
    """‖e_o‖ and each internal-force component of the same scenario on several plants
    (``{"model": arrays, "MuJoCo, measured λ_I": arrays, …}``), one axis per quantity."""
    first = next(iter(runs.values()))
    n_lambda = np.asarray(first["lambda_I"]).shape[1]
    labels = _lambda_labels(n_lambda)
    fig, axes = plt.subplots(1 + n_lambda, 1, figsize=(7, 1.7 * (1 + n_lambda) + 0.6), sharex=True)
    for name, arrays in runs.items():
        t = arrays["t"]
        axes[0].plot(t, np.linalg.norm(arrays["e_o"], axis=1), lw=0.9, label=name)
        for k in range(n_lambda):
            axes[1 + k].plot(t, np.asarray(arrays["lambda_I"])[:, k], lw=0.9, label=name)
    axes[0].set_ylabel("‖e_o‖")
    for k in range(n_lambda):
        axes[1 + k].plot(first["t"], np.asarray(first["lambda_Id"])[:, k], "k--", lw=0.7, label="λ_Id")
        axes[1 + k].set_ylabel(labels[k])
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("the same scenario on each plant")
    axes[-1].set_xlabel("t [s]")
    _save(fig, path)
    return path
