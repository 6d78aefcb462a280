"""The figures, by what a reader sees, read back from the figure objects after they are
written: titles, axis labels, legends, the data each line shows and the limits of the data,
the heat map's tick labels at its cells' centres; and ``coopctl plot`` drawing from the saved
files what the command drew."""
from __future__ import annotations

import numpy as np
import pytest

from coopctl.report.figures import (comparison_figures, plants_figures, run_figures, save, sweep_figures,
                                    sweep_heatmap)
from coopctl.report.results import summary, trajectory_arrays
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate
from coopctl.studies.run_statistics import array_histograms
from conftest import run_cli, run_module
from figure_reading import catch_saved, overlapping_tick_labels, read, same_picture

PAPER_LAMBDA = ["λ_Ix compression [N]", "λ_Iy shear [N]", "λ_Iβ bending [N m]", "λ_Iz vertical shear [N]"]
Q = ["x [m]", "y [m]", "θ [rad]", "θ₁ [rad]", "θ₂ [rad]"]
TAU = ["τ_l [N m]", "τ_r [N m]", "τ₁ [N m]", "τ₂ [N m]"]
SHORT = ["--duration", "1.0", "--window", "0.5", "1.0"]


@pytest.fixture(scope="module")
def run():
    """A short run of the integral force law with the force estimator (its extra arrays),
    a MuJoCo run's arrays made up, and a third robot: robot 1's arrays once more."""
    scenario = load_scenario("paper_measured_forces", {"duration": 1.0, "metrics": {"window": [0.5, 1.0]}})
    result = simulate(setup(scenario))
    arrays, data = trajectory_arrays(result), summary(result)
    rng = np.random.default_rng(0)
    for key in ("q", "tau", "zeta_dot"):
        arrays[key] = arrays[key][:, [0, 1, 0]]
    records = len(arrays["t"])
    arrays["lateral_slip"] = 1e-3 * rng.standard_normal((records, 3))
    arrays["F_e"] = np.cumsum(rng.standard_normal((records, 3, 4)), axis=0)
    return arrays, {**data, "plant": "mujoco", "force": "measured"}


def written(figures, folder) -> dict:
    """The figures, written into ``folder`` first (what is read is what was drawn)."""
    figures = dict(figures)
    save(figures.items(), folder)
    return figures


def shows(fig, title: str, panels: list[dict]) -> None:
    """``fig`` has ``title`` and, panel by panel, the ``ylabel`` (and ``xlabel``, ``legend``)
    given, its lines the given (x, y) in order (``style`` "--": dashed), its data limits
    the extremes of those lines, and its view all of them."""
    got_title, axes = read(fig)
    assert got_title == title
    assert overlapping_tick_labels(fig) == []
    assert len(axes) == len(panels)
    for ax, panel in zip(axes, panels):
        assert ax.ylabel == panel["ylabel"]
        assert ax.xlabel == panel.get("xlabel", "")
        assert ax.legend == panel.get("legend", [])
        assert len(ax.lines) == len(panel["lines"])
        for (x, y, style), (x_want, y_want, *dashed) in zip(ax.lines, panel["lines"]):
            assert np.array_equal(x, x_want) and np.allclose(y, y_want, rtol=1e-12, atol=1e-15)   # norms: round-off
            assert style == (dashed[0] if dashed else "-")
        xs = np.concatenate([line[0] for line in panel["lines"]])
        ys = np.concatenate([line[1] for line in panel["lines"]])
        assert np.allclose(ax.data_limits, (xs.min(), xs.max(), ys.min(), ys.max()))
        x0, x1, y0, y1 = ax.view
        assert x0 <= xs.min() and xs.max() <= x1 and y0 <= ys.min() and ys.max() <= y1


def stacked(t, columns, labels, desired=None) -> list[dict]:
    """The panels of a figure of one panel per column over time, the desired values dashed."""
    panels = [{"ylabel": label, "lines": [(t, columns[:, k])] + ([] if desired is None else [(t, desired[:, k], "--")])}
              for k, label in enumerate(labels)]
    panels[-1]["xlabel"] = "t [s]"
    if desired is not None:
        panels[0]["legend"] = ["desired"]
    return panels


