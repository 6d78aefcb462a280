"""The closed loop (MODEL §3, §5, §6): the compiled rollout, the force loop, Theorem 1's
Lyapunov identity, reparametrisation invariance, m = 3."""
import numpy as np
import pytest

from conftest import PAPER_SCENARIO, ROBOTS, SCENARIOS, THREE_ROBOTS, generate, scenario_text, write_scenario
from coopctl.model.robot import load_robot
from coopctl.dynamics.closure import closure_residual
from coopctl.symbolic.kernel import Kernel
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.closed_loop import CHUNK, MEASURED_OUTPUTS
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate


def run(scenario, **options):
    return simulate(setup(scenario), **options)


@pytest.fixture(scope="module")
def paper_scenario():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def paper_run(paper_scenario):
    return run(paper_scenario.with_changes(duration=1.5))


@pytest.mark.parametrize("threads", [1, 2])
def test_compiled_rollout_equals_per_step_evaluation(paper_scenario, threads):
    """The chunked rollout (sequential, or pipelined on two threads) is the compiled RK4 step
    applied step by step across a chunk boundary, the step is RK4 on the compiled
    state derivative, and each record's outputs are the compiled outputs at its state."""
    sc = paper_scenario.with_changes(duration=(CHUNK + 100) * paper_scenario.dt)
    prepared = setup(sc)
    result = simulate(prepared, threads=threads)
    structure = prepared.structure
    step = Kernel(structure.compiled["rk4_step"])
    rhs = Kernel(structure.compiled["rhs_state"])
    outputs = Kernel(structure.compiled["outputs"])
    P = prepared.parameters
    dt = sc.dt
    s = prepared.initial_state
    states, records = [], []
    for k in range(sc.steps + 1):
        t = k * dt
        u = sc.plant.object_true.at(np.array([t]))[0]
        states.append(s)
        records.append(outputs(t, s, u, P))
        if k == sc.steps:
            break
        s_next = step(s, t, u, P)
        if k < 3:                       # RK4 by hand on the state derivative
            k1 = rhs(t, s, u, P)
            k2 = rhs(t + dt / 2, s + dt / 2 * k1, u, P)
            k3 = rhs(t + dt / 2, s + dt / 2 * k2, u, P)
            k4 = rhs(t + dt, s + dt * k3, u, P)
            assert np.allclose(s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), s_next, rtol=0, atol=1e-14)
        s = s_next
    states, records = np.array(states), np.array(records)
    assert len(result.t) == sc.steps + 1
    packed = np.array([structure.state_layout.pack({b: v[k] for b, v in result.states.items()})
                       for k in range(len(result.t))])
    outputs_packed = np.array([structure.output_layout.pack({b: v[k] for b, v in result.outputs.items()})
                               for k in range(len(result.t))])
    assert np.abs(packed - states).max() < 1e-12 * max(1.0, np.abs(states).max())
    assert np.abs(outputs_packed - records).max() < 1e-12 * max(1.0, np.abs(records).max())


def test_measured_outputs_are_the_outputs_without_what_a_plant_measures(paper_run):
    """The outputs a measuring plant's records take (MuJoCo's) are the full outputs on every
    block they keep and zero on the blocks the plant measures itself."""
    prepared = setup(load_scenario("paper").with_changes(duration=1.5))
    structure, layout, records = prepared.structure, prepared.structure.output_layout, 60
    states = np.array([structure.state_layout.pack({b: v[k] for b, v in paper_run.states.items()})
                       for k in range(0, records * 20, 20)])
    t = paper_run.t[:records * 20:20][None, :]
    u = prepared.scenario.plant.object_true.at(t[0])
    full = structure.outputs_over_steps(records)(t, states.T, u.T, prepared.parameters)
    kept = structure.measured_outputs_over_steps(records)(t, states.T, u.T, prepared.parameters)
    measured = np.zeros(layout.size, dtype=bool)
    for block in MEASURED_OUTPUTS:
        measured[layout.slice(block)] = True
    assert measured.any() and not measured.all()
    assert np.all(kept[measured] == 0.0) and np.abs(full[measured]).max() > 0.0
    assert np.abs(kept[~measured] - full[~measured]).max() <= 1e-12 * np.abs(full[~measured]).max()


@pytest.fixture(scope="module")
def mixed_run():
    """The paper robot and the tall robot (another model) carry the object for 1.5 s."""
    return run(load_scenario("mixed_team", {"duration": 1.5, "metrics": {"window": [0.5, 1.5]}}))


