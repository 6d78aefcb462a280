"""The cooperative adaptive controller (13), (16)–(18), SPEC §5, as CasADi expressions.

    e_o = x_o − x_od,  ẋ_or = ẋ_od − K_o e_o,  ẍ_or = ẍ_od − K_o ė_o,  r = ė_o + K_o e_o
    Lᵀ U_a = −K_p r + 𝒴 ϑ̂,   U_a = (Lᵀ)⁺ (−K_p r + 𝒴 ϑ̂),  (Lᵀ)⁺ = J_eᵀ (J_oᵀ)⁺      (16)
    U_b = λ_Id − K_f e_I + F                                                      (17)
    ϑ̂̇ = −Γ 𝒴ᵀ r                                                                  (18)
    U = U_a + J_eᵀ W U_b,   τ_i = (B¹_i)⁻¹ u_i                                     (13)

with 𝒴 the coupled regressor over the coupled base set and the internal-force
feed-forward F of the κ setting: ``paper`` F = −κ ẍ_od, κ = λ_max(ℳ̂) ‖Ẑ (Lᵀ)⁺‖₂ (m = 2
only); ``off`` F = 0; ``model`` F = −Ẑ (U_a − Ĉ* ẋ_o − Ĝ* − D̂). Hatted quantities are the
nominal model's (SPEC §5). The non-adaptive baseline is Γ = 0.

:class:`ControlLaw` builds the expressions; the simulation closes the force loop exactly
around them, and :class:`Controller` compiles them into a step function that takes a
measured λ_I, for users who drive another simulator or a real robot.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.coupled import CoupledDynamics, CoupledKinematics, coupled_regressor_products
from coopctl.identifiability import BaseParameters
from coopctl.linalg import largest_eigenvalue, spectral_norm


@dataclass(frozen=True)
class Tracking:
    e_o: ca.SX
    e_o_dot: ca.SX
    xdot_or: ca.SX
    xddot_or: ca.SX
    r: ca.SX


def tracking(x_o, xdot_o, x_od, xdot_od, xddot_od, K_o) -> Tracking:
    e_o, e_o_dot = x_o - x_od, xdot_o - xdot_od
    return Tracking(e_o=e_o, e_o_dot=e_o_dot, xdot_or=xdot_od - ca.mtimes(K_o, e_o),
                    xddot_or=xddot_od - ca.mtimes(K_o, e_o_dot),
                    r=e_o_dot + ca.mtimes(K_o, e_o))


@dataclass(frozen=True)
class MotionControl:
    LT_U_a: ca.SX             # Lᵀ U_a = −K_p r + 𝒴 ϑ̂
    U_a: ca.SX                # (Lᵀ)⁺ Lᵀ U_a (4m)
    theta_hat_dot: ca.SX      # −Γ 𝒴ᵀ r


class ControlLaw:
    """SPEC §5 for one grasp geometry and coupled base set."""

    def __init__(self, base: BaseParameters, kappa: str):
        self.base = base
        self.kappa_setting = kappa

    def motion(self, kin: CoupledKinematics, trk: Tracking, theta_hat: ca.SX, K_p: ca.SX,
               gamma: ca.SX) -> MotionControl:
        """(16) and (18); ``gamma`` is the diagonal of Γ. 𝒴 over the coupled base set is the
        full 𝒴's kept columns, so 𝒴ϑ̂ is the full 𝒴 times ϑ̂ placed on those columns."""
        n_full = len(self.base.full_names)
        theta_full = ca.SX.zeros(n_full)
        for position, column in enumerate(self.base.kept):
            theta_full[column] = theta_hat[position]
        Y_theta, YT_r = coupled_regressor_products(kin, trk.xdot_or, trk.xddot_or, theta_full, trk.r)
        LT_U_a = -ca.mtimes(K_p, trk.r) + Y_theta
        return MotionControl(LT_U_a=LT_U_a, U_a=ca.mtimes(kin.LT_pinv, LT_U_a),
                             theta_hat_dot=-gamma * YT_r[list(self.base.kept)])

    def kappa(self, kin: CoupledKinematics, nominal: CoupledDynamics) -> ca.SX:
        """κ = λ_max(ℳ̂) ‖Ẑ (Lᵀ)⁺‖₂, exact (Jacobi), from the nominal model."""
        return largest_eigenvalue(nominal.inertia) * spectral_norm(nominal.internal_force_map())

    def feedforward(self, kin: CoupledKinematics, robot_nominal: ca.SX, object_nominal: ca.SX,
                    motion: MotionControl, xddot_od: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(F, κ): the internal-force feed-forward of the κ setting, and κ (0 unless paper),
        from the nominal model (nominal inertials, no disturbance)."""
        n_lambda = kin.W.shape[1]
        if self.kappa_setting == "off":
            return ca.SX.zeros(n_lambda), ca.SX(0)
        nominal = CoupledDynamics(kin, [robot_nominal] * kin.m, object_nominal,
                                  [ca.SX.zeros(5)] * kin.m)
        if self.kappa_setting == "paper":
            kappa = self.kappa(kin, nominal)
            return -kappa * xddot_od, kappa
        predicted = nominal.object_acceleration(motion.LT_U_a)
        return -nominal.internal_force_of_motion(predicted), ca.SX(0)

    @staticmethod
    def internal_force_input(lambda_Id: ca.SX, K_f: ca.SX, e_I: ca.SX, F: ca.SX) -> ca.SX:
        """U_b = λ_Id − K_f e_I + F (17)."""
        return lambda_Id - ca.mtimes(K_f, e_I) + F

    @staticmethod
    def generalized_input(kin: CoupledKinematics, U_a: ca.SX, U_b: ca.SX) -> ca.SX:
        """U = U_a + J_eᵀ W U_b (13)."""
        return U_a + ca.mtimes(kin.J_e.T, ca.mtimes(kin.W, U_b))

    @staticmethod
    def torques(kin: CoupledKinematics, U: ca.SX) -> list[ca.SX]:
        """τ_i = (B¹_i)⁻¹ u_i: wheel torques τ_l, τ_r and joint torques τ_1, τ_2."""
        B1 = kin.rob.symbolic["B1"]
        return [ca.solve(B1(q), U[4 * i:4 * i + 4]) for i, q in enumerate(kin.qs)]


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
    """The control law as a compiled step function, for users who close the loop elsewhere.

    ``Controller(scenario)`` takes gains, grasps, the nominal model and the desired motion
    from a scenario (see the README's example); :meth:`step` maps the measured state and
    λ_I to the torques and the estimate's rate, which the caller integrates."""

    def __init__(self, scenario):
        from coopctl.simulate import closed_loop_structure

        self.scenario = scenario
        self.structure = closed_loop_structure(scenario)
        self.step_function = self.structure.controller_kernel()
        self.parameters = self.structure.parameters(scenario)
        self.theta_hat0 = self.structure.theta_hat0(scenario)
        self._t_desired = 0.0
        self._x_desired = np.array(scenario.desired.x0, dtype=float)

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
        q = np.asarray(q, dtype=float).reshape(self.scenario.m, 5)
        out = self.step_function(x_o, xdot_o, q.ravel(), theta_hat, lambda_I,
                                 np.concatenate([x_od, xdot_od, xddot_od]), self.parameters)
        tau, theta_hat_dot, U_a, U_b, e_o, r, kappa = out
        return ControlOutput(tau=tau.reshape(self.scenario.m, 4), theta_hat_dot=theta_hat_dot,
                             U_a=U_a, U_b=U_b, e_o=e_o, r=r, kappa=float(kappa[0]))