def test_a_runs_figures_show_each_quantity_of_its_own_robot(run, tmp_path):
    arrays, data = run
    t = arrays["t"]
    figures = written(run_figures(arrays, data), tmp_path)
    assert list(figures) == [
        "fig2_internal_force.png", "fig3_joint_positions_robot1.png", "fig4_joint_torques_robot1.png",
        "fig5_joint_positions_robot2.png", "fig6_joint_torques_robot2.png", "joint_positions_robot3.png",
        "joint_torques_robot3.png", "tracking_error.png", "parameter_estimates.png", "top_view.png",
        "force_integral.png", "robot_base_estimate.png", "lateral_slip.png", "grasp_wrenches.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(figures)
    of = ", paper_measured_forces (adaptive, mujoco, λ_I measured)"
    shows(figures["fig2_internal_force.png"], "Internal force λ_I (Fig. 2)" + of,
          stacked(t, arrays["lambda_I"], PAPER_LAMBDA, arrays["lambda_Id"]))
    for robot, (positions, torques) in enumerate((("fig3_", "fig4_"), ("fig5_", "fig6_"), ("", ""))):
        shows(figures[f"{positions}joint_positions_robot{robot + 1}.png"], f"Joint positions of robot {robot + 1}" + of,
              stacked(t, arrays["q"][:, robot], Q))
        shows(figures[f"{torques}joint_torques_robot{robot + 1}.png"], f"Joint torques of robot {robot + 1}" + of,
              stacked(t, arrays["tau"][:, robot], TAU))
    e_o = arrays["e_o"]
    shows(figures["tracking_error.png"], "Object tracking error" + of, [{
        "ylabel": "tracking error [m, rad]", "xlabel": "t [s]",
        "legend": ["e_o,x", "e_o,y", "e_o,z", "e_o,φ", "‖e_o‖"],
        "lines": [(t, e_o[:, k]) for k in range(4)] + [(t, np.sqrt((e_o ** 2).sum(axis=1)))]}])
    for name, title, values, names in (
            ("parameter_estimates.png", "Parameter estimates ϑ̂ (coupled base set)", "theta_hat", "theta_names"),
            ("robot_base_estimate.png", "Robots' base parameters π̂ (force estimator)", "robot_base_estimate",
             "robot_base_names")):
        assert len(arrays[names]) > 10
        shows(figures[name], title + of, [{"ylabel": "", "xlabel": "t [s]", "legend": list(arrays[names]),
                                           "lines": [(t, arrays[values][:, k]) for k in range(len(arrays[names]))]}])
    shows(figures["force_integral.png"], "Internal-force integral z" + of,
          stacked(t, arrays["force_integral"], ["∫ e_I,1", "∫ e_I,2", "∫ e_I,3", "∫ e_I,4"]))
    q = arrays["q"]
    shows(figures["top_view.png"], "Top view (arrows: headings)" + of, [{
        "ylabel": "y [m]", "xlabel": "x [m]",
        "legend": ["object, desired", "object", "robot 1 axle midpoint", "robot 2 axle midpoint",
                   "robot 3 axle midpoint"],
        "lines": [(arrays["x_od"][:, 0], arrays["x_od"][:, 1], "--"), (arrays["x_o"][:, 0], arrays["x_o"][:, 1])]
                 + [(q[:, i, 0], q[:, i, 1]) for i in range(3)]}])
    slip = 1000 * np.abs(arrays["lateral_slip"])
    shows(figures["lateral_slip.png"], f"Platforms' lateral slip (max {slip.max():.2f} mm/s)" + of, [{
        "ylabel": "lateral slip [mm/s]", "xlabel": "t [s]", "legend": ["robot 1", "robot 2", "robot 3"],
        "lines": [(t, slip[:, i]) for i in range(3)]}])
    wrenches = [{"ylabel": label, "lines": [(t, arrays["F_e"][:, i, k]) for i in range(3)]}
                for k, label in enumerate(["f_x [N]", "f_y [N]", "f_z [N]", "τ_β [N m]"])]
    wrenches[0]["legend"] = ["robot 1", "robot 2", "robot 3"]
    wrenches[-1]["xlabel"] = "t [s]"
    shows(figures["grasp_wrenches.png"], "Grasp wrenches F_e (the grasp constraints)" + of, wrenches)


def test_a_comparisons_figures_show_robot_1_and_both_errors(run, tmp_path):
    arrays, _ = run
    t = arrays["t"]
    baseline = {**arrays, "e_o": 2 * arrays["e_o"], "zeta_dot": arrays["zeta_dot"][:, ::-1]}
    figures = written(comparison_figures(arrays, baseline, "study"), tmp_path)
    assert list(figures) == ["fig7_joint_velocities_robot1_adaptive.png",
                             "fig8_joint_velocities_robot1_nonadaptive.png", "tracking_error_comparison.png"]
    names = list(arrays["zeta_dot_names"][0])
    shows(figures["fig7_joint_velocities_robot1_adaptive.png"], "Joint velocities of robot 1, adaptive control, study",
          stacked(t, arrays["zeta_dot"][:, 0], names))
    shows(figures["fig8_joint_velocities_robot1_nonadaptive.png"],
          "Joint velocities of robot 1, non-adaptive control, study", stacked(t, baseline["zeta_dot"][:, 0], names))
    norm = np.sqrt((arrays["e_o"] ** 2).sum(axis=1))
    shows(figures["tracking_error_comparison.png"], "Tracking error with and without adaptation, study", [{
        "ylabel": "‖e_o‖", "xlabel": "t [s]", "legend": ["adaptive", "non-adaptive"],
        "lines": [(t, norm), (t, 2 * norm)]}])


def test_a_comparison_of_plants_shows_each_plant_and_the_desired_force(run, tmp_path):
    arrays, _ = run
    t = arrays["t"]
    other = {**arrays, "e_o": 3 * arrays["e_o"], "lambda_I": arrays["lambda_I"] - 1}
    figures = written(plants_figures({"model": arrays, "mujoco, λ_I measured": other}, "study"), tmp_path)
    assert list(figures) == ["plants_comparison.png"]
    norm = np.sqrt((arrays["e_o"] ** 2).sum(axis=1))
    labels = ["model", "mujoco, λ_I measured"]
    panels = [{"ylabel": "‖e_o‖", "legend": labels, "lines": [(t, norm), (t, 3 * norm)]}]
    panels += [{"ylabel": label, "lines": [(t, arrays["lambda_I"][:, k]), (t, other["lambda_I"][:, k]),
                                           (t, arrays["lambda_Id"][:, k], "--")]}
               for k, label in enumerate(PAPER_LAMBDA)]
    panels[-1]["xlabel"] = "t [s]"
    shows(figures["plants_comparison.png"], "study on each plant: tracking error and internal force", panels)


def grid_summary(values, x_values, y_values) -> dict:
    return {"scenario": "paper", "sweep": "gains", "runs": 24, "completed": 22, "seed": 3, "spread": 0.3,
            "runs_per_point": 4, "points": [{}] * 6, "axes": {"K_p": x_values, "Gamma": y_values},
            "heatmap": {"x": "K_p", "y": "Gamma", "x_values": x_values, "y_values": y_values,
                        "metric": "rms_e_o_window", "statistic": "median", "pooled_axes": [], "values": values}}


def test_the_heat_map_labels_every_cell_at_its_centre(tmp_path):
    """Each axis value a tick label at its cells' centre (read from the image's extent), each
    cell its value; read after the figure is written (writing once replaced the ticks)."""
    x_values, y_values = [2.0, 4.0, 8.0, 16.0], [0.0, 0.5]
    values = [[0.125, None, 0.5, 0.0625], [1.5, 2.25, 3.0, 4.75]]
    fig = sweep_heatmap(grid_summary(values, x_values, y_values))
    save([("sweep_heatmap.png", fig)], tmp_path)
    title, (ax,) = read(fig)
    assert overlapping_tick_labels(fig) == []
    assert title == "gains (paper): median of rms_e_o_window over 4 plants per point"
    assert (ax.xlabel, ax.ylabel) == ("K_p (× I)", "Γ (γ, × I)")
    image = fig.axes[0].get_images()[0]
    left, right, bottom, top = image.get_extent()
    x_centres = left + (np.arange(4) + 0.5) * (right - left) / 4
    y_centres = bottom + (np.arange(2) + 0.5) * (top - bottom) / 2
    assert [label for _, label in ax.xticks] == ["2", "4", "8", "16"]
    assert [label for _, label in ax.yticks] == ["0", "0.5"]
    assert np.allclose([x for x, _ in ax.xticks], x_centres) and np.allclose([y for y, _ in ax.yticks], y_centres)
    shown = {(round(x, 9), round(y, 9)): text for x, y, text in ax.texts}
    want = {"0.125": (0, 0), "no run\ncompleted": (1, 0), "0.5": (2, 0), "0.0625": (3, 0),
            "1.5": (0, 1), "2.25": (1, 1), "3": (2, 1), "4.75": (3, 1)}
    assert shown == {(round(x_centres[j], 9), round(y_centres[i], 9)): text for text, (j, i) in want.items()}
    colour_bar = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(colour_bar) == 1 and colour_bar[0].get_ylabel() == "median of rms_e_o_window"


def test_a_sweeps_histograms_count_its_completed_runs(tmp_path):
    rng = np.random.default_rng(2)
    metrics = {key: rng.uniform(0.0675, 0.084, 40) for key in                  # labels of 5 digits
               ("max_e_o_window", "rms_e_o_window", "max_e_I_after_1s", "max_abs_tau_after_1s")}
    for key in metrics:
        metrics[key][[3, 17]] = np.nan                        # two runs that stopped
    summary = {"scenario": "paper", "runs": 40, "completed": 38, "seed": 5, "spread": 0.3}
    figures = written(sweep_figures(array_histograms(metrics), summary), tmp_path)
    assert list(figures) == ["sweep_histograms.png"]                       # no grid: no heat map
    title, axes = read(figures["sweep_histograms.png"])
    assert title == "paper: 38/40 runs, true parameters ±30 % (seed 5)"
    assert overlapping_tick_labels(figures["sweep_histograms.png"]) == []
    assert [ax.xlabel for ax in axes] == ["max ‖e_o‖ over the window", "RMS ‖e_o‖ over the window",
                                          "max ‖e_I‖ after 1 s [N]", "max |τ| after 1 s [N m]"]
    for ax, values in zip(axes, metrics.values()):
        finite = values[np.isfinite(values)]
        assert ax.ylabel == "runs" and sum(ax.bars) == 38 == len(finite)
        assert np.allclose(ax.data_limits[:2], (finite.min(), finite.max()))
    grid = grid_summary([[1.0, 2.0], [3.0, 4.0]], [1.0, 2.0], [0.0, 5.0])
    assert list(dict(sweep_figures(array_histograms(metrics), grid))) == ["sweep_histograms.png", "sweep_heatmap.png"]


@pytest.mark.parametrize("kind", ["run", "compare", "sweep grid"])
def test_coopctl_plot_draws_from_the_saved_files_what_the_command_drew(kind, tmp_path, capsys, monkeypatch):
    """For every kind of results folder (a comparison of plants: tests/test_mujoco_cli.py)."""
    if kind == "sweep grid":
        sweep_file = tmp_path / "grid.toml"
        sweep_file.write_text('name = "grid"\nscenario = "paper"\nruns_per_point = 2\nspread = 0.2\nseed = 1\n'
                              '[axes]\nK_p = [4.0, 12.0]\nGamma = [0.0, 0.5, 5.0]\n')
        command, folder = ["sweep", str(sweep_file), "--duration", "0.5", "--window", "0.25", "0.5"], "out"
    else:
        command, folder = [kind, "paper", *SHORT], "out" if kind == "run" else "out/paper-compare"
    saved = catch_saved(monkeypatch)
    assert run_cli(capsys, *command, "--out", str(tmp_path / "out"))[0] == 0
    by_command = saved[-1]                       # a comparison's own figures come after its runs'
    assert len(saved) == {"run": 1, "compare": 3, "sweep grid": 1}[kind]
    assert len(by_command) == {"run": 8, "compare": 3, "sweep grid": 2}[kind]
    assert run_cli(capsys, "plot", str(tmp_path / folder))[0] == 0
    drawn = saved[-1]
    assert drawn is not by_command and drawn.keys() == by_command.keys()
    for name in drawn:
        same_picture(drawn[name], by_command[name], rtol=1e-5 if kind == "sweep grid" else 0.0)  # sweep.csv: 6 digits


def test_a_commands_files_are_those_coopctl_plot_writes(tmp_path):
    """``coopctl run`` and ``coopctl plot`` of its folder, each in a fresh process, write
    the same files, byte for byte."""
    out = tmp_path / "paper"
    result = run_module("coopctl", "run", "paper", *SHORT, "--out", str(out))
    assert result.returncode == 0, result.stderr
    drawn = {path.name: path.read_bytes() for path in out.glob("*.png")}
    assert len(drawn) == 8
    for path in out.glob("*.png"):
        path.unlink()
    assert run_module("coopctl", "plot", str(out)).returncode == 0
    assert {path.name: path.read_bytes() for path in out.glob("*.png")} == drawn
