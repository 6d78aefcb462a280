"""The coupled system of m robots holding one object, paper (10)–(11) (MODEL §3):

    ℳ = Σ L_iᵀ M¹_i L_i + M_o      𝒞 = Σ L_iᵀ (M¹_i L̇_i + C¹_i L_i) + C_o
    𝒢 = Σ L_iᵀ G¹_i + G_o          𝒟 = Σ L_iᵀ d¹_i,  d¹_i = H̄_iᵀ d_i
    M* = M + J_eᵀ (J_oᵀ)⁺ M_o J_o⁺ J_e,   C* ẋ_o = M L̇ ẋ_o + C ζ̇ + J_eᵀ (J_oᵀ)⁺ C_o ẋ_o
    G* = G + J_eᵀ (J_oᵀ)⁺ G_o,   Z = (Wᵀ J_e M*⁻¹ J_eᵀ W)⁻¹ Wᵀ J_e M*⁻¹

with M, C, G, D the stacked reduced robot quantities and ``(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹``.
Each robot's pieces (:class:`RobotDynamics` → :class:`RobotTerms`) are summed by
:class:`ObjectSpaceModel` wherever they were computed — inlined here, or in the closed
loop's per-robot functions; the dense matrices of paper (11) (M*, Z) remain for the tests
and for reference.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca

from coopctl.dynamics.chain import CoupledKinematics, GraspedRobot, _blockdiag
from coopctl.dynamics.grasps import ObjectGrasps
from coopctl.symbolic.linalg import cholesky_solve, symmetric_triple_product


@dataclass(frozen=True)
class RobotTerms:
    """Robot i's contributions to the object-space model (10) and to its gripper wrench, for
    given parameters. With h_i = C¹_i ζ̇_i (+ F¹_i ζ̇_i) + G¹_i + d¹_i and u_i the generalized force
    applied besides J_ieᵀ times a wrench (a redundant robot's null-space torque in the law's
    loop; all of B¹_i τ_i on the torque-driven plant; else 0), the wrench the object exerts on
    the gripper is

        F_ie = wrench_map ẍ_o + wrench_offset − Λ_i J_ie M¹_i⁻¹ J_ieᵀ f_i     (f_i the rest)
        wrench_map = Λ_i J_io,   wrench_offset = Λ_i (c_i + J_ie M¹_i⁻¹ (h_i − u_i)),
        Λ_i = (J_ie M¹_i⁻¹ J_ieᵀ)⁻¹,   inertia = J_ioᵀ wrench_map,   force = J_ioᵀ wrench_offset,

    (MODEL §11; for a square robot Λ_i = J_ie⁻ᵀ M¹_i J_ie⁻¹, so inertia = L_iᵀ M¹_i L_i and
    force = L_iᵀ u_i⁰ with u_i⁰ = M¹_i L̇_i ẋ_o + h_i − u_i, paper (10)), and a redundant robot's
    acceleration is ζ̈_i = accel_offset + accel_map ẍ_o."""

    inertia: ca.SX
    force: ca.SX
    wrench_map: ca.SX
    wrench_offset: ca.SX
    accel_map: ca.SX | None = None
    accel_offset: ca.SX | None = None


class RobotDynamics:
    """Robot i's reduced dynamics (5) along the chain for standard parameters p, a disturbance
    d (q coordinates) and the generalized force ``u`` applied besides J_ieᵀ times a wrench
    (:class:`RobotTerms`)."""

    def __init__(self, robot: GraspedRobot, p: ca.SX, d: ca.SX, u: ca.SX | None = None):
        self.robot, self.p, self.kernels = robot, p, robot.rob.symbolic
        self.M1 = self.kernels["M1"](robot.q, p)
        # h¹ (the bias forces, one kernel) is what the motion needs; C¹ and G¹ apart only the
        # dense quantities of paper (11)
        self.h1 = self.kernels["h1"](robot.q, robot.zeta_dot, p)
        self.d1 = ca.mtimes(robot.H_bar.T, d)
        self.u = u

    @cached_property
    def C1(self) -> ca.SX:
        return self.kernels["C1"](self.robot.q, self.robot.zeta_dot, self.p)

    @cached_property
    def G1(self) -> ca.SX:
        return self.kernels["G1"](self.robot.q, self.p)

    @cached_property
    def bias(self) -> ca.SX:
        """M¹_i L̇_i ẋ_o + C¹_i ζ̇_i (+ F¹_i ζ̇_i) of a square robot: h¹ − G¹ and the chain's rate."""
        return ca.mtimes(self.M1, self.robot.L_dot_xdot_o) + self.h1 - self.G1

    @cached_property
    def terms(self) -> RobotTerms:
        r = self.robot
        if not r.redundant:
            u0 = ca.mtimes(self.M1, r.L_dot_xdot_o) + self.h1 + self.d1
            if self.u is not None:
                u0 = u0 - self.u
            return RobotTerms(inertia=symmetric_triple_product(r.L, self.M1), force=ca.mtimes(r.L.T, u0),
                              wrench_map=ca.mtimes([r.J_ie_pinv.T, self.M1, r.L]),
                              wrench_offset=ca.mtimes(r.J_ie_pinv.T, u0))
        h = self.h1 + self.d1
        rest = h - self.u if self.u is not None else h
        Minv_JT, Minv_rest = (cholesky_solve(self.M1, X) for X in (r.J_ie.T, rest))
        Lam_inv = ca.mtimes(r.J_ie, Minv_JT)                                 # J M⁻¹ Jᵀ
        wrench_map = cholesky_solve(Lam_inv, r.J_io)
        wrench_offset = cholesky_solve(Lam_inv, r.constraint_bias + ca.mtimes(r.J_ie, Minv_rest))
        return RobotTerms(inertia=ca.mtimes(r.J_io.T, wrench_map), force=ca.mtimes(r.J_io.T, wrench_offset),
                          wrench_map=wrench_map, wrench_offset=wrench_offset,
                          accel_map=ca.mtimes(Minv_JT, wrench_map),
                          accel_offset=ca.mtimes(Minv_JT, wrench_offset) - Minv_rest)


