"""The internal-force law for measured forces (``force_law = "integral"``) and the online
estimate of the robots for its feed-forward, on the rigid model plant's loop and on MuJoCo."""
from dataclasses import replace

import numpy as np
import pytest

from conftest import random_parameters
from coopctl.coupled import random_coupled_state
from coopctl.mujoco.force_estimator import InternalForceParameterEstimator
from coopctl.mujoco.force_law import on_model_plant
from coopctl.mujoco.from_scenario import sensor_map
from coopctl.mujoco.simulate import simulate_mujoco
from coopctl.scenario import ForceLaw, load_scenario
from coopctl.setup import setup
from coopctl.simulate import simulate


def _short(name: str, duration: float, **controller):
    over = {"duration": duration, "metrics": {"window": [0.0, duration]}}
    if controller:
        over["controller"] = controller
    return setup(load_scenario(name, over))


@pytest.mark.parametrize("K_fp", [0.0, 0.5])
def test_on_model_plant_solves_the_rigid_force_loop(K_fp):
    """For a constant λ_I⁰ + F = v the rigid loop gives e_I = v/(1 + K_P) exp(−K_I t/(1 + K_P))."""
    dt, K_I = 1e-3, 40.0
    v = np.array([3.0, -1.0, 0.5, 2.0])
    t = np.arange(2000) * dt
    law = ForceLaw(law="integral", K_fi=K_I * np.eye(4), K_fp=K_fp * np.eye(4))
    e = on_model_plant(np.tile(v, (len(t), 1)), dt, law)
    exact = v / (1 + K_fp) * np.exp(-K_I * t / (1 + K_fp))[:, None]
    # the trapezoidal rule is second order: error ≈ (K_I dt)² / 12 of the signal
    assert np.abs(e - exact).max() < (K_I * dt) ** 2 / 12 * np.abs(v).max()


def test_integral_law_on_mujoco_is_the_law_on_the_model_plant():
    """With measured forces and the nominal feed-forward the integral law runs, and once the
    start transient has settled its internal-force error is the one it has on the rigid
    model plant (where λ_I = λ_I⁰ + U_b holds at once): MuJoCo's force response is the rigid
    one at the law's bandwidth. The motion is the model plant's."""
    prepared = _short("paper_measured_forces", 1.0, force_estimator=False)
    mj = simulate_mujoco(prepared, force="measured")
    assert mj.completed, mj.message
    model = simulate(_short("paper", 1.0, kappa="model"))
    sc = prepared.scenario
    # on the model plant with κ model, e_I = (I + K_f)⁻¹ (λ_I⁰ + F)
    e_paper = model.outputs["lambda_I"] - model.outputs["lambda_Id"]
    e_model = on_model_plant(e_paper @ (np.eye(4) + sc.gains.K_f).T, sc.dt, sc.force_law)
    e_mujoco = mj.outputs["lambda_I"] - sc.gains.lambda_Id
    settled = mj.t >= 0.3
    assert np.abs(e_model[settled]).max() > 1.0                       # the comparison has teeth
    assert np.abs(e_mujoco[settled] - e_model[settled]).max() < 0.05 * np.abs(e_model[settled]).max()
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert np.abs(mj.outputs["e_o"] - model.outputs["e_o"]).max() < 0.02 * scale


@pytest.mark.parametrize("team", ["paper", "mixed_team"])
def test_estimator_recovers_the_internal_force_model(team):
    """Fed exact measurements y = Φ π_b at random closed-chain states and accelerations (π_b
    of random physical robots), the estimate is the regularised least-squares solution
    argmin Σ w dt/n_k² |y_k − Φ_k π|² + |π − π_nominal|²/p0 (normalised recursive least
    squares, unfiltered, n_k² = 1 + w τ_e tr(Φ_k P_{k−1} Φ_kᵀ)), and it predicts the internal
    force of fresh states a hundred times better than the nominal. For a team of different
    robots each model has its own columns of Φ."""
    prepared = setup(load_scenario(team))
    sc, robots = prepared.scenario, prepared.team
    grasps = [r.grasp for r in sc.robots]
    rng = np.random.default_rng(5)
    b_true = robots.full_parameters([random_parameters(rob, rng) for rob in robots.robots], np.zeros(0), [])
    b_nominal = robots.full_parameters([r.nominal_parameters for r in sc.robots], np.zeros(0), [])
    settings = replace(sc.force_law, estimator_filter=0.0)
    dt = 1e-3
    estimator = InternalForceParameterEstimator(robots, sensor_map(prepared),
                                                [r.nominal_parameters for r in sc.robots], dt, settings)
    assert np.array_equal(estimator.b, b_nominal)

    def sample():
        x_o, qs = random_coupled_state(robots, grasps, rng)
        return x_o, np.array(qs), rng.normal(size=(sc.m, 4)), rng.normal(size=(sc.m, 4))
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