@pytest.mark.parametrize("which", ["paper", "mixed team"])
def test_force_loop_matches_the_constrained_dynamics(which, paper_run, mixed_run):
    """λ_I recorded = what a force sensor would read (λ_I = −(WᵀW)⁻¹ Wᵀ F_e) when the
    recorded torques act on the plant: robots M¹ζ̈ + C¹ζ̇ + G¹ + d¹ = B¹τ + J_eᵀ f_e (each
    robot its own model), object M_o ẍ_o + G_o = −J_oᵀ F_e, ζ̈ = L ẍ_o + L̇ ẋ_o, solved
    together in numpy."""
    res = paper_run if which == "paper" else mixed_run
    paper_scenario = res.scenario
    robots = res.setup.team.robots
    rob = robots[0]
    grasps = [r.grasp for r in paper_scenario.controller.robots]
    lever = (0.5, 0.5)
    for k in range(0, len(res.t), 97):
        t, x_o, xdot_o = res.t[k], res.states["x_o"][k], res.states["xdot_o"][k]
        q = res.states["q"][k]
        tau = res.outputs["tau"][k]
        p_o = res.schedule[k]
        rows_a, rows_b = [], []
        unknowns = 4 + 8                      # ẍ_o and F_e
        A_obj = np.zeros((4, unknowns))
        A_obj[:, :4] = rob.object.M_o(p_o)
        J_o = np.vstack([rob.object.J_io(x_o, g) for g in grasps])
        A_obj[:, 4:] = J_o.T
        rows_a.append(A_obj)
        rows_b.append(-rob.object.G_o(p_o))
        for i, rob in enumerate(robots):
            Je, Jo = rob.J_e(q[i]), rob.object.J_io(x_o, grasps[i])
            L = np.linalg.solve(Je, Jo)
            zd = L @ xdot_o
            L_dot = np.linalg.solve(Je, rob.object.J_io_dot(x_o, xdot_o, grasps[i]) - rob.J_e_dot(q[i], zd) @ L)
            p = paper_scenario.plant.robots[i].true_parameters
            d = paper_scenario.plant.robots[i].disturbance
            d1 = rob.H_bar(q[i]).T @ (d.bias + d.amplitude * np.sin(d.frequency * t + d.phase))
            M1 = rob.M1(q[i], p)
            A = np.zeros((4, unknowns))
            A[:, :4] = M1 @ L
            A[:, 4 + 4 * i:8 + 4 * i] = -Je.T
            rows_a.append(A)
            rows_b.append(rob.B1(q[i]) @ tau[i] - M1 @ L_dot @ xdot_o - rob.C1(q[i], zd, p) @ zd
                          - rob.G1(q[i], p) - d1)
        solution = np.linalg.solve(np.vstack(rows_a), np.concatenate(rows_b))
        F_e = solution[4:]
        W = rob.object.W(x_o, lever)
        lambda_sensor = -np.linalg.solve(W.T @ W, W.T @ F_e)
        assert np.allclose(lambda_sensor, res.outputs["lambda_I"][k], rtol=0, atol=1e-7)
        assert np.allclose(solution[:4], res.outputs["xddot_o"][k], rtol=0, atol=1e-8)
        # and the loop is closed as MODEL §5 writes it: λ_I = λ_Id + e_I
        e_I = res.outputs["lambda_I"][k] - res.outputs["lambda_Id"][k]
        assert np.allclose(res.outputs["lambda_Id"][k], paper_scenario.controller.gains.lambda_Id)
        assert np.linalg.norm(e_I) < 1.0


@pytest.mark.parametrize("team", ["paper", "mixed team"])
def test_lyapunov_identity(tmp_path, team):
    """V(t) + ∫₀ᵗ rᵀK_p r ds = V(0) for V = ½ rᵀℳr + ½ ϑ̃ᵀΓ⁻¹ϑ̃ when the plant is exactly
    parametrised (the robots of each model identical, constant bias disturbances), adaptive
    from the nominal estimate (MODEL §6a) — for a mixed team this holds only if each model
    has parameters of its own in the coupled set."""
    base = PAPER_SCENARIO if team == "paper" else (SCENARIOS / "mixed_team.toml").read_text()
    text = scenario_text(
        ("disturbance = { amplitude = [0.1, -0.2, -0.05, 0.0, 0.0], frequency = 1.0 }",
         "disturbance = { bias = [0.3, -0.2, 0.1, 0.05, -0.1] }"),
        ("disturbance = { amplitude = [0.2, -0.2, 0.0, 0.0, 0.0], frequency = 1.0 }",
         "disturbance = { bias = [-0.1, 0.2, 0.0, 0.1, 0.05] }"),
        ("duration = 10.0", "duration = 2.0"), ("window = [5.0, 10.0]", "window = [1.0, 2.0]"),
        base=base)
    sc = load_scenario(write_scenario(tmp_path, text))
    assert sc.controller.robots[1].model.name == ("paper" if team == "paper" else "tall")
    res = run(sc)
    assert res.completed
    theta_tilde = res.states["theta_hat"] - res.structure.theta_true(sc.plant)
    gamma = sc.controller.gains.Gamma
    V = 0.5 * res.outputs["rMr"][:, 0] + 0.5 * np.sum(theta_tilde ** 2, axis=1) / gamma
    balance = V + res.states["dissipation"][:, 0]
    dissipated = res.states["dissipation"][-1, 0]
    assert dissipated > 0.05 * V[0]          # V really changed: the identity has teeth
    assert np.abs(balance - V[0]).max() < 1e-6 * dissipated


