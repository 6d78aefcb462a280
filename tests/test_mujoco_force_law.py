"""The controller on the MuJoCo plant: λ_I from the model, the paper's force law and the
integral law with measured forces."""
import numpy as np
import pytest

from coopctl.mujoco.closed_loop import run_mujoco, sensor_map
from coopctl.mujoco.force_estimator import EstimatorSettings, InternalForceParameterEstimator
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


def test_estimator_recovers_the_internal_force_model(paper):
    """Fed exact measurements y = Φ π_b at random closed-chain states and accelerations (π_b of
    a random physical robot), the estimate is the regularised least-squares solution
    argmin Σ w dt/n_k² |y_k − Φ_k π|² + |π − π_nominal|²/p0 (normalised recursive least
    squares, unfiltered, n_k² = 1 + w τ_e tr(Φ_k P_{k−1} Φ_kᵀ)), and it predicts the internal
    force of fresh states a hundred times better than the nominal."""
    from conftest import random_parameters
    from coopctl.coupled import random_coupled_state
    sc = load_scenario("paper")
    grasps = [np.asarray(r.grasp, float) for r in sc.robots]
    rng = np.random.default_rng(5)
    b_true = paper.to_base(random_parameters(paper, rng))
    b_nominal = paper.to_base(sc.nominal_parameters)
    settings = EstimatorSettings(estimator_filter=0.0)
    dt = 1e-3
    estimator = InternalForceParameterEstimator(paper, sensor_map(sc), b_nominal, dt, settings)

    def sample():
        x_o, qs = random_coupled_state(paper, grasps, rng)
        return x_o, np.array(qs), rng.normal(size=(2, 4)), rng.normal(size=(2, 4))
    w = settings.estimator_weight * dt
    information = np.eye(len(b_true)) / settings.estimator_prior
    target = b_nominal / settings.estimator_prior
    for _ in range(1000):              # each step removes at most ≈ dt/τ_e of the error
        x_o, q, zd, zdd = sample()
        Phi = estimator.regressor(x_o, q, zd, zdd)
        weight = w / (1 + w * estimator.steps * np.trace(Phi @ estimator.P @ Phi.T))
        information += weight * Phi.T @ Phi
        target += weight * Phi.T @ (Phi @ b_true)
        estimator.update(x_o, q, zd, Phi @ b_true, np.zeros(4), zdd)
    ridge = np.linalg.solve(information, target)
    assert np.abs(estimator.b - ridge).max() < 1e-8 * np.abs(ridge).max()
    for _ in range(20):
        x_o, q, zd, zdd = sample()
        Phi = estimator.regressor(x_o, q, zd, zdd)
        assert (np.abs(Phi @ (estimator.b - b_true)).max()
                < 1e-2 * np.abs(Phi @ (b_nominal - b_true)).max())


def test_integral_law_with_estimated_robots_meets_one_newton(short_paper):
    """The paper run with measured forces, the integral law and the feed-forward of the
    estimated robots: tracking as on the model plant, ‖e_I‖ ≤ 1 N once past the start, and
    the estimate of the dominant parameter (the platforms' yaw-inertia group) within a tenth
    of the nominal's error of the plant's after 1.5 s (it converges over τ_e-scaled steps)."""
    rob = short_paper.robot
    run = run_mujoco(short_paper, force="measured", force_law="integral", estimator=EstimatorSettings())
    assert run.completed, run.message
    e_I = np.linalg.norm(run.records["lambda_I"] - short_paper.gains.lambda_Id, axis=1)
    assert e_I[run.t >= 1.0].max() <= 1.0
    model = simulate(short_paper)
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert np.abs(run.records["e_o"] - model.outputs["e_o"]).max() < 0.02 * scale
    yaw = rob.base_names.index("beta.platform.Izz")
    true, nominal = (rob.to_base(p)[yaw] for p in (short_paper.robots[0].true_parameters,
                                                   short_paper.nominal_parameters))
    assert abs(run.records["robot_base_estimate"][-1, yaw] - true) < 0.1 * abs(nominal - true)