def test_estimator_regressor_is_the_internal_force_of_the_robots_dynamics():
    """Φ(x_o, q, ζ̇, ζ̈) π_b is −(WᵀW)⁻¹Wᵀ J_e⁻ᵀ(M¹ζ̈ + C¹ζ̇ + G¹) of the robots' kernels (no
    disturbance), for robots of different models: each robot's base parameters enter
    through its own model's columns; the standard parameters written for the controller
    have the estimate's base parameters, robot by robot."""
    prepared = setup(load_scenario("mixed_team"))
    team, sc = prepared.team, prepared.scenario
    rng = np.random.default_rng(2)
    p = [random_parameters(rob, rng) for rob in team.robots]
    estimator = InternalForceParameterEstimator(team, sensor_map(prepared), p, 1e-3, sc.force_law)
    written = np.full(team.dims.standard * team.m, np.nan)
    estimator.write_standard_parameters(written)
    for rob, column, p_i in zip(team.robots, written.reshape(team.m, -1), p):
        assert np.allclose(rob.to_base(column), rob.to_base(p_i), rtol=1e-12, atol=1e-12)
    for _ in range(20):
        x_o, qs = random_coupled_state(team, [r.grasp for r in sc.robots], rng)
        zd, zdd = rng.normal(size=(2, 4)), rng.normal(size=(2, 4))
        F_e = np.concatenate([rob.J_e_inv(q).T @ (rob.M1(q, pi) @ a + rob.C1(q, v, pi) @ v + rob.G1(q, pi))
                              for rob, q, pi, v, a in zip(team.robots, qs, p, zd, zdd)])
        W = team.robots[0].object.W(x_o, np.array([0.5, 0.5]))
        expected = -np.linalg.solve(W.T @ W, W.T @ F_e)
        got = estimator.regressor(x_o, np.array(qs), zd, zdd) @ estimator.b
        assert np.allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_integral_law_with_estimated_robots_meets_one_newton():
    """The paper run with measured forces, the integral law and the feed-forward of the
    estimated robots: tracking as on the model plant, ‖e_I‖ ≤ 1 N once past the start, and
    the estimate of the dominant parameter (the platforms' yaw-inertia group) within a tenth
    of the nominal's error of the plant's after 1.5 s."""
    prepared = _short("paper_measured_forces", 1.5)
    sc, rob = prepared.scenario, prepared.team.robots[0]
    run = simulate_mujoco(prepared, force="measured")
    assert run.completed, run.message
    e_I = np.linalg.norm(run.outputs["lambda_I"] - sc.gains.lambda_Id, axis=1)
    assert e_I[run.t >= 1.0].max() <= 1.0
    assert run.metrics["max_e_I_after_1s"] == pytest.approx(e_I[run.t >= 1.0].max())
    model = simulate(_short("paper", 1.5))
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert np.abs(run.outputs["e_o"] - model.outputs["e_o"]).max() < 0.02 * scale
    yaw = rob.base_names.index("beta.platform.Izz")
    true, nominal = (rob.to_base(p)[yaw] for p in (sc.robots[0].true_parameters, sc.robots[0].nominal_parameters))
    assert abs(run.outputs["robot_base_estimate"][-1, yaw] - true) < 0.1 * abs(nominal - true)


@pytest.mark.parametrize("controller, key, reason", [
    ({"force_law": "pid"}, "controller.force_law", "expected one of paper, integral"),
    ({"K_fi": 40.0}, "controller.K_fi", 'belongs to force_law = "integral"'),
    ({"force_estimator": False}, "controller.force_estimator", 'belongs to force_law = "integral"'),
    ({"force_law": "integral", "kappa": "paper"}, "controller.kappa", 'kappa = "model"'),
    ({"force_law": "integral", "kappa": "model", "K_fi": -1.0}, "controller.K_fi", "positive definite"),
    ({"force_law": "integral", "kappa": "model", "K_fi": [40.0, 40.0]}, "controller.K_fi", "wrong shape"),
    ({"force_law": "integral", "kappa": "model", "K_fp": [0.0, -0.1, 0.0, 0.0]}, "controller.K_fp",
     "positive semi-definite"),
    ({"force_law": "integral", "kappa": "model", "estimator_weight": 0.0}, "controller.estimator_weight",
     "must be positive"),
    ({"force_law": "integral", "kappa": "model", "estimator_filter": -0.01}, "controller.estimator_filter",
     "at least 0"),
    ({"force_law": "integral", "kappa": "model", "force_estimator": 1}, "controller.force_estimator",
     "true or false"),
])
def test_force_law_keys_are_checked(controller, key, reason):
    """Each force-law key is refused with the file and the key when its value cannot be used,
    or when it belongs to the other law."""
    from coopctl.model_format.errors import InputError
    with pytest.raises(InputError) as refused:
        load_scenario("paper", {"controller": controller})
    assert refused.value.key == key and reason in refused.value.reason
    assert refused.value.source.endswith("paper.toml")


def test_force_law_keys_reach_the_law():
    """The integral law's defaults (κ model implied) and given values, as matrices."""
    default = load_scenario("paper", {"controller": {"force_law": "integral", "kappa": "model"}}).force_law
    assert np.array_equal(default.K_fi, 40.0 * np.eye(4)) and np.array_equal(default.K_fp, np.zeros((4, 4)))
    assert default.estimator and default.estimator_time == 1e-3
    given = load_scenario("paper_measured_forces", {"controller": {"K_fi": [10.0, 20.0, 30.0, 40.0],
                                                                   "estimator_prior": 3.0}})
    assert given.kappa == "model" and np.array_equal(np.diag(given.force_law.K_fi), [10, 20, 30, 40])
    assert given.force_law.estimator_prior == 3.0
