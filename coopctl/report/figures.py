"""The figures of a run, of a comparison, of a comparison of plants and of a sweep.

One function per figure, named after what it shows; each takes plain arrays (those of
``trajectory.npz``, per-robot arrays robots first: records × m × …) and returns a
:class:`matplotlib.figure.Figure`. The functions ending in ``_figures`` give every figure of
one kind of results as (file name, figure) pairs; :func:`save` writes them as PNG.

Figures are made with matplotlib's public API, without pyplot (no global state, no GUI
backend: a figure is freed when it is no longer referenced), each with margins of its own
(matplotlib's constrained layout would find them, at a draw more per figure: 60 ms).
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from coopctl.studies.run_statistics import BINS, Histogram

DPI = 110
Q_LABELS = ("x [m]", "y [m]", "θ [rad]", "θ₁ [rad]", "θ₂ [rad]")
TAU_LABELS = ("τ_l [N m]", "τ_r [N m]", "τ₁ [N m]", "τ₂ [N m]")
E_LABELS = ("x", "y", "z", "φ")
E6_LABELS = ("x", "y", "z", "θ_x", "θ_y", "θ_z")
"""A spatial6 error's components: the position's, then the rotation's sin(angle)·axis (world axes)."""
F_E_LABELS = ("f_x [N]", "f_y [N]", "f_z [N]", "τ_β [N m]")
METRIC_LABELS = {"max_e_o_window": "max ‖e_o‖ over the window", "rms_e_o_window": "RMS ‖e_o‖ over the window",
                 "max_e_I_after_1s": "max ‖e_I‖ after 1 s [N]", "max_abs_tau_after_1s": "max |τ| after 1 s [N m]"}
"""The sweep metrics a histogram is drawn of, and their axis labels."""
GRID_AXIS_LABELS = {"K_p": "K_p (× I)", "K_f": "K_f (× I)", "Gamma": "Γ (γ, × I)",
                    "object_mass": "true object mass [kg]", "spread": "spread of the true parameters"}
"""The axis labels of a sweep grid's axes (sweep files, ``[axes]``)."""

Figures = Iterator[tuple[str, Figure]]
"""Figures of one kind of results: (file name, figure) pairs."""


def _lambda_labels(n: int) -> list[str]:
    """The names of the internal force's n components (for two robots, MODEL §2's)."""
    if n == 4:
        return ["λ_Ix compression [N]", "λ_Iy shear [N]", "λ_Iβ bending [N m]", "λ_Iz vertical shear [N]"]
    return [f"λ_I{k + 1}" for k in range(n)]


LINE_BUCKETS = 2000
"""A line over time is drawn through at most two points (its least and its greatest) of each
of this many equal slices of its records — more than a figure's width has pixels, so the
drawing looks as it would with every record (peaks kept), and its memory does not grow with
the run's length."""