class ObjectSpaceModel:
    """Paper (10) from the robots' terms (:class:`RobotTerms`), wherever they were computed:

        ℳ = Σ L_iᵀ M¹_i L_i + M_o,   𝒞 ẋ_o + 𝒢 + 𝒟 = Σ L_iᵀ u_i⁰ + C_o ẋ_o + G_o,

    and the internal force of a motion through the robots' equations (MODEL §5)."""

    def __init__(self, grasps: ObjectGrasps, terms: Sequence[RobotTerms], symbolic: Mapping[str, ca.Function],
                 xdot_o: ca.SX, p_o: ca.SX):
        """``symbolic``: a robot model's kernels (they hold the object's); ``p_o``: the object's
        parameters ([m_o, I_o] for ``planar4``)."""
        self.grasps = grasps
        self.terms = list(terms)
        self.M_o, self.C_o, self.G_o = grasps.task.object_dynamics(symbolic, grasps.x_o, xdot_o, p_o)
        self.C_o_xdot_o = ca.mtimes(self.C_o, xdot_o)

    @cached_property
    def inertia(self) -> ca.SX:
        """ℳ = Σ L_iᵀ M¹_i L_i + M_o."""
        return sum((t.inertia for t in self.terms), self.M_o)

    @cached_property
    def force(self) -> ca.SX:
        """𝒞 ẋ_o + 𝒢 + 𝒟."""
        return sum((t.force for t in self.terms), self.C_o_xdot_o + self.G_o)

    def object_acceleration(self, LT_U: ca.SX) -> ca.SX:
        """ẍ_o from paper (10): ℳ ẍ_o = Lᵀ U − 𝒞 ẋ_o − 𝒢 − 𝒟."""
        return cholesky_solve(self.inertia, LT_U - self.force)

    def internal_force_of_motion(self, xddot_o: ca.SX) -> ca.SX:
        """λ_I⁰ for the object acceleration ẍ_o that U_a produces (MODEL §5, the paper's (24)
        corrected): λ_I⁰ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ (M ζ̈ + C ζ̇ + G + D),  ζ̈_i = L_i ẍ_o + L̇_i ẋ_o.

        The robots' equations give the gripper wrenches F_e = J_e⁻ᵀ(Mζ̈ + Cζ̇ + G + D − U),
        and U_a = (Lᵀ)⁺(…) drops out because Wᵀ J_e⁻ᵀ (Lᵀ)⁺ = Wᵀ (J_oᵀ)⁺ = 0. Equal to
        Z(U_a − C*ẋ_o − G* − D) (tested) at a fraction of the cost: no 4m × 4m system."""
        return self.grasps.internal_force_coordinates(
            [ca.mtimes(t.wrench_map, xddot_o) + t.wrench_offset for t in self.terms])

    def internal_force_map(self) -> ca.SX:
        """Z (Lᵀ)⁺ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ M L ℳ⁻¹ (n_λ × 4): the internal force an object-space
        force (Lᵀ)⁺f causes; the (Lᵀ)⁺ part itself drops out as above."""
        inverse = cholesky_solve(self.inertia, ca.SX.eye(self.grasps.n))
        return self.grasps.internal_force_coordinates([ca.mtimes(t.wrench_map, inverse) for t in self.terms])


