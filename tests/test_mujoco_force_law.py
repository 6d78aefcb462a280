"""The controller on the MuJoCo plant: λ_I from the model, the paper's force law and the
integral law with measured forces."""
import numpy as np
import pytest

from coopctl.mujoco.closed_loop import run_mujoco
from coopctl.mujoco.force_law import IntegralForceSettings, on_model_plant
from coopctl.scenario import load_scenario
from coopctl.simulate import simulate


@pytest.fixture(scope="module")
def short_paper():
    return load_scenario("paper", {"duration": 1.5})


@pytest.mark.parametrize("K_fp", [0.0, 0.5])
def test_on_model_plant_solves_the_rigid_force_loop(K_fp):
    """For a constant λ_I⁰ + F = v the rigid loop gives e_I = v/(1 + K_P) exp(−K_I t/(1 + K_P))."""
    dt, K_I = 1e-3, 40.0
    v = np.array([3.0, -1.0, 0.5, 2.0])
    t = np.arange(2000) * dt
    e = on_model_plant(np.tile(v, (len(t), 1)), dt, IntegralForceSettings(K_fi=K_I, K_fp=K_fp))
    exact = v / (1 + K_fp) * np.exp(-K_I * t / (1 + K_fp))[:, None]
    # the trapezoidal rule is second order: error ≈ (K_I dt)² / 12 of the signal
    assert np.abs(e - exact).max() < (K_I * dt) ** 2 / 12 * np.abs(v).max()


def test_model_force_feed_reproduces_the_model_plant(short_paper):
    """λ_I fed from the model (the model plant's exact force loop) at MuJoCo's state: the
    object tracks as on the model plant, to the compliance of contacts and grasps."""
    sc = short_paper.with_changes(duration=1.0)
    mj, model = run_mujoco(sc, force="model"), simulate(sc)
    assert mj.completed
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert np.abs(mj.records["e_o"] - model.outputs["e_o"]).max() < 0.02 * scale
    assert np.abs(mj.records["lateral_slip"]).max() < 5e-3          # m/s: rolls without slipping


def test_paper_force_law_diverges_on_measured_forces(short_paper, tmp_path, monkeypatch):
    """K_f = 5000 around the measured λ_I of a compliant chain: unstable within milliseconds,
    reported as such (and MuJoCo's warning kept, not logged into the working directory)."""
    monkeypatch.chdir(tmp_path)
    run = run_mujoco(short_paper.with_changes(duration=0.05), force="measured", force_law="paper")
    assert not run.completed and "unstable" in run.message
    assert run.t[-1] < 0.02
    assert list(tmp_path.iterdir()) == []


def test_integral_law_on_mujoco_is_the_law_on_the_model_plant(short_paper):
    """With measured forces the integral law runs, and once the start transient has settled
    its internal-force error is the one it has on the rigid model plant (where λ_I = λ_I⁰ + U_b
    holds at once): MuJoCo's force response is the rigid one at the law's bandwidth. The
    motion is the model plant's."""
    settings = IntegralForceSettings(K_fi=40.0)
    mj = run_mujoco(short_paper, force="measured", force_law="integral", law_settings=settings)
    assert mj.completed, mj.message
    model = simulate(short_paper.with_changes(kappa="model"))
    e_paper = model.outputs["lambda_I"] - model.outputs["lambda_Id"]
    e_model = on_model_plant(e_paper @ (np.eye(4) + short_paper.gains.K_f).T, short_paper.dt, settings)
    e_mujoco = mj.records["lambda_I"] - short_paper.gains.lambda_Id
    settled = mj.t >= 0.3
    assert np.abs(e_model[settled]).max() > 1.0                       # the comparison has teeth
    assert np.abs(e_mujoco[settled] - e_model[settled]).max() < 0.05 * np.abs(e_model[settled]).max()
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert np.abs(mj.records["e_o"] - model.outputs["e_o"]).max() < 0.02 * scale
