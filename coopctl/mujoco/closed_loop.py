"""The controller's step API closing the loop on the MuJoCo plant at the scenario's dt.

A prototype of the MuJoCo rollout on today's step API. Per control step k (t_k = k dt): read
the plant (object and robot states, grasp wrenches), form the internal force fed to the
controller, call :class:`coopctl.controller.Controller`, record, hold τ over the period
(MuJoCo substeps), integrate ϑ̂ (explicit Euler, as a digital controller does). A run stops
when MuJoCo reports an unstable simulation or ‖e_o‖ exceeds MAX_TRACKING_ERROR; the records
up to there are kept. The internal force fed to the controller is

- ``force="model"``: the rigid model's prediction at the measured state, the force loop closed
  exactly as on the model plant: λ_I = λ_Id + (I + K_f)⁻¹ (λ_I⁰ + F) with
  λ_I⁰ = Z(U_a − C*ẋ_o − G* − D) of the true parameters and disturbances;
- ``force="measured"``: what wrist F/T sensors read, λ_I = −(WᵀW)⁻¹ Wᵀ F_e from MuJoCo's grasp
  constraint forces, with the paper's law (``force_law="paper"``) or the integral law of
  :mod:`coopctl.mujoco.force_law` (``force_law="integral"``, which needs κ ``model``: the
  controller then runs with that feed-forward — with ``estimator`` settings, evaluated with
  the robot parameters estimated online, written into the controller's nominal-robot
  parameters each step — and the law's correction enters through the
  measured-force input of the step API, λ_in = λ_Id + K_f⁻¹(K_P e_I + K_I z), which makes the
  controller's U_b = λ_Id + F − K_P e_I − K_I z exactly).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from coopctl.controller import Controller
from coopctl.coupled import CoupledDynamics, CoupledKinematics, spec_lever_arms
from coopctl.kernels import Kernel
from coopctl.mujoco.force_estimator import EstimatorSettings, InternalForceParameterEstimator
from coopctl.mujoco.force_law import FORCE_LAWS, IntegralForceLaw, IntegralForceSettings
from coopctl.mujoco.from_scenario import scenario_plant
from coopctl.mujoco.mjcf import SceneOptions
from coopctl.mujoco.plant import MujocoPlant

FORCE_SOURCES = ("model", "measured")
MAX_TRACKING_ERROR = 10.0
"""‖e_o‖ beyond which a run is stopped as diverged."""


def model_internal_force(scenario) -> Kernel:
    """(x_o, ẋ_o, q (5m), U_a (4m), π_true (n_p × m), p_o, d (5 × m)) → λ_I⁰ = Z(U_a − C*ẋ_o − G* − D),
    the rigid model's internal force before U_b (11), true plant values."""
    rob, m = scenario.robot, scenario.m
    x_o, xdot_o = ca.SX.sym("x_o", 4), ca.SX.sym("xdot_o", 4)
    q = ca.SX.sym("q", 5, m)
    U_a = ca.SX.sym("U_a", 4 * m)
    p = ca.SX.sym("p", len(rob.physical_names), m)
    p_o, d = ca.SX.sym("p_o", 2), ca.SX.sym("d", 5, m)
    kin = CoupledKinematics(rob, tuple(np.asarray(r.grasp, float) for r in scenario.robots),
                            x_o, xdot_o, tuple(q[:, i] for i in range(m)))
    plant = CoupledDynamics(kin, [p[:, i] for i in range(m)], p_o, [d[:, i] for i in range(m)])
    return Kernel(ca.Function("model_internal_force", [x_o, xdot_o, ca.vec(q), U_a, ca.vec(p), p_o, ca.vec(d)],
                              [plant.internal_force(U_a)]))


def sensor_map(scenario) -> np.ndarray:
    """S0 = −(W₀ᵀW₀)⁻¹W₀ᵀ at φ = 0; W turns with the object (W(φ) = R̄(φ) W₀, R̄ the yaw rotation
    of each gripper's (f_x, f_y)), so λ_I = S0 R̄(φ)ᵀ F_e."""
    rob = scenario.robot
    grasps = [np.asarray(r.grasp, float) for r in scenario.robots]
    lever = spec_lever_arms(grasps)
    if lever is None:
        raise NotImplementedError("the MuJoCo loop reads internal forces for SPEC §2's two grasps only")
    W0 = rob.object.W(np.zeros(4), np.array(lever))
    return -np.linalg.solve(W0.T @ W0, W0.T)