@pytest.fixture(scope="module")
def paper_quasi_folder(tmp_path_factory):
    """The paper robot with the paper's quasi-velocities [ẏ, θ̇], generated for the tests."""
    folder = tmp_path_factory.mktemp("paper_quasi")
    robot_file = folder / "paper_quasi.toml"
    robot_file.write_text((ROBOTS / "paper.toml").read_text()
                          .replace('quasi_velocities = "unicycle"', 'quasi_velocities = "paper"')
                          .replace('name = "paper"', 'name = "paper_quasi"'))
    assert generate(robot_file, folder / "models" / "paper_quasi").returncode == 0
    return folder


def test_quasi_velocities_give_the_same_trajectory(paper_quasi_folder, monkeypatch, tmp_path):
    monkeypatch.setenv("COOPCTL_MODELS", str(paper_quasi_folder / "models"))
    base = scenario_text(("duration = 10.0", "duration = 3.0"), ("window = [5.0, 10.0]", "window = [1.0, 3.0]"))
    unicycle = load_scenario(write_scenario(tmp_path, base, "unicycle"))
    paper = load_scenario(write_scenario(
        tmp_path, base.replace(str(ROBOTS / "paper.toml"), str(paper_quasi_folder / "paper_quasi.toml")),
        "paperquasi"))
    assert load_robot(paper.controller.robots[0].model).quasi_velocities == "paper"
    a, b = run(unicycle), run(paper)
    assert a.completed and b.completed
    assert np.abs(a.states["q"] - b.states["q"]).max() < 1e-9
    assert np.abs(a.outputs["lambda_I"] - b.outputs["lambda_I"]).max() < 1e-7
    assert np.abs(a.outputs["tau"] - b.outputs["tau"]).max() < 1e-7 * np.abs(a.outputs["tau"]).max()


def test_three_robots_carry_the_object_and_hold_their_internal_forces(tmp_path):
    text = scenario_text(
        ("lambda_Id = [5.0, 0.0, 0.0, 0.0]", "lambda_Id = [-4.0, 0.0, 0.0, 0.0, 0.0, -3.0, 0.0, 0.0]"),
        ('kappa = "paper"', 'kappa = "off"'),
        ("duration = 10.0", "duration = 3.0"), ("window = [5.0, 10.0]", "window = [1.0, 3.0]"),
        ("[controller]", THREE_ROBOTS + "\n[controller]"))
    sc = load_scenario(write_scenario(tmp_path, text))
    assert sc.m == 3 and sc.controller.n_lambda == 8
    res = run(sc)
    assert res.completed, res.message
    e_I = res.outputs["lambda_I"] - res.outputs["lambda_Id"]
    after = res.t >= 1.0
    assert np.linalg.norm(e_I[after], axis=1).max() < 0.2
    assert res.outputs["closure_residual"].max() < 1e-8
    assert np.linalg.norm(res.outputs["e_o"][res.t >= 2.0], axis=1).max() < 0.3
    # the three robots' configurations close the chain at the end
    q_end = res.states["q"][-1]
    assert closure_residual(res.setup.team.robots, list(q_end), res.states["x_o"][-1],
                            [r.grasp for r in sc.controller.robots]) < 1e-8


def test_paper_scenario_meets_the_acceptance_bounds(paper_scenario):
    """Issue 3's acceptance: adaptive max ‖e_o‖ over [5, 10] s ≤ 0.1 and below the
    non-adaptive run's; max ‖e_I‖ over [1, 10] s ≤ 0.15 N; closure ≤ 1e-6; ϑ̂ bounded."""
    adaptive, baseline = run(paper_scenario), run(paper_scenario.with_changes(controller=paper_scenario.controller.with_changes(adaptive=False)))
    late = adaptive.t >= 5.0
    e_a = np.linalg.norm(adaptive.outputs["e_o"], axis=1)[late].max()
    e_b = np.linalg.norm(baseline.outputs["e_o"], axis=1)[late].max()
    assert e_a <= 0.1 and e_a < e_b
    e_I = np.linalg.norm(adaptive.outputs["lambda_I"] - adaptive.outputs["lambda_Id"], axis=1)
    assert e_I[adaptive.t >= 1.0].max() <= 0.15
    assert adaptive.outputs["closure_residual"].max() <= 1e-6
    assert np.abs(adaptive.states["theta_hat"]).max() < 1e3


def test_mass_switch_acceptance():
    sc = load_scenario("paper_mass_switch")
    a, b = run(sc), run(sc.with_changes(controller=sc.controller.with_changes(adaptive=False)))
    window = a.t >= 2.0

    def rms(res):
        return np.sqrt(np.mean(np.linalg.norm(res.outputs["e_o"], axis=1)[window] ** 2))
    assert rms(a) <= 0.6 * rms(b)
    switches = np.flatnonzero(np.diff(a.schedule[:, 0]) != 0) + 1
    assert np.allclose(a.t[switches], [2, 4, 6, 8, 10])   # on step boundaries