def _envelope(y: np.ndarray) -> np.ndarray:
    """The records a line over time is drawn through (see :data:`LINE_BUCKETS`), in order,
    the first and the last included."""
    n = len(y)
    if n <= 2 * LINE_BUCKETS:
        return np.arange(n)
    size = -(-n // LINE_BUCKETS)
    finite = np.where(np.isfinite(y), y, 0.0)
    slices = np.pad(finite, (0, size * LINE_BUCKETS - n), mode="edge").reshape(LINE_BUCKETS, size)
    starts = np.arange(LINE_BUCKETS) * size
    keep = np.concatenate([starts + slices.argmin(axis=1), starts + slices.argmax(axis=1), [0, n - 1]])
    return np.unique(np.minimum(keep, n - 1))


def _line(ax, t: np.ndarray, y: np.ndarray, *style, **options):
    """``ax.plot(t, y, …)`` through :func:`_envelope`'s records of ``y``."""
    keep = _envelope(np.asarray(y))
    return ax.plot(np.asarray(t)[keep], np.asarray(y)[keep], *style, **options)


def _path_points(n: int) -> np.ndarray:
    """The records a path in the plane is drawn through: every one, or evenly spaced ones
    (2 · LINE_BUCKETS: a smooth path at a figure's resolution)."""
    return np.arange(n) if n <= 2 * LINE_BUCKETS else np.linspace(0, n - 1, 2 * LINE_BUCKETS).astype(int)


def _figure(width: float, height: float, **margins: float) -> Figure:
    """A figure of ``width`` × ``height`` inches, its subplots within ``margins`` (fractions
    of the figure, as :meth:`~matplotlib.figure.Figure.subplots_adjust` takes them)."""
    fig = Figure(figsize=(width, height), dpi=DPI)
    fig.subplots_adjust(**{"left": 0.13, "right": 0.97, "top": 0.93, "bottom": 0.1, **margins})
    return fig


def _panels(t: np.ndarray, columns: np.ndarray, labels: Sequence[str], title: str,
            desired: np.ndarray | None = None) -> Figure:
    """One panel per column of ``columns`` (records × len(labels)) over time, the desired
    values dashed."""
    height = 1.6 * len(labels) + 0.8
    fig = _figure(7, height, top=1 - 0.45 / height, bottom=0.5 / height, hspace=0.12)
    axes = fig.subplots(len(labels), 1, sharex=True, squeeze=False)[:, 0]
    for k, (ax, label) in enumerate(zip(axes, labels)):
        _line(ax, t, columns[:, k], lw=1)
        if desired is not None:
            _line(ax, t, desired[:, k], "k--", lw=0.8, label="desired")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if desired is not None:
        axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def internal_force(t: np.ndarray, lambda_I: np.ndarray, lambda_Id: np.ndarray, title: str) -> Figure:
    """The internal force λ_I and its desired value λ_Id, one panel per component (Fig. 2)."""
    return _panels(t, lambda_I, _lambda_labels(lambda_I.shape[1]), f"Internal force λ_I (Fig. 2), {title}", lambda_Id)


def joint_positions(t: np.ndarray, q: np.ndarray, robot: int, title: str,
                    names: Sequence[str] | None = None) -> Figure:
    """Robot ``robot``'s (from 1) generalised coordinates q (records × n; Figs. 3 and 5),
    labelled by ``names`` (default the paper robot's five); "" names a padding column."""
    labels = Q_LABELS if names is None else [str(n) for n in names]
    kept = [k for k, label in enumerate(labels) if label]
    return _panels(t, q[:, kept], [labels[k] for k in kept], f"Joint positions of robot {robot}, {title}")


def joint_torques(t: np.ndarray, tau: np.ndarray, robot: int, title: str,
                  names: Sequence[str] | None = None) -> Figure:
    """Robot ``robot``'s (from 1) wheel and joint torques τ (records × n_ζ; Figs. 4 and 6),
    labelled by what they drive (default the paper robot's four); "" names a padding column."""
    labels = TAU_LABELS if names is None else [f"τ {n}" if n else "" for n in names]
    kept = [k for k, label in enumerate(labels) if label]
    return _panels(t, tau[:, kept], [labels[k] for k in kept], f"Joint torques of robot {robot}, {title}")


def joint_velocities(t: np.ndarray, zeta_dot: np.ndarray, names: Sequence[str], title: str) -> Figure:
    """One robot's quasi-velocities ζ̇ (records × len(names); Figs. 7 and 8)."""
    return _panels(t, zeta_dot, [str(n) for n in names], title)


def force_integral(t: np.ndarray, z: np.ndarray, title: str) -> Figure:
    """The integral force law's state z = ∫ e_I, one panel per component."""
    return _panels(t, z, [f"∫ e_I,{k + 1}" for k in range(z.shape[1])], f"Internal-force integral z, {title}")


def tracking_error(t: np.ndarray, e_o: np.ndarray, title: str) -> Figure:
    """The object's tracking error e_o, each component and its norm."""
    fig = _figure(7, 3.5, bottom=0.14, top=0.9)
    ax = fig.subplots()
    labels = E_LABELS if e_o.shape[1] == 4 else E6_LABELS
    for k in range(e_o.shape[1]):
        _line(ax, t, e_o[:, k], lw=1, label=f"e_o,{labels[k]}")
    _line(ax, t, np.linalg.norm(e_o, axis=1), "k", lw=1.2, label="‖e_o‖")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tracking error [m, rad]")
    ax.grid(alpha=0.3)
    ax.legend(ncol=5, fontsize=8)
    fig.suptitle(f"Object tracking error, {title}")
    return fig


def parameter_estimates(t: np.ndarray, estimates: np.ndarray, names: Sequence[str], title: str) -> Figure:
    """Estimates over time (records × len(names)), one line each, named in a legend beside
    the axes, 24 names a column (``title``: the whole title)."""
    columns = -(-len(names) // 24)
    legend_width = 1.2 * columns + 0.1                       # inches: a name in 6 pt ≤ 1.2 in
    fig = _figure(6.5 + legend_width, 4.5, left=0.6 / (6.5 + legend_width), right=6.3 / (6.5 + legend_width),
                  bottom=0.12, top=0.9)
    ax = fig.subplots()
    for k, name in enumerate(names):
        _line(ax, t, estimates[:, k], lw=1, label=str(name))
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=6, ncol=max(1, columns))
    fig.suptitle(title)
    return fig


def top_view(x_o: np.ndarray, x_od: np.ndarray, q: np.ndarray, title: str) -> Figure:
    """The object's actual and desired paths and each robot's axle midpoint (q: records ×
    m × 5), arrows the headings."""
    fig = _figure(7, 6, left=0.1, bottom=0.09)
    ax = fig.subplots()
    path = _path_points(len(x_o))
    ax.plot(x_od[path, 0], x_od[path, 1], "k--", lw=1, label="object, desired")
    ax.plot(x_o[path, 0], x_o[path, 1], "k", lw=1.5, label="object")
    every = max(1, len(x_o) // 12)
    for i in range(q.shape[1]):
        x, y, heading = q[:, i, 0], q[:, i, 1], q[:, i, 2]
        line, = ax.plot(x[path], y[path], lw=1, label=f"robot {i + 1} axle midpoint")
        ax.quiver(x[::every], y[::every], np.cos(heading[::every]), np.sin(heading[::every]),
                  color=line.get_color(), angles="xy", scale_units="xy", scale=2, width=0.005)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(f"Top view (arrows: headings), {title}")
    return fig


def lateral_slip(t: np.ndarray, slip: np.ndarray, title: str) -> Figure:
    """|ẋ sin θ − ẏ cos θ| of each platform (slip: records × m, m/s) in mm/s: the no-slip
    constraint the model assumes, as a plant with compliant wheel contacts keeps it."""
    fig = _figure(7, 2.8, bottom=0.17, top=0.88)
    ax = fig.subplots()
    speed = np.abs(slip) * 1e3
    for i in range(speed.shape[1]):
        _line(ax, t, speed[:, i], lw=0.8, label=f"robot {i + 1}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("lateral slip [mm/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(f"Platforms' lateral slip (max {speed.max():.2f} mm/s), {title}", fontsize=9)
    return fig


def grasp_wrenches(t: np.ndarray, F_e: np.ndarray, title: str) -> Figure:
    """The grasp constraints' wrenches F_e = [f_x, f_y, f_z, τ_β] on each gripper (records ×
    m × 4, world axes), one panel per component."""
    fig = _figure(7, 7, top=0.94, bottom=0.07, hspace=0.12)
    axes = fig.subplots(4, 1, sharex=True)
    for k, (ax, label) in enumerate(zip(axes, F_E_LABELS)):
        for i in range(F_e.shape[1]):
            _line(ax, t, F_e[:, i, k], lw=0.8, label=f"robot {i + 1}")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Grasp wrenches F_e (the grasp constraints), {title}", fontsize=9)
    return fig


def tracking_errors_compared(runs: Sequence[tuple[np.ndarray, np.ndarray, str]], title: str) -> Figure:
    """‖e_o‖ of several runs (t, e_o, label) in one figure."""
    fig = _figure(7, 3.5, bottom=0.14, top=0.9)
    ax = fig.subplots()
    for t, e_o, label in runs:
        _line(ax, t, np.linalg.norm(e_o, axis=1), lw=1, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖e_o‖")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.suptitle(title)
    return fig


def plants_compared(runs: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, str]],
                    desired: tuple[np.ndarray, np.ndarray], title: str) -> Figure:
    """‖e_o‖ and each internal-force component of several runs (t, e_o, λ_I, label), the
    desired λ_Id (t, λ_Id) dashed."""
    labels = _lambda_labels(desired[1].shape[1])
    height = 1.7 * (1 + len(labels)) + 0.8
    fig = _figure(7, height, top=1 - 0.45 / height, bottom=0.5 / height, hspace=0.12)
    axes = fig.subplots(1 + len(labels), 1, sharex=True)
    for t, e_o, lambda_I, label in runs:
        _line(axes[0], t, np.linalg.norm(e_o, axis=1), lw=0.9, label=label)
        for k in range(len(labels)):
            _line(axes[1 + k], t, lambda_I[:, k], lw=0.9, label=label)
    axes[0].set_ylabel("‖e_o‖")
    for k, label in enumerate(labels):
        _line(axes[1 + k], desired[0], desired[1][:, k], "k--", lw=0.7, label="λ_Id")
        axes[1 + k].set_ylabel(label)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def sweep_histograms(histograms: dict[str, Histogram | None], summary: dict) -> Figure:
    """One histogram per metric of a sweep (its runs that completed), counted beforehand
    (:func:`coopctl.studies.run_statistics.histogram`: a sweep's runs are never all in memory)."""
    fig = _figure(9, 6, left=0.08, bottom=0.09, top=0.9, hspace=0.35, wspace=0.25)
    for ax, (key, label) in zip(fig.subplots(2, 2).ravel(), METRIC_LABELS.items()):
        counts, edges = histograms[key] if histograms[key] is not None else (None, BINS)
        ax.hist([] if counts is None else edges[:-1], edges, weights=counts, color="tab:blue", alpha=0.8)
        ax.xaxis.set_major_locator(MaxNLocator(5))          # room for labels of 6 digits
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        ax.grid(alpha=0.3)
    spread = "spread per point" if "spread" in summary.get("axes", {}) else f"±{100 * summary['spread']:.0f} %"
    points = f" at {len(summary['points'])} points" if "points" in summary else ""
    fig.suptitle(f"{summary['scenario']}: {summary['completed']}/{summary['runs']} runs{points}, true parameters "
                 f"{spread} (seed {summary['seed']})")
    return fig


def sweep_heatmap(summary: dict) -> Figure:
    """The heat map of a sweep grid: a statistic of one metric over the runs of each cell of
    two axes (``summary["heatmap"]``), the axes' values as tick labels at the cells' centres,
    each cell's value written in it."""
    h = summary["heatmap"]
    values = np.array([[np.nan if v is None else v for v in row] for row in h["values"]], dtype=float)
    fig = _figure(1.1 * len(h["x_values"]) + 3.5, 0.8 * len(h["y_values"]) + 2.5, left=0.15, right=0.95,
                  bottom=0.15, top=0.88)
    ax = fig.subplots()
    image = ax.imshow(np.ma.masked_invalid(values), origin="lower", aspect="auto",
                      cmap=colormaps["viridis"].with_extremes(bad="lightgrey"))
    ax.set_xticks(range(len(h["x_values"])), [f"{v:g}" for v in h["x_values"]])
    ax.set_yticks(range(len(h["y_values"])), [f"{v:g}" for v in h["y_values"]])
    ax.set_xlabel(GRID_AXIS_LABELS[h["x"]])
    ax.set_ylabel(GRID_AXIS_LABELS[h["y"]])
    finite = values[np.isfinite(values)]
    middle = (finite.min() + finite.max()) / 2 if finite.size else 0.0
    for (i, j), v in np.ndenumerate(values):
        ax.text(j, i, "no run\ncompleted" if np.isnan(v) else f"{v:.3g}", ha="center", va="center",
                fontsize=8, color="black" if np.isnan(v) or v > middle else "white")   # legible on viridis
    fig.colorbar(image, ax=ax, label=f"{h['statistic']} of {h['metric']}")
    pooled = f", pooling {', '.join(h['pooled_axes'])}" if h["pooled_axes"] else ""
    fig.suptitle(f"{summary['sweep']} ({summary['scenario']}): {h['statistic']} of {h['metric']} over "
                 f"{summary['runs_per_point']} plants per point{pooled}", fontsize=9)
    return fig


def run_title(summary: dict) -> str:
    """What a run's figures say of it: scenario, controller and, if not the model, the plant."""
    plant = summary.get("plant", "model")
    on = "" if plant == "model" else f", {plant}, λ_I {summary.get('force', 'model')}"
    return f"{summary['scenario']} ({'adaptive' if summary['adaptive'] else 'non-adaptive'}{on})"


def run_figures(arrays: dict[str, np.ndarray], summary: dict) -> Figures:
    """The figures of one run: the paper's Figs. 2–6 (Figs. 3–6 for robots 1 and 2, the
    same figures unnumbered for further robots), the tracking error, the parameter
    estimates, the top view; of the integral force law its state, of the force estimator
    its estimates, of a run on MuJoCo the lateral slip and the grasp wrenches."""
    t, title = arrays["t"], run_title(summary)
    yield "fig2_internal_force.png", internal_force(t, arrays["lambda_I"], arrays["lambda_Id"], title)
    for i in range(arrays["q"].shape[1]):
        numbers = {0: ("fig3_", "fig4_"), 1: ("fig5_", "fig6_")}.get(i, ("", ""))
        q_names = arrays["q_names"][i] if "q_names" in arrays and arrays["q"].shape[2] != 5 else None
        tau_names = arrays["tau_names"][i] if "tau_names" in arrays and arrays["tau"].shape[2] != 4 else None
        yield (f"{numbers[0]}joint_positions_robot{i + 1}.png",
               joint_positions(t, arrays["q"][:, i], i + 1, title, q_names))
        yield (f"{numbers[1]}joint_torques_robot{i + 1}.png",
               joint_torques(t, arrays["tau"][:, i], i + 1, title, tau_names))
    yield "tracking_error.png", tracking_error(t, arrays["e_o"], title)
    yield "parameter_estimates.png", parameter_estimates(t, arrays["theta_hat"], arrays["theta_names"],
                                                         f"Parameter estimates ϑ̂ (coupled base set), {title}")
    yield "top_view.png", top_view(arrays["x_o"], arrays["x_od"], arrays["q"], title)
    if "force_integral" in arrays:
        yield "force_integral.png", force_integral(t, arrays["force_integral"], title)
    if "robot_base_estimate" in arrays:
        yield "robot_base_estimate.png", parameter_estimates(
            t, arrays["robot_base_estimate"], arrays["robot_base_names"],
            f"Robots' base parameters π̂ (force estimator), {title}")
    if "lateral_slip" in arrays:
        yield "lateral_slip.png", lateral_slip(t, arrays["lateral_slip"], title)
        yield "grasp_wrenches.png", grasp_wrenches(t, arrays["F_e"], title)


def comparison_figures(adaptive: dict[str, np.ndarray], baseline: dict[str, np.ndarray], name: str) -> Figures:
    """Figs. 7–8 (robot 1's joint velocities with and without adaptation) and the two
    tracking errors in one figure."""
    names = adaptive["zeta_dot_names"]
    robot1 = names[0] if names.ndim == 2 else names
    for number, arrays, kind in ((7, adaptive, "adaptive"), (8, baseline, "non-adaptive")):
        yield (f"fig{number}_joint_velocities_robot1_{kind.replace('-', '')}.png",
               joint_velocities(arrays["t"], arrays["zeta_dot"][:, 0], robot1,
                                f"Joint velocities of robot 1, {kind} control, {name}"))
    yield "tracking_error_comparison.png", tracking_errors_compared(
        [(adaptive["t"], adaptive["e_o"], "adaptive"), (baseline["t"], baseline["e_o"], "non-adaptive")],
        f"Tracking error with and without adaptation, {name}")


def plants_figures(runs: dict[str, dict[str, np.ndarray]], name: str) -> Figures:
    """One scenario on several plants (``{label: arrays}``) in one figure."""
    first = next(iter(runs.values()))
    yield "plants_comparison.png", plants_compared(
        [(arrays["t"], arrays["e_o"], arrays["lambda_I"], label) for label, arrays in runs.items()],
        (first["t"], first["lambda_Id"]), f"{name} on each plant: tracking error and internal force")


def sweep_figures(histograms: dict[str, Histogram | None], summary: dict) -> Figures:
    """A sweep's histograms and, for a grid with one, its heat map."""
    yield "sweep_histograms.png", sweep_histograms(histograms, summary)
    if "heatmap" in summary:
        yield "sweep_heatmap.png", sweep_heatmap(summary)


def save(figures: Iterable[tuple[str, Figure]], folder: Path) -> list[Path]:
    """Write each figure into ``folder`` under its name, as PNG; their paths."""
    paths = []
    for name, fig in figures:
        paths.append(Path(folder) / name)
        fig.savefig(paths[-1])
    return paths
