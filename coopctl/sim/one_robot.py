"""The model plant of one robot alone, nothing grasped: its reduced dynamics (MODEL §1, §9)

    q̇ = H̄(q) ζ̇,    M¹(q) ζ̈ = B¹(q) τ − h¹(q, ζ̇) + J_g(q)ᵀ w

integrated by RK4 with the robot's compiled kernels at its true standard parameters, under
torques τ(t, q, ζ̇) of a control law that the caller gives as a CasADi function of time and
state — a continuous-time law, evaluated at every stage, so that the motion is as smooth as
the law — saturated at the robot's effort limits as motors saturate them (the MuJoCo plant's
``ctrlrange``), and a constant wrench w on the gripper (world axes, about the gripper frame's
origin; default none). One RK4 step calls the compiled kernels through CasADi's graph of
them, and a run is that step accumulated over its steps in one call (``mapaccum``). What
:mod:`coopctl.sim.mujoco.robot_plant` is on MuJoCo, here on the model.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.model.robot import RobotModel
from coopctl.model_format.errors import SimulationError


@dataclass(frozen=True)
class OneRobotRun:
    """Samples every ``dt`` from t = 0: q, ζ̇, the plant's ζ̈ and the (saturated) torques."""

    t: np.ndarray
    q: np.ndarray
    zeta_dot: np.ndarray
    zeta_ddot: np.ndarray
    tau: np.ndarray


class OneRobotPlant:
    """One robot of ``rob`` at standard parameters ``parameters`` (its robot file's by default)."""

    def __init__(self, rob: RobotModel, parameters: Sequence[float] | None = None,
                 wrench: Sequence[float] | None = None):
        self.rob = rob
        self.parameters = rob.standard_defaults() if parameters is None else np.asarray(parameters, dtype=float)
        self.wrench = None if wrench is None else np.asarray(wrench, dtype=float)

    def rate(self, law: ca.Function) -> ca.Function:
        """(t, [q; ζ̇]) ↦ ([q̇; ζ̈], τ applied) under ``law`` (t, q, ζ̇) ↦ τ."""
        f, p, n = self.rob.functions, ca.DM(self.parameters), self.rob.dims.coordinates
        effort = ca.DM(self.rob.limits.effort)
        t, state = ca.MX.sym("t"), ca.MX.sym("state", 2 * n - 1)
        q, zeta_dot = state[:n], state[n:]
        tau = ca.fmin(ca.fmax(law(t, q, zeta_dot), -effort), effort)
        force = ca.mtimes(f["B1"](q), tau) - f["h1"](q, zeta_dot, p)
        if self.wrench is not None:
            force += ca.mtimes(f["gripper_jacobian"](q).T, ca.DM(self.wrench))
        zeta_ddot = ca.solve(f["M1"](q, p), force)
        return ca.Function("one_robot_rate", [t, state],
                           [ca.vertcat(ca.mtimes(f["H_bar"](q), zeta_dot), zeta_ddot), tau])

    def run(self, q0: Sequence[float], zeta_dot0: Sequence[float], law: ca.Function, dt: float,
            steps: int) -> OneRobotRun:
        """``steps`` RK4 steps of ``dt`` from (q0, ζ̇0) under ``law``; a state that stops being
        finite stops the run (:class:`SimulationError`)."""
        n = len(q0)
        rate = self.rate(law)
        t, state = ca.MX.sym("t"), ca.MX.sym("state", 2 * n - 1)
        k1, tau = rate(t, state)
        k2 = rate(t + dt / 2, state + dt / 2 * k1)[0]
        k3 = rate(t + dt / 2, state + dt / 2 * k2)[0]
        k4 = rate(t + dt, state + dt * k3)[0]
        step = ca.Function("one_robot_step", [state, t],
                           [state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), k1[n:], tau])
        x0 = np.concatenate([np.asarray(q0, dtype=float), np.asarray(zeta_dot0, dtype=float)])
        times = dt * np.arange(steps + 1)
        after, accelerations, torques = step.mapaccum("one_robot_run", steps)(x0, times[None, :steps])
        states = np.vstack([x0, np.array(after).T])
        last_rate, last_tau = rate(times[-1], states[-1])
        accelerations = np.vstack([np.array(accelerations).T, np.array(last_rate).ravel()[n:]])
        torques = np.vstack([np.array(torques).T, np.array(last_tau).ravel()])
        bad = np.flatnonzero(~np.isfinite(states).all(axis=1))
        if bad.size:
            raise SimulationError(times[bad[0]], "the one-robot model plant's state is not finite")
        return OneRobotRun(t=times, q=states[:, :n], zeta_dot=states[:, n:], zeta_ddot=accelerations, tau=torques)
