"""The MuJoCo team plant for robots from URDF: a mixed team (TIAGo and the UR5 platform, both
redundant) holding a spatial6 object — the wrist sensors' internal force at a static hold is
the model's; a short closed loop on MuJoCo tracks as the held loop does, its records in the
held loop's layouts; the actuators saturate at the efforts; and what the plant cannot do is
refused."""
from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np
import pytest

from coopctl.dynamics.task import quaternion_rotation
from coopctl.model_format.errors import InputError
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.held_loop import efforts
from coopctl.sim.mujoco.chunk_source import check_force, torque_limited
from coopctl.sim.mujoco.from_scenario import scenario_scene, sensor_map
from coopctl.sim.mujoco.plant import MujocoPlant
from coopctl.sim.mujoco.simulate import simulate_mujoco
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate

GRAVITY = 9.81
SHORT = {"duration": 0.2, "metrics": {"window": [0.1, 0.2]}}


@pytest.fixture(scope="module")
def mixed():
    """tiago_ur5 started at the path's speed (no start from rest): its first steps saturate
    TIAGo's wheels and press MuJoCo's at their friction limit, the hard case."""
    return setup(load_scenario("tiago_ur5", {**SHORT, "desired": {"start": 0.0}}))


def static_hold(prepared, lam: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Torques that hold the team and the object still at the initial state with internal force
    λ, and the grasp wrenches they make (MODEL §2, §11, in numpy from the kernels): the object's
    statics J_oᵀF_e = −G_o with F_e = −(J_oᵀ)⁺G_o − Wλ, W = [−J_1o⁻ᵀJ_2oᵀR̄; R̄]; each robot's
    statics u_i = G¹_i − J_ieᵀF_ie (F_ie the object's wrench on gripper i), τ_i = (B¹_i)⁻¹u_i."""
    sc, robots = prepared.scenario, prepared.team.robots
    x_o = np.asarray(sc.plant.x_o0)
    R = np.array(quaternion_rotation(ca.DM(x_o[3:])))
    R_bar = np.block([[R, np.zeros((3, 3))], [np.zeros((3, 3)), R]])
    J_io = [np.array(robots[0].symbolic["object6_J_io"](x_o, c.grasp)) for c in sc.controller.robots]
    J_o = np.vstack(J_io)
    W = np.vstack([-np.linalg.solve(J_io[0].T, J_io[1].T @ R_bar), R_bar])
    G_o = np.r_[0.0, 0.0, sc.plant.object_true.at(0.0)[0] * GRAVITY, 0.0, 0.0, 0.0]
    F_e = -J_o @ np.linalg.solve(J_o.T @ J_o, G_o) - W @ lam
    taus = []
    for i, rob in enumerate(robots):
        q, p = prepared.q0[i], sc.plant.robots[i].true_parameters
        u = np.asarray(rob.G1(q, p)).ravel() - np.asarray(rob.gripper_jacobian(q)).T @ F_e[6 * i:6 * i + 6]
        taus.append(np.linalg.solve(np.asarray(rob.B1(q)), u))
    return taus, F_e.reshape(2, 6)


def test_wrist_sensors_read_the_models_internal_force_at_a_static_hold(mixed):
    """TIAGo and the UR5 platform hold the box still on the model's static torques for an
    internal force λ with every component of a few newtons or N m (no disturbance): once MuJoCo's
    soft contacts and welds have settled (50 ms), the object has not moved (1e-5 m, measured
    1.4e-6), each wrist sensor reads the model's grasp wrench — force and moment about the
    gripper — and λ_I = −(WᵀW)⁻¹WᵀF_e is λ, both to 1e-3 (measured 4e-5 N). The first step,
    before the contacts carry the load, is off by a tenth of a newton: the check has teeth."""
    sc = mixed.scenario
    lam = np.array([5.0, -2.0, 1.5, 0.4, -0.3, 0.2])
    taus, F_e = static_hold(mixed, lam)
    assert all(np.all(np.abs(t) < e) for t, e in zip(taus, efforts(sc, mixed.team.robots)))
    plant = MujocoPlant(scenario_scene(mixed), sc.dt, sensor_map=sensor_map(mixed))
    plant.reset(mixed.q0, sc.plant.x_o0)
    plant.set_object_inertials(*sc.plant.object_true.at(0.0))
    plant.step(tuple(taus))
    assert np.abs(plant.read().lambda_I - lam).max() > 0.05
    for _ in range(49):
        plant.step(tuple(taus))
    meas = plant.read()
    assert np.abs(meas.x_o - sc.plant.x_o0).max() < 1e-5
    assert np.allclose(meas.F_e, F_e, rtol=0, atol=1e-3)
    assert np.allclose(meas.lambda_I, lam, rtol=0, atol=1e-3)


@pytest.fixture(scope="module")
def short_runs(mixed):
    return {"model plant": simulate(mixed), "model": simulate_mujoco(mixed, force="model"),
            "measured": simulate_mujoco(mixed, force="measured")}


@pytest.mark.parametrize("force", ["model", "measured"])
def test_mixed_team_on_mujoco_tracks_as_on_the_held_loop(short_runs, mixed, force):
    """0.2 s of tiago_ur5 on MuJoCo (μ = 1) with the model's λ_I (the held loop's sensors at
    MuJoCo's state under the torques applied) and with the wrist sensors': completed, every
    wheel on the ground, and the object's error is the held loop's to 5 % of its scale at every
    step (the start's transient is the largest of the run)."""
    model, run = short_runs["model plant"], short_runs[force]
    assert model.completed and run.completed, run.message
    assert run.metrics["min_wheel_load"] > 0 and run.metrics["max_tilt"] < 1e-3
    assert run.plant["force"] == force and run.plant["plant"] == "mujoco"
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert scale > 1e-3
    assert np.abs(run.outputs["e_o"] - model.outputs["e_o"]).max() < 0.05 * scale


def test_records_of_a_team_of_real_robots(short_runs, mixed):
    """The MuJoCo records are in the held loop's layouts with MuJoCo's after them: each
    robot's 6-D grasp wrench; the redundant robots' ζ̇ in the state is the measured one; τ is
    the command saturated at the efforts and ``saturated`` marks where the command exceeded
    them, whose share of the steps is the summary's max_saturation_fraction."""
    model, run = short_runs["model plant"], short_runs["measured"]
    records = len(run.t)
    assert set(model.outputs) <= set(run.outputs)
    assert run.outputs["F_e"].shape == (records, 2, 6)
    # per-robot blocks of robots of different sizes: records × robots × the larger size, NaN-padded
    assert np.array_equal(run.states["zeta_dot"], run.outputs["zeta_dot"], equal_nan=True)
    assert np.isfinite(run.states["zeta_dot"][:, 1, :8]).all() and np.nanmax(np.abs(run.states["zeta_dot"])) > 0.01
    fractions = []
    for i, limit in enumerate(efforts(mixed.scenario, mixed.team.robots)):
        command, applied = run.outputs["tau_command"][:, i, :limit.size], run.outputs["tau"][:, i, :limit.size]
        saturated = run.outputs["saturated"][:, i, :limit.size] > 0.5
        assert np.array_equal(applied, np.clip(command, -limit, limit))
        assert np.array_equal(saturated, np.abs(command) > limit)
        fractions.append(saturated.mean(axis=0).max())
    assert max(fractions) > 0                                      # the start saturates TIAGo's wheels
    assert run.metrics["max_saturation_fraction"] == pytest.approx(max(fractions), abs=1e-9)


def test_actuators_saturate_at_the_efforts(mixed):
    """The scene's motors have the held loop's limits (TIAGo's URDF efforts, the UR5 platform's
    unlimited wheels), and MuJoCo applies a command beyond them at the limit."""
    sc = mixed.scenario
    plant = MujocoPlant(scenario_scene(mixed), sc.dt)
    limits = np.concatenate(efforts(sc, mixed.team.robots))
    assert np.array_equal(plant.effort, limits) and np.isinf(limits).any()
    plant.reset(mixed.q0, sc.plant.x_o0)
    command = np.where(np.isfinite(limits), 2 * limits, 1.0) * np.resize([1.0, -1.0], limits.size)
    plant.accelerate(command)
    assert np.array_equal(plant.data.actuator_force, np.clip(command, -limits, limits))


def test_what_the_team_plant_cannot_take_is_refused(mixed, tmp_path):
    """The integral law takes the model's λ_I only from the held loop (torque-limited robots);
    robot rows of the wrong sizes are refused, not reshaped."""
    check_force(mixed.scenario, "model", mixed.team.robots)       # torque-limited: the held loop's λ_I
    assert torque_limited(mixed.scenario)
    paper = load_scenario("paper_measured_forces", SHORT)
    assert not torque_limited(paper)
    with pytest.raises(InputError, match="run it with --force measured"):
        check_force(paper, "model")
    plant = MujocoPlant(scenario_scene(mixed), mixed.scenario.dt)
    with pytest.raises(ValueError, match=r"q: expected rows of sizes \[11, 9\]"):
        plant.reset([mixed.q0[0], mixed.q0[0]], mixed.scenario.plant.x_o0)
    names = [mujoco.mj_id2name(plant.model, mujoco.mjtObj.mjOBJ_ACTUATOR, k) for k in range(plant.model.nu)]
    assert names[:2] == ["r0_wheel_left_joint", "r0_wheel_right_joint"] and names[10] == "r1_wheel_left_joint"
