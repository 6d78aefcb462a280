"""Helpers of the MuJoCo tests: MuJoCo's own rigid constraint solution at a state."""
from __future__ import annotations

import mujoco
import numpy as np

from coopctl.mujoco.plant import MujocoPlant


def constraint_rows_times_velocity(plant: MujocoPlant) -> np.ndarray:
    mujoco.mj_forward(plant.model, plant.data)
    d = plant.data
    return np.asarray(d.efc_J).reshape(d.nefc, plant.model.nv) @ d.qvel


def rigid_solution(plant: MujocoPlant, h: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(q̈, constraint forces) of MuJoCo's mass matrix, bias forces, applied forces and
    constraint Jacobian at the plant's state with every constraint row rigid (contacts
    bilateral, no slip): [M Jᵀ; J 0] [a; −f] = [τ + f_applied − c; −J̇ v], J̇ v by central
    differences of J v along the motion. Redundant rows (four supports and two wheels for
    three tilt dofs) make the system singular; the least-squares solution is exact in a and
    in the forces of non-redundant rows."""
    mdl, d = plant.model, plant.data
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    rates = []
    for sign in (1.0, -1.0):
        d.qpos[:] = qpos
        mujoco.mj_integratePos(mdl, d.qpos, qvel, sign * h)
        rates.append(constraint_rows_times_velocity(plant))
    d.qpos[:] = qpos
    mujoco.mj_forward(mdl, d)
    J = np.asarray(d.efc_J).reshape(d.nefc, mdl.nv).copy()
    if rates[0].shape != (d.nefc,) or rates[1].shape != (d.nefc,):
        raise AssertionError("the constraint rows changed along the finite difference")
    J_dot_v = (rates[0] - rates[1]) / (2 * h)
    M = np.zeros((mdl.nv, mdl.nv))
    mujoco.mj_fullM(mdl, d, M)
    rhs_dyn = d.qfrc_actuator + d.qfrc_applied + d.qfrc_passive - d.qfrc_bias
    n = mdl.nv
    K = np.block([[M, J.T], [J, np.zeros((d.nefc, d.nefc))]])
    solution, *_ = np.linalg.lstsq(K, np.concatenate([rhs_dyn, -J_dot_v]), rcond=None)
    return solution[:n], -solution[n:]


def law_on_model_plant(scenario, law_settings, estimator_settings):
    """e_I(t) and the final estimate of the integral law with the parameter estimator on the
    rigid model plant, where λ_I = λ_I⁰ + U_b at once and the motion does not depend on U_b:
    along the model run, λ_I⁰ from the κ ``off`` run (e_I = (I + K_f)⁻¹ λ_I⁰ there), the
    feed-forward F from the controller (κ ``model``) with the estimated robot parameters,
    and e_I = λ_I⁰ + F − K_I z, z advanced like the discrete law."""
    from coopctl.controller import Controller
    from coopctl.mujoco.closed_loop import sensor_map
    from coopctl.mujoco.force_estimator import InternalForceParameterEstimator
    from coopctl.mujoco.force_law import IntegralForceLaw
    from coopctl.simulate import simulate

    sc = scenario.with_changes(kappa="off")
    run = simulate(sc)
    lam_d, K_f = sc.gains.lambda_Id, sc.gains.K_f
    lambda_0 = (run.outputs["lambda_I"] - run.outputs["lambda_Id"]) @ (np.eye(len(lam_d)) + K_f).T
    controller = Controller(scenario.with_changes(kappa="model"))
    rob = scenario.robot
    estimator = InternalForceParameterEstimator(rob, sensor_map(sc), rob.to_base(sc.nominal_parameters),
                                                sc.dt, estimator_settings)
    law = IntegralForceLaw(law_settings, len(lam_d), sc.dt)
    nominal = controller.structure.params.slice("robot_nominal")
    grasps = [np.asarray(r.grasp, float) for r in sc.robots]
    e_I = np.zeros_like(lambda_0)
    U_b = lam_d.copy()
    for k, t in enumerate(run.t):
        x_o, xdot_o, q = run.states["x_o"][k], run.states["xdot_o"][k], run.states["q"][k].T
        zeta_dot = run.outputs["zeta_dot"][k].T
        # the measurement of this instant: λ_I = λ_I⁰ + U_b with the U_b now applied, and the
        # model's accelerations ζ̈_i = L_i ẍ_o + L̇_i ẋ_o
        zeta_ddot = []
        for q_i, zd, g in zip(q, zeta_dot, grasps):
            J_inv = rob.J_e_inv(q_i)
            L = J_inv @ rob.object.J_io(x_o, g)
            zeta_ddot.append(L @ run.outputs["xddot_o"][k] + J_inv @ (
                rob.object.J_io_dot(x_o, xdot_o, g) @ xdot_o - rob.J_e_dot(q_i, zd) @ zd))
        b_hat = estimator.update(x_o, q, zeta_dot, lambda_0[k] + U_b, U_b, np.array(zeta_ddot))
        controller.parameters[nominal] = rob.from_base(b_hat)
        F = controller.step(t, x_o, xdot_o, q, run.states["theta_hat"][k], lam_d).U_b - lam_d
        # e = λ⁰ + F + correction(e), correction = −K_I (z + dt e): solve for e
        K_I = law.K_I
        e = np.linalg.solve(np.eye(len(lam_d)) + law.dt * K_I + law.K_P, lambda_0[k] + F - K_I @ law.integral)
        law.correction(e)
        U_b = lam_d + F - law.K_P @ e - K_I @ law.integral
        e_I[k] = e
    return run.t, e_I, estimator.b
