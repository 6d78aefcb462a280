"""The control law on its own, as a compiled step function (MODEL §5), for users who close
the loop on another simulator or on real robots.

``Controller(setup)`` takes gains, grasps, the nominal model and the desired motion from a
set-up scenario; :meth:`Controller.step` maps the measured object pose and velocity, the
robots' configurations, the estimate ϑ̂ and the measured internal force λ_I to the torques
and the estimate's rate, which the caller integrates. A controller keeps its own buffers
and the desired motion's integration state: use one per thread.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.closed_loop import ClosedLoopStructure
from coopctl.compiled import compile_functions
from coopctl.control_law import tracking
from coopctl.coupled import N_OBJECT
from coopctl.kernels import Kernel
from coopctl.setup import Setup


def controller_function(structure: ClosedLoopStructure) -> ca.Function:
    """(x_o, ẋ_o, q, ϑ̂, λ_I measured, [x_od; ẋ_od; ẍ_od], P) → τ, ϑ̂̇, U_a, U_b, e_o, r, κ:
    paper (13), (16)–(18) with the measured λ_I in U_b = λ_Id − K_f e_I + F."""
    law, n_o = structure.law, N_OBJECT
    x_o, xdot_o = ca.SX.sym("x_o", n_o), ca.SX.sym("xdot_o", n_o)
    q = ca.SX.sym("q", structure.team.dims.coordinates, structure.m)
    theta_hat = ca.SX.sym("theta_hat", len(structure.base.kept))
    lambda_I = ca.SX.sym("lambda_I", structure.n_lambda)
    desired = ca.SX.sym("desired", 3 * n_o)
    x_od, xdot_od, xddot_od = desired[0:n_o], desired[n_o:2 * n_o], desired[2 * n_o:]
    P_vec, P = structure.parameter_layout.symbols()
    kin = structure.kinematics(x_o, xdot_o, q)
    trk = tracking(x_o, xdot_o, x_od, xdot_od, xddot_od, P["K_o"])
    motion = law.motion(kin, trk, theta_hat, P["K_p"], P["gamma"])
    nominal = [P["robot_nominal"][:, i] for i in range(structure.m)]
    F, kappa = law.feedforward(kin, nominal, P["object_nominal"], motion, xddot_od)
    U_b = law.internal_force_input(P["lambda_Id"], P["K_f"], lambda_I - P["lambda_Id"], F)
    U = law.generalized_input(kin, motion.U_a, U_b)
    return ca.Function(
        "controller_step", [x_o, xdot_o, ca.vec(q), theta_hat, lambda_I, desired, P_vec],
        [ca.vertcat(*law.torques(kin, U)), motion.theta_hat_dot, motion.U_a, U_b,
         trk.e_o, trk.r, kappa],
        ["x_o", "xdot_o", "q", "theta_hat", "lambda_I", "desired", "P"],
        ["tau", "theta_hat_dot", "U_a", "U_b", "e_o", "r", "kappa"], {"cse": True})


@dataclass
class ControlOutput:
    tau: np.ndarray                # (m, 4): τ_l, τ_r, τ_1, τ_2 per robot
    theta_hat_dot: np.ndarray
    U_a: np.ndarray
    U_b: np.ndarray
    e_o: np.ndarray
    r: np.ndarray
    kappa: float


class Controller:
    """The control law as a compiled step function (see the module docstring)."""

    def __init__(self, setup: Setup):
        self.setup = setup
        self.scenario = setup.scenario
        structure = setup.structure
        self.step_function = Kernel(compile_functions(structure.stem("controller"),
                                                      [controller_function(structure)])["controller_step"])
        self.parameters = setup.parameters
        self.theta_hat0 = setup.theta_hat0
        self._t_desired = 0.0
        self._x_desired = np.array(self.scenario.desired.x0, dtype=float)

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x_od, ẋ_od, ẍ_od at t; x_od integrated on from the previous call."""
        x, v, a = self.scenario.desired.advance(self._t_desired, self._x_desired, t)
        self._t_desired, self._x_desired = t, x
        return x, v, a

    def step(self, t: float, x_o: Sequence[float], xdot_o: Sequence[float],
             q: np.ndarray, theta_hat: Sequence[float], lambda_I: Sequence[float]) -> ControlOutput:
        """Torques for the measured object pose and velocity, robot configurations ``q``
        (m × 5), estimate ϑ̂ and measured internal force λ_I."""
        x_od, xdot_od, xddot_od = self.desired(t)
        q = np.asarray(q, dtype=float).reshape(self.scenario.m, -1)
        out = self.step_function(x_o, xdot_o, q.ravel(), theta_hat, lambda_I,
                                 np.concatenate([x_od, xdot_od, xddot_od]), self.parameters)
        tau, theta_hat_dot, U_a, U_b, e_o, r, kappa = out
        return ControlOutput(tau=tau.reshape(self.scenario.m, -1), theta_hat_dot=theta_hat_dot,
                             U_a=U_a, U_b=U_b, e_o=e_o, r=r, kappa=float(kappa[0]))
