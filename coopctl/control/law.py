"""The cooperative adaptive control law, paper (13), (16)–(18), MODEL §5, as CasADi expressions.

    e_o = x_o − x_od,  ẋ_or = ẋ_od − K_o e_o,  ẍ_or = ẍ_od − K_o ė_o,  r = ė_o + K_o e_o
    Lᵀ U_a = −K_p r + 𝒴 ϑ̂,   U_a = (Lᵀ)⁺ (−K_p r + 𝒴 ϑ̂),  (Lᵀ)⁺ = J_eᵀ (J_oᵀ)⁺      (16)
    U_b = λ_Id − K_f e_I + F                                                      (17)
    ϑ̂̇ = −Γ 𝒴ᵀ r                                                                  (18)
    U = U_a + J_eᵀ W U_b,   τ_i = (B¹_i)⁻¹ u_i                                     (13)

with 𝒴 the coupled regressor over the coupled base set and the internal-force
feed-forward F of the κ setting (for a redundant robot U_a adds its null-space torque
u_ni = P_iᵀ (Y_i ϑ̂ + H̄_iᵀ ϑ̂_di − K_n P_i s_i) and 𝒴ᵀr becomes 𝒴ᵀ[r; s], MODEL §11): ``paper`` F = −κ ẍ_od, κ = λ_max(ℳ̂) ‖Ẑ (Lᵀ)⁺‖₂ (m = 2
only); ``off`` F = 0; ``model`` F = −Ẑ (U_a − Ĉ* ẋ_o − Ĝ* − D̂). Hatted quantities are the
nominal model's (MODEL §5). The non-adaptive baseline is Γ = 0.

:class:`ControlLaw` builds the expressions; the model plant (:mod:`coopctl.sim.closed_loop`)
closes the force loop exactly around them, and :class:`coopctl.control.controller.Controller`
compiles them into a step function that takes a measured λ_I, for users who drive another
simulator or a real robot.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

from coopctl.dynamics.chain import CoupledKinematics
from coopctl.dynamics.coupled import CoupledDynamics, ObjectSpaceModel
from coopctl.dynamics.regressor import RegressorTerms, coupled_regressor_products
from coopctl.dynamics.task import TaskSpace
from coopctl.model_format.identifiability import BaseParameters
from coopctl.symbolic.linalg import largest_eigenvalue, spectral_norm


@dataclass(frozen=True)
class Tracking:
    e_o: ca.SX
    e_o_dot: ca.SX
    xdot_or: ca.SX
    xddot_or: ca.SX
    r: ca.SX


def tracking(task: TaskSpace, x_o, xdot_o, x_od, xdot_od, xddot_od, K_o) -> Tracking:
    """The tracking of the desired pose x_od (the task space's) and velocity: e_o on the
    task's manifold, ẋ_or = ẋ_od − K_o e_o, ẍ_or = ẍ_od − K_o ė_o, r = ẋ_o − ẋ_or."""
    e_o, e_o_dot = task.error(x_o, x_od), task.error_rate(x_o, xdot_o, x_od, xdot_od)
    return Tracking(e_o=e_o, e_o_dot=e_o_dot, xdot_or=xdot_od - ca.mtimes(K_o, e_o),
                    xddot_or=xddot_od - ca.mtimes(K_o, e_o_dot),
                    r=xdot_o - xdot_od + ca.mtimes(K_o, e_o))


@dataclass(frozen=True)
class MotionControl:
    LT_U_a: ca.SX                          # Lᵀ U_a = −K_p r + 𝒴 ϑ̂
    U_a: ca.SX                             # (Lᵀ)⁺ Lᵀ U_a + the null-space torques, stacked
    theta_hat_dot: ca.SX                   # −Γ 𝒴ᵀ [r; s]
    null_torques: tuple[ca.SX | None, ...] # u_ni of each redundant robot


class ControlLaw:
    """MODEL §5 for one team, grasp geometry and coupled base set. The pieces that do not
    depend on how the robots' terms were computed (:meth:`theta_full`, :meth:`object_force`,
    :meth:`adaptation`, :meth:`internal_force_feedforward`) serve both the inlined
    expressions here and the closed loop's per-robot functions."""

    def __init__(self, base: BaseParameters, kappa: str, task: TaskSpace):
        self.base = base
        self.kappa_setting = kappa
        self.task = task

    def theta_full(self, theta_hat: ca.SX) -> ca.SX:
        """ϑ̂ over the coupled base set placed on the full set's kept columns (𝒴 over the
        base set is the full 𝒴's kept columns, so 𝒴ϑ̂ is the full 𝒴 times this)."""
        theta_full = ca.SX.zeros(len(self.base.full_names))
        for position, column in enumerate(self.base.kept):
            theta_full[column] = theta_hat[position]
        return theta_full

    @staticmethod
    def object_force(trk: Tracking, K_p: ca.SX, Y_theta: ca.SX) -> ca.SX:
        """Lᵀ U_a = −K_p r + 𝒴 ϑ̂ (16)."""
        return -ca.mtimes(K_p, trk.r) + Y_theta

    def adaptation(self, gamma: ca.SX, YT_r: ca.SX) -> ca.SX:
        """ϑ̂̇ = −Γ 𝒴ᵀ r (18), Γ = diag(``gamma``), from 𝒴ᵀr over the full set."""
        return -gamma * YT_r[list(self.base.kept)]

    @staticmethod
    def null_torque(terms: RegressorTerms, K_n: ca.SX) -> ca.SX | None:
        """u_n = Pᵀ (Y ϑ̂ + H̄ᵀϑ̂_d − K_n M̂¹ P s) of a redundant robot (MODEL §11); None for a square one."""
        return None if terms.null_force is None else terms.null_force - K_n * terms.null_damping

    def motion(self, kin: CoupledKinematics, trk: Tracking, theta_hat: ca.SX, K_p: ca.SX, gamma: ca.SX,
               secondary=None, K_n: ca.SX | None = None, null_inertias=None) -> MotionControl:
        """(16) and (18), every robot inlined; ``gamma`` is the diagonal of Γ; ``secondary``,
        ``null_inertias``: each redundant robot's (ζ̇_0, ζ̇_0') and nominal M̂¹, ``K_n`` the
        null-space gain [1/s]."""
        Y_theta, YT_r, terms = coupled_regressor_products(kin, trk.xdot_or, trk.xddot_or, self.theta_full(theta_hat),
                                                          trk.r, len(self.task.object_parameters), secondary,
                                                          null_inertias)
        LT_U_a = self.object_force(trk, K_p, Y_theta)
        null = tuple(self.null_torque(t, K_n) for t in terms)
        U_a = kin.LT_pinv_times(LT_U_a)
        if any(u is not None for u in null):
            sizes = [robot.J_ie.shape[1] for robot in kin.robots]
            U_a = ca.vertcat(*(U_a[sum(sizes[:i]):sum(sizes[:i + 1])] + (0 if u is None else u)
                               for i, u in enumerate(null)))
        return MotionControl(LT_U_a=LT_U_a, U_a=U_a, theta_hat_dot=self.adaptation(gamma, YT_r),
                             null_torques=null)

    @staticmethod
    def kappa(nominal: ObjectSpaceModel) -> ca.SX:
        """κ = λ_max(ℳ̂) ‖Ẑ (Lᵀ)⁺‖₂, exact (Jacobi), from the nominal model."""
        return largest_eigenvalue(nominal.inertia) * spectral_norm(nominal.internal_force_map())

    def internal_force_feedforward(self, nominal: ObjectSpaceModel | None, LT_U_a: ca.SX,
                                   xddot_od: ca.SX, n_lambda: int) -> tuple[ca.SX, ca.SX]:
        """(F, κ): the internal-force feed-forward of the κ setting, and κ (0 unless paper),
        from the nominal model (None for ``off``, which needs none)."""
        if self.kappa_setting == "off":
            return ca.SX.zeros(n_lambda), ca.SX(0)
        if self.kappa_setting == "paper":
            kappa = self.kappa(nominal)
            return -kappa * xddot_od, kappa
        predicted = nominal.object_acceleration(LT_U_a)
        return -nominal.internal_force_of_motion(predicted), ca.SX(0)

    def feedforward(self, kin: CoupledKinematics, robot_nominal: Sequence[ca.SX], object_nominal: ca.SX,
                    motion: MotionControl, xddot_od: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(F, κ) of :meth:`internal_force_feedforward` with the nominal model inlined (each
        robot's nominal standard parameters, no disturbance, the law's null-space torques)."""
        nominal = None
        if self.kappa_setting != "off":
            nominal = CoupledDynamics(kin, robot_nominal, object_nominal,
                                      [ca.SX.zeros(rob.dims.coordinates) for rob in kin.team.robots],
                                      motion.null_torques).model
        return self.internal_force_feedforward(nominal, motion.LT_U_a, xddot_od, kin.object.n_lambda)

    @staticmethod
    def internal_force_input(lambda_Id: ca.SX, K_f: ca.SX, e_I: ca.SX, F: ca.SX) -> ca.SX:
        """U_b = λ_Id − K_f e_I + F (17)."""
        return lambda_Id - ca.mtimes(K_f, e_I) + F

    @staticmethod
    def generalized_input(kin: CoupledKinematics, U_a: ca.SX, U_b: ca.SX) -> ca.SX:
        """U = U_a + J_eᵀ W U_b (13), robot by robot."""
        wrenches = kin.object.internal_wrenches(U_b)
        return U_a + ca.vertcat(*(ca.mtimes(r.J_ie.T, w) for r, w in zip(kin.robots, wrenches)))

    @staticmethod
    def torques(kin: CoupledKinematics, U: ca.SX) -> list[ca.SX]:
        """τ_i = (B¹_i)⁻¹ u_i: wheel torques τ_l, τ_r and joint torques τ_1, τ_2."""
        n = [rob.dims.quasi_velocities for rob in kin.team.robots]
        starts = [sum(n[:i]) for i in range(len(n))]
        return [ca.solve(rob.symbolic["B1"](q), U[a:a + k])
                for rob, q, a, k in zip(kin.team.robots, kin.qs, starts, n)]
