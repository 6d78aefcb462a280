"""Driving an excitation on one robot, on the model plant (:mod:`coopctl.sim.one_robot`) or on
MuJoCo (:mod:`coopctl.sim.mujoco.robot_plant`), into a log (:mod:`.logs`).

The tracking law is computed torque on the nominal model (the robot file's parameters):

    τ = B¹⁻¹ (M̂¹ (ζ̈_d + K_d (ζ̇_d − ζ̇) + K_p e) + ĥ¹),    e = [0, θ_d − θ, q_d − q (joints)]

with K_p = ω_n², K_d = 2 ζ ω_n (the excitation's gains): the base's forward speed is
tracked by its rate only (its distance matters to no dynamics), the heading and the joints by
position and rate. The model plant evaluates it at every RK4 stage (a continuous-time law);
MuJoCo (integrated by RK4, :data:`MUJOCO_SCENE`) holds it over each control period ``dt`` (a
digital one: the log says so, ``tau_held``). Either plant starts at the
trajectory's state at t = 0 (moving: a real robot would ramp into it). The log holds q, ζ̇ and
the torques the motors applied (saturated at the effort limits) at every step.

A plant's truth is the robot file's parameters, or those inertials perturbed as a sweep
perturbs them (:func:`coopctl.studies.sweep.perturbed_parameters`, ``--spread``, ``--seed``).
"""
from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from coopctl.model.robot import RobotModel
from coopctl.sim.mujoco.mjcf import SceneOptions
from coopctl.sim.one_robot import OneRobotPlant
from coopctl.studies.identify.excitation import Excitation
from coopctl.studies.identify.logs import RobotLog
from coopctl.studies.sweep import perturbed_parameters
from coopctl.symbolic.kernel import Kernel

PLANTS = ("model", "mujoco")
MUJOCO_SCENE = SceneOptions(integrator="RK4")
"""MuJoCo's scene for a drive: its implicit integrators (the default ``implicitfast``, and
``Euler``) take joint damping implicitly, (M + hD) v̇ = f, so a damped joint moves as if its
inertia were h·D larger — TIAGo's wrist by 2.5 % of its armature at h = 0.5 ms, its torso by
0.5 kg — a bias of the simulator that identification would report as the robot's; RK4 has
none (and TIAGo's damped wrist, which needs the armature, is not too stiff for it at 0.5 ms)."""


def true_parameters(rob: RobotModel, spread: float, seed: int) -> np.ndarray:
    """The robot file's standard parameters, its bodies' inertials perturbed by ±``spread``."""
    p = rob.standard_defaults()
    return p if spread == 0 else perturbed_parameters(rob, p, np.random.default_rng(seed), spread)


def tracking_law(rob: RobotModel, exc: Excitation) -> ca.Function:
    """The computed-torque law of the module docstring on the nominal model: (t, q, ζ̇) ↦ τ."""
    f, p = rob.functions, ca.DM(rob.standard_defaults())
    kp, kd = exc.natural_frequency ** 2, 2 * exc.damping_ratio * exc.natural_frequency
    t = ca.MX.sym("t")
    q, zeta_dot = ca.MX.sym("q", rob.dims.coordinates), ca.MX.sym("zeta_dot", rob.dims.quasi_velocities)
    q_d, rate_d, acc_d = exc.series(t)
    error = ca.vertcat(0, q_d[2:] - q[2:])
    command = acc_d + kd * (rate_d - zeta_dot) + kp * error
    tau = ca.solve(f["B1"](q), ca.mtimes(f["M1"](q, p), command) + f["h1"](q, zeta_dot, p))
    return ca.Function("tracking_law", [t, q, zeta_dot], [tau], ["t", "q", "zeta_dot"], ["tau"])


def drive(rob: RobotModel, exc: Excitation, plant: str, parameters: np.ndarray,
          progress: Callable[[float, float], None] | None = None) -> RobotLog:
    """The log of ``exc`` driven on ``plant`` (``model`` or ``mujoco``) whose robot has the
    standard parameters ``parameters``."""
    law = tracking_law(rob, exc)
    q0, rate0, _ = (x[0] for x in exc.desired(0.0))
    if plant == "model":
        run = OneRobotPlant(rob, parameters).run(q0, rate0, law, exc.dt, exc.steps)
        if progress is not None:
            progress(exc.duration, exc.duration)
        return RobotLog(rob.directory, run.t, run.q, run.zeta_dot, run.tau)
    from coopctl.sim.mujoco.robot_plant import RobotPlant

    mujoco_plant = RobotPlant.of(rob, parameters, control_period=exc.dt, options=MUJOCO_SCENE)
    mujoco_plant.reset(q0, rate0)
    effort, command = rob.limits.effort, Kernel(law)
    steps = exc.steps
    t, q, zeta_dot, tau = (np.zeros(steps + 1), np.zeros((steps + 1, q0.size)), np.zeros((steps + 1, rate0.size)),
                           np.zeros((steps + 1, rate0.size)))
    for k in range(steps + 1):
        state = mujoco_plant.read()
        t[k], q[k], zeta_dot[k] = k * exc.dt, state.q, state.zeta_dot
        tau[k] = np.clip(command(t[k], state.q, state.zeta_dot), -effort, effort)
        mujoco_plant.step(tau[k])
        if progress is not None and k % 1000 == 0:
            progress(t[k], exc.duration)
    return RobotLog(rob.directory, t, q, zeta_dot, tau, tau_held=True)
