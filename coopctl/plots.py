"""The paper's figures and ours, from a run's arrays (``trajectory.npz``).

Figures of one run: internal force (Fig. 2), joint positions and torques of each robot
(Figs. 3–6), tracking error, parameter estimates, top view of the paths. Of a comparison:
joint velocities of robot 1 with and without adaptation (Figs. 7–8) and the tracking
errors side by side.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

Q_LABELS = ("x [m]", "y [m]", "θ [rad]", "θ₁ [rad]", "θ₂ [rad]")
TAU_LABELS = ("τ_l", "τ_r", "τ₁", "τ₂")
E_LABELS = ("x", "y", "z", "φ")


def _lambda_labels(n: int) -> list[str]:
    if n == 4:
        return ["λ_Ix compression [N]", "λ_Iy shear [N]", "λ_Iβ bending [N m]", "λ_Iz vertical shear [N]"]
    return [f"λ_I{k + 1}" for k in range(n)]


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _stacked(t, columns, labels, title, path, references=None):
    fig, axes = plt.subplots(len(labels), 1, figsize=(7, 1.6 * len(labels) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    for k, ax in enumerate(axes):
        ax.plot(t, columns[:, k], lw=1)
        if references is not None:
            ax.plot(t, references[:, k], "k--", lw=0.8, label="desired")
        ax.set_ylabel(labels[k])
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title)
    _save(fig, path)


def run_figures(arrays: dict[str, np.ndarray], summary: dict, folder: Path) -> list[Path]:
    """Every figure of one run into ``folder``; returns their paths."""
    folder = Path(folder)
    t = arrays["t"]
    title = f"{summary['scenario']} ({'adaptive' if summary['adaptive'] else 'non-adaptive'})"
    written = []

    def path(name: str) -> Path:
        written.append(folder / name)
        return written[-1]

    lam = arrays["lambda_I"]
    _stacked(t, lam, _lambda_labels(lam.shape[1]), f"Internal force λ_I (Fig. 2), {title}",
             path("fig2_internal_force.png"), arrays["lambda_Id"])
    m = arrays["q"].shape[1]
    for i in range(m):
        n_pos, n_tau = (3, 4) if i == 0 else (5, 6)
        tag = f"fig{n_pos}_" if i < 2 else ""
        _stacked(t, arrays["q"][:, i, :], Q_LABELS, f"Joint positions of robot {i + 1}, {title}",
                 path(f"{tag}joint_positions_robot{i + 1}.png"))
        tag = f"fig{n_tau}_" if i < 2 else ""
        _stacked(t, arrays["tau"][:, i, :], [f"{n} [N m]" for n in TAU_LABELS],
                 f"Joint torques of robot {i + 1}, {title}", path(f"{tag}joint_torques_robot{i + 1}.png"))

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k in range(4):
        ax.plot(t, arrays["e_o"][:, k], lw=1, label=f"e_o,{E_LABELS[k]}")
    ax.plot(t, np.linalg.norm(arrays["e_o"], axis=1), "k", lw=1.2, label="‖e_o‖")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [m, rad]")
    ax.set_title(f"Object tracking error, {title}")
    ax.grid(alpha=0.3)
    ax.legend(ncol=5, fontsize=8)
    _save(fig, path("tracking_error.png"))

    fig, ax = plt.subplots(figsize=(8, 4.5))
    names = [str(n) for n in arrays["theta_names"]]
    for k in range(arrays["theta_hat"].shape[1]):
        ax.plot(t, arrays["theta_hat"][:, k], lw=1, label=names[k])
    ax.set_xlabel("t [s]")
    ax.set_title(f"Parameter estimates ϑ̂ (coupled base set), {title}")
    ax.grid(alpha=0.3)
    ax.legend(ncol=3, fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    _save(fig, path("parameter_estimates.png"))

    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(arrays["x_od"][:, 0], arrays["x_od"][:, 1], "k--", lw=1, label="object, desired")
    ax.plot(arrays["x_o"][:, 0], arrays["x_o"][:, 1], "k", lw=1.5, label="object")
    for i in range(m):
        q = arrays["q"][:, i, :]
        line, = ax.plot(q[:, 0], q[:, 1], lw=1, label=f"robot {i + 1} axle midpoint")
        step = max(1, len(t) // 12)
        ax.quiver(q[::step, 0], q[::step, 1], np.cos(q[::step, 2]), np.sin(q[::step, 2]),
                  color=line.get_color(), angles="xy", scale_units="xy", scale=2, width=0.005)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Top view (arrows: headings), {title}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path("top_view.png"))
    return written


def comparison_figures(adaptive: dict[str, np.ndarray], baseline: dict[str, np.ndarray],
                       name: str, folder: Path) -> list[Path]:
    """Figs. 7–8 (joint velocities of robot 1, with and without adaptation) and ‖e_o‖."""
    folder = Path(folder)
    names = adaptive["zeta_dot_names"]
    labels = [str(n) for n in (names[0] if names.ndim == 2 else names)]     # robot 1's
    written = []
    for number, arrays, kind in ((7, adaptive, "adaptive"), (8, baseline, "non-adaptive")):
        written.append(folder / f"fig{number}_joint_velocities_robot1_{kind.replace('-', '')}.png")
        _stacked(arrays["t"], arrays["zeta_dot"][:, 0, :], labels,
                 f"Joint velocities of robot 1, {kind} control, {name}", written[-1])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for arrays, kind in ((adaptive, "adaptive"), (baseline, "non-adaptive")):
        ax.plot(arrays["t"], np.linalg.norm(arrays["e_o"], axis=1), lw=1, label=kind)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖e_o‖")
    ax.set_title(f"Tracking error with and without adaptation, {name}")
    ax.grid(alpha=0.3)
    ax.legend()
    written.append(folder / "tracking_error_comparison.png")
    _save(fig, written[-1])
    return written


def sweep_histograms(metrics: dict[str, np.ndarray], summary: dict, folder: Path) -> Path:
    """One histogram per metric of a sweep."""
    labels = {"max_e_o_window": "max ‖e_o‖ over the window", "rms_e_o_window": "RMS ‖e_o‖ over the window",
              "max_e_I_after_1s": "max ‖e_I‖ after 1 s [N]", "max_abs_tau_after_1s": "max |τ| after 1 s [N m]"}
    fig, axes = plt.subplots(2, 2, figsize=(9, 6))
    for ax, (key, label) in zip(axes.ravel(), labels.items()):
        values = metrics[key][np.isfinite(metrics[key])]
        ax.hist(values, bins=24, color="tab:blue", alpha=0.8)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    spread = ("spread per point" if "spread" in summary.get("axes", {}) else
              f"±{100 * summary['spread']:.0f} %")
    points = f" at {len(summary['points'])} points" if "points" in summary else ""
    fig.suptitle(f"{summary['scenario']}: {summary['completed']}/{summary['runs']} runs{points}, true parameters "
                 f"{spread} (seed {summary['seed']})")
    path = Path(folder) / "sweep_histograms.png"
    _save(fig, path)
    return path


AXIS_LABELS = {"K_p": "K_p (× I)", "K_f": "K_f (× I)", "Gamma": "Γ (γ, × I)",
               "object_mass": "true object mass [kg]", "spread": "spread of the true parameters"}


def sweep_heatmap(summary: dict, folder: Path) -> Path:
    """The heat map of a sweep grid: a statistic of one metric over the runs of each cell of
    two axes (``summary["heatmap"]``), the value written in each cell."""
    h = summary["heatmap"]
    values = np.array([[np.nan if v is None else v for v in row] for row in h["values"]], dtype=float)
    fig, ax = plt.subplots(figsize=(1.1 * len(h["x_values"]) + 3.5, 0.8 * len(h["y_values"]) + 2.5))
    image = ax.imshow(np.ma.masked_invalid(values), origin="lower", aspect="auto",
                      cmap=matplotlib.colormaps["viridis"].with_extremes(bad="lightgrey"))
    ax.set_xticks(range(len(h["x_values"])), [f"{v:g}" for v in h["x_values"]])
    ax.set_yticks(range(len(h["y_values"])), [f"{v:g}" for v in h["y_values"]])
    ax.set_xlabel(AXIS_LABELS[h["x"]])
    ax.set_ylabel(AXIS_LABELS[h["y"]])
    finite = values[np.isfinite(values)]
    middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    for (i, j), v in np.ndenumerate(values):
        ax.text(j, i, "no run\ncompleted" if np.isnan(v) else f"{v:.3g}", ha="center", va="center",
                fontsize=8, color="black" if np.isnan(v) or v > middle else "white")
    fig.colorbar(image, ax=ax, label=f"{h['statistic']} of {h['metric']}")
    pooled = f", pooling {', '.join(h['pooled_axes'])}" if h["pooled_axes"] else ""
    ax.set_title(f"{summary['sweep']} ({summary['scenario']}): {h['statistic']} of {h['metric']} over "
                 f"{summary['runs_per_point']} plants per point{pooled}", fontsize=9)
    path = Path(folder) / "sweep_heatmap.png"
    _save(fig, path)
    return path
