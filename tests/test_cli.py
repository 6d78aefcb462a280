"""The command line: run, compare, plot write what the README says."""
import json
import subprocess
import sys

import numpy as np

from conftest import PROJECT

RUN_ARRAYS = {"t": 1, "x_o": 2, "xdot_o": 2, "x_od": 2, "xdot_od": 2, "q": 3, "zeta_dot": 3,
              "lambda_I": 2, "lambda_Id": 2, "tau": 3, "theta_hat": 2, "e_o": 2, "closure_residual": 1}
SUMMARY_KEYS = ("max_e_o_last_half", "rms_e_o_last_half", "max_e_I_after_1s", "max_abs_tau",
                "max_abs_tau_after_1s", "max_closure_residual", "max_cond_J_e", "theta_hat_final",
                "wall_time_s", "total_time_s", "sim_seconds_per_wall_second")
FIGURES = ("fig2_internal_force.png", "fig3_joint_positions_robot1.png", "fig4_joint_torques_robot1.png",
           "fig5_joint_positions_robot2.png", "fig6_joint_torques_robot2.png", "tracking_error.png",
           "parameter_estimates.png", "top_view.png")


def coopctl(*args):
    return subprocess.run([sys.executable, "-m", "coopctl", *args], capture_output=True, text=True,
                          cwd=PROJECT)


def test_run_writes_trajectory_summary_and_figures(tmp_path):
    out = tmp_path / "paper"
    result = coopctl("run", "paper", "--duration", "1.2", "--dt", "0.002", "--window", "0.6", "1.2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    with np.load(out / "trajectory.npz") as npz:
        steps = int(round(1.2 / 0.002)) + 1
        for name, ndim in RUN_ARRAYS.items():
            assert npz[name].ndim == ndim and npz[name].shape[0] == steps, name
        assert npz["q"].shape[1:] == (2, 5) and npz["tau"].shape[1:] == (2, 4)
        assert npz["zeta_dot"].shape[1:] == (2, 4) and npz["lambda_I"].shape[1] == 4
        assert np.isclose(npz["t"][-1], 1.2)
    summary = json.loads((out / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert summary[key] is not None, key
    assert np.shape(summary["max_abs_tau"]) == (2, 4)
    assert summary["total_time_s"] >= summary["wall_time_s"] > 0
    for figure in FIGURES:
        assert (out / figure).stat().st_size > 1000, figure
    assert "max ‖e_o‖" in result.stdout
    assert not list(tmp_path.glob(".paper.*"))        # nothing half-written left behind

    (out / "top_view.png").unlink()
    replot = coopctl("plot", str(out))
    assert replot.returncode == 0 and (out / "top_view.png").exists()


def test_no_adapt_freezes_the_estimate(tmp_path):
    out = tmp_path / "noadapt"
    result = coopctl("run", "paper", "--duration", "0.5", "--window", "0", "0.5", "--no-adapt", "--out", str(out))
    assert result.returncode == 0, result.stderr
    with np.load(out / "trajectory.npz") as npz:
        assert np.abs(npz["theta_hat"] - npz["theta_hat"][0]).max() == 0.0
    assert json.loads((out / "summary.json").read_text())["adaptive"] is False


def test_compare_writes_both_runs_and_figures_7_8(tmp_path):
    result = coopctl("compare", "paper_mass_switch", "--duration", "2.5", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    for folder in ("paper_mass_switch", "paper_mass_switch-noadapt"):
        assert (tmp_path / folder / "summary.json").exists()
    compare = tmp_path / "paper_mass_switch-compare"
    data = json.loads((compare / "comparison.json").read_text())
    assert data["ratio_adaptive_to_non_adaptive"]["rms_e_o_window"] > 0
    for figure in ("fig7_joint_velocities_robot1_adaptive.png", "fig8_joint_velocities_robot1_nonadaptive.png",
                   "tracking_error_comparison.png"):
        assert (compare / figure).exists()
    assert coopctl("plot", str(compare)).returncode == 0


def test_plot_refuses_a_folder_without_results(tmp_path):
    result = coopctl("plot", str(tmp_path))
    assert result.returncode == 2 and "not a results folder" in result.stderr