class CoupledDynamics:
    """ℳ, 𝒞, 𝒢, 𝒟, M*, C*ẋ_o, G*, Z for per-robot standard parameters π_i, object
    parameters p_o and disturbances d_i (q coordinates), every robot inlined; a redundant
    robot's null-space torque from ``null_torques``. The dense matrices of paper (11) and 𝒞
    are those of square robots."""

    def __init__(self, kin: CoupledKinematics, robot_parameters: Sequence[ca.SX], p_o: ca.SX,
                 disturbances: Sequence[ca.SX], null_torques: Sequence[ca.SX | None] | None = None):
        self.kin = kin
        null_torques = null_torques if null_torques is not None else [None] * kin.m
        self.robots = [RobotDynamics(r, p, d, u) for r, p, d, u in
                       zip(kin.robots, robot_parameters, disturbances, null_torques)]
        self.model = ObjectSpaceModel(kin.object, [r.terms for r in self.robots], kin.team.robots[0].symbolic,
                                      kin.xdot_o, p_o)
        self.M_o, self.C_o, self.G_o = self.model.M_o, self.model.C_o, self.model.G_o

    M1 = property(lambda self: [r.M1 for r in self.robots])
    C1 = property(lambda self: [r.C1 for r in self.robots])
    G1 = property(lambda self: [r.G1 for r in self.robots])
    d1 = property(lambda self: [r.d1 for r in self.robots])
    robot_bias = property(lambda self: [r.bias for r in self.robots])

    # ---- object-space model, paper (10) ------------------------------------------------
    @property
    def inertia(self) -> ca.SX:
        """ℳ = Σ L_iᵀ M¹_i L_i + M_o."""
        return self.model.inertia

    def coriolis_matrix(self) -> ca.SX:
        """𝒞 = Σ L_iᵀ (M¹_i L̇_i + C¹_i L_i) + C_o."""
        return sum((ca.mtimes(L.T, ca.mtimes(M, Ld) + ca.mtimes(C, L))
                    for L, Ld, M, C in zip(self.kin.L, self.kin.L_dot, self.M1, self.C1)), self.C_o)

    @cached_property
    def coriolis_force(self) -> ca.SX:
        """𝒞 ẋ_o, without forming 𝒞."""
        return sum((ca.mtimes(L.T, b) for L, b in zip(self.kin.L, self.robot_bias)),
                   ca.mtimes(self.C_o, self.kin.xdot_o))

    @cached_property
    def gravity(self) -> ca.SX:
        """𝒢 = Σ L_iᵀ G¹_i + G_o."""
        return sum((ca.mtimes(L.T, G) for L, G in zip(self.kin.L, self.G1)), self.G_o)

    @cached_property
    def disturbance(self) -> ca.SX:
        """𝒟 = Σ L_iᵀ d¹_i."""
        return sum((ca.mtimes(L.T, d) for L, d in zip(self.kin.L, self.d1)), ca.SX.zeros(self.kin.task.size))

    def object_acceleration(self, LT_U: ca.SX) -> ca.SX:
        """ẍ_o from paper (10): ℳ ẍ_o = Lᵀ U − 𝒞 ẋ_o − 𝒢 − 𝒟."""
        return self.model.object_acceleration(LT_U)

    # ---- robot-space quantities of paper (11), dense ----------------------------------
    @cached_property
    def M_star(self) -> ca.SX:
        P = self.kin.LT_pinv
        return _blockdiag(self.M1) + ca.mtimes([P, self.M_o, P.T])

    @cached_property
    def C_star_xdot(self) -> ca.SX:
        return ca.vertcat(*self.robot_bias) + ca.mtimes(self.kin.LT_pinv,
                                                       ca.mtimes(self.C_o, self.kin.xdot_o))

    @cached_property
    def G_star(self) -> ca.SX:
        return ca.vertcat(*self.G1) + ca.mtimes(self.kin.LT_pinv, self.G_o)

    @cached_property
    def D(self) -> ca.SX:
        return ca.vertcat(*self.d1)

    @cached_property
    def Z(self) -> ca.SX:
        """Z = (Wᵀ J_e M*⁻¹ J_eᵀ W)⁻¹ Wᵀ J_e M*⁻¹ (n_λ × 4m)."""
        JW = ca.mtimes(self.kin.J_e.T, self.kin.W)                   # J_eᵀ W
        Minv_JW = cholesky_solve(self.M_star, JW)                      # M*⁻¹ J_eᵀ W
        return cholesky_solve(ca.mtimes(JW.T, Minv_JW), Minv_JW.T)

    def internal_force(self, U: ca.SX) -> ca.SX:
        """λ_I = Z (U − C* ẋ_o − G* − D), paper (11)."""
        return ca.mtimes(self.Z, U - self.C_star_xdot - self.G_star - self.D)

    # ---- the same through the robots' equations: no M*, no Z ---------------------------
    def internal_force_of_motion(self, xddot_o: ca.SX) -> ca.SX:
        """λ_I⁰ for the object acceleration ẍ_o (see :meth:`ObjectSpaceModel.internal_force_of_motion`)."""
        return self.model.internal_force_of_motion(xddot_o)

    def internal_force_map(self) -> ca.SX:
        """Z (Lᵀ)⁺ (see :meth:`ObjectSpaceModel.internal_force_map`)."""
        return self.model.internal_force_map()