@dataclass
class MujocoRun:
    """Records, one per control step from t = 0, and what the run measured."""

    t: np.ndarray
    records: dict[str, np.ndarray]
    completed: bool
    message: str
    wall_time_s: float
    changes: tuple[str, ...]
    timing: dict[str, float] = field(default_factory=dict)


def run_mujoco(scenario, force: str = "model", force_law: str = "paper",
               law_settings: IntegralForceSettings | None = None,
               options: SceneOptions | None = None,
               progress: Callable[[float, float], None] | None = None,
               controller: Controller | None = None,
               estimator: EstimatorSettings | None = None) -> MujocoRun:
    """The scenario's closed loop on MuJoCo (see the module docstring). ``controller``: any
    object with the step API of :class:`coopctl.controller.Controller` (``theta_hat0``,
    ``step``); default the scenario's."""
    if force not in FORCE_SOURCES:
        raise ValueError(f"force must be one of {FORCE_SOURCES}")
    if force_law not in FORCE_LAWS:
        raise ValueError(f"force_law must be one of {FORCE_LAWS}")
    if force_law == "integral":
        scenario = scenario.with_changes(kappa="model")
    S0 = sensor_map(scenario)
    plant: MujocoPlant = scenario_plant(scenario, options, S0)
    controller = controller if controller is not None else Controller(scenario)
    m, n = scenario.m, scenario.steps
    dt = scenario.dt
    lam_d = scenario.gains.lambda_Id
    K_f = scenario.gains.K_f
    I_plus_K_f = np.eye(len(lam_d)) + K_f
    law = None
    if force == "measured" and force_law == "integral":
        law = IntegralForceLaw(law_settings or IntegralForceSettings(), len(lam_d), dt)
        K_f_inv = np.linalg.inv(K_f)
        if np.allclose(K_f, K_f[0, 0] * np.eye(len(lam_d))):
            K_f_inv = 1.0 / K_f[0, 0]          # a scalar: one multiplication a step
    if force == "model":
        predict = model_internal_force(scenario)
        p_true = np.column_stack([r.true_parameters for r in scenario.robots]).ravel(order="F")
    theta = controller.theta_hat0.copy()
    n_lambda = len(lam_d)
    parameters = None
    if estimator is not None:
        if law is None:
            raise ValueError("the parameter estimator belongs to the integral force law with measured forces")
        rob = scenario.robot
        parameters = InternalForceParameterEstimator(rob, S0, rob.to_base(scenario.nominal_parameters),
                                                     dt, estimator)
        nominal_slice = controller.structure.params.slice("robot_nominal")
        U_b_applied = lam_d.copy()
        estimates = np.full((n + 1, len(rob.base_names)), np.nan)
    sensors = np.full((n + 1, plant.sensor_vector.size), np.nan)
    rec = {name: np.full((n + 1, *shape), np.nan) for name, shape in {
        "tau": (m, 4), "theta_hat": (len(theta),), "e_o": (4,), "U_b": (n_lambda,),
        "lambda_I_fed": (n_lambda,)}.items()}
    t_all = np.arange(n + 1) * dt
    schedule = scenario.object_true.at(t_all)
    switches = set(np.flatnonzero(np.any(np.diff(schedule, axis=0) != 0, axis=1)) + 1)
    plant.set_object_inertials(*schedule[0])
    timing = {"plant_step": 0.0, "read": 0.0, "controller": 0.0, "force": 0.0}
    message, completed, k = "completed", True, 0
    limit = MAX_TRACKING_ERROR ** 2
    clock = time.perf_counter
    start = clock()
    for k in range(n + 1):
        t = t_all[k]
        if k in switches:
            plant.set_object_inertials(*schedule[k])
        c0 = clock()
        meas = plant.read()
        sensors[k] = plant.sensor_vector
        c1 = clock()
        if force == "model":
            first = controller.step(t, meas.x_o, meas.xdot_o, meas.q, theta, lam_d)
            feedforward = first.U_b - lam_d
            d_now = np.column_stack([r.disturbance.bias + r.disturbance.amplitude
                                     * np.sin(r.disturbance.frequency * t + r.disturbance.phase)
                                     for r in scenario.robots]).ravel(order="F")
            lam0 = predict(meas.x_o, meas.xdot_o, meas.q.T.ravel(order="F"), first.U_a, p_true,
                           schedule[k], d_now)
            lam_in = lam_d + np.linalg.solve(I_plus_K_f, lam0 + feedforward)
        elif law is not None:
            correction = law.correction(meas.lambda_I - lam_d)
            if parameters is not None:
                # the feed-forward (κ model) with the estimated robots in place of the nominal
                b_hat = parameters.update(meas.x_o, meas.q, meas.zeta_dot, meas.lambda_I, U_b_applied)
                estimates[k] = b_hat
                controller.parameters[nominal_slice] = scenario.robot.from_base(b_hat)
            lam_in = lam_d - np.dot(K_f_inv, correction)
        else:
            lam_in = meas.lambda_I
        c2 = clock()
        out = controller.step(t, meas.x_o, meas.xdot_o, meas.q, theta, lam_in)
        c3 = clock()
        rec["tau"][k], rec["theta_hat"][k], rec["e_o"][k] = out.tau, theta, out.e_o
        rec["U_b"][k], rec["lambda_I_fed"][k] = out.U_b, lam_in
        if parameters is not None:
            U_b_applied = out.U_b
        size = float(out.e_o @ out.e_o)
        if not size <= limit:                      # also catches NaN
            completed = False
            message = (f"stopped at t = {t:.4f} s: the tracking error ‖e_o‖ = {np.sqrt(size):.3g} "
                       f"left {MAX_TRACKING_ERROR:g} (diverged)")
            break
        if not np.isfinite(out.tau).all():         # MuJoCo would zero them and carry on
            completed, message = False, f"stopped at t = {t:.4f} s: non-finite torques"
            break
        if k == n:
            break
        c4 = clock()
        if not plant.step(out.tau):
            completed, message = False, f"stopped at t = {t + dt:.4f} s: {plant.unstable}"
            break
        theta = theta + dt * out.theta_hat_dot
        c5 = clock()
        timing["read"] += c1 - c0
        timing["force"] += c2 - c1
        timing["controller"] += c3 - c2
        timing["plant_step"] += c5 - c4
        if progress is not None and k % 500 == 0:
            progress(t, scenario.duration)
    wall = clock() - start
    steps = max(k, 1)
    records = {name: v[:k + 1] for name, v in rec.items()}
    for name, (sl, shape) in plant.sensor_layout.items():
        records[name] = sensors[:k + 1, sl].reshape(k + 1, *shape)
    records["lambda_I_measured"] = records.pop("lambda_I")
    records["lambda_I"] = records["lambda_I_measured"] if force == "measured" else records["lambda_I_fed"]
    records["x_od"] = records["x_o"] - records["e_o"]
    records["object_true"] = schedule[:k + 1]
    if parameters is not None:
        records["robot_base_estimate"] = estimates[:k + 1]
    return MujocoRun(t=t_all[:k + 1], records=records,
                     completed=completed, message=message, wall_time_s=wall,
                     changes=plant.scene.changes,
                     timing={name: value / steps for name, value in timing.items()})


def metrics(run: MujocoRun, lambda_Id: np.ndarray, window: tuple[float, float] = (5.0, 10.0)) -> dict:
    """max and RMS ‖e_o‖ over the window, max ‖e_I‖ after 1 s, max |lateral slip|."""
    t, r = run.t, run.records
    e_o = np.linalg.norm(r["e_o"], axis=1)
    e_I = np.linalg.norm(r["lambda_I"] - lambda_Id, axis=1)
    inside = (t >= window[0]) & (t <= window[1] + 1e-12)
    after = t >= 1.0
    return {"completed": run.completed, "message": run.message,
            "max_e_o_window": float(e_o[inside].max()) if inside.any() else None,
            "rms_e_o_window": float(np.sqrt(np.mean(e_o[inside] ** 2))) if inside.any() else None,
            "max_e_I_after_1s": float(e_I[after].max()) if after.any() else None,
            "max_lateral_slip": float(np.abs(r["lateral_slip"]).max()),
            "wall_time_s": run.wall_time_s}
