"""The coupled system of m robots holding one object (9)–(11), as CasADi SX (SPEC §3, §4).

Built from the generated kernels (their SX versions, inlined): for robots i = 1..m with
grasps g_i, ``L_i = J_ie⁻¹ J_io``, ``ζ̇_i = L_i ẋ_o``, ``L̇_i = J_ie⁻¹ (J̇_io − J̇_ie L_i)`` and

    ℳ = Σ L_iᵀ M¹_i L_i + M_o      𝒞 = Σ L_iᵀ (M¹_i L̇_i + C¹_i L_i) + C_o
    𝒢 = Σ L_iᵀ G¹_i + G_o          𝒟 = Σ L_iᵀ d¹_i,  d¹_i = H̄_iᵀ d_i
    M* = M + J_eᵀ (J_oᵀ)⁺ M_o J_o⁺ J_e,   C* ẋ_o = M L̇ ẋ_o + C ζ̇ + J_eᵀ (J_oᵀ)⁺ C_o ẋ_o
    G* = G + J_eᵀ (J_oᵀ)⁺ G_o,   Z = (Wᵀ J_e M*⁻¹ J_eᵀ W)⁻¹ Wᵀ J_e M*⁻¹

with M, C, G, D the stacked reduced robot quantities and ``(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹``.

Internal forces (SPEC §2): for two robots grasping on the object's long axis from either
side, W is SPEC §2's table (compression, shear, bending, vertical shear). For any other
grasp set, W has, for each robot i ≥ 2, four columns: the wrench robot i applies (force
x, y, z and moment about z, in the object's axes) balanced by robot 1,
``W_i = [−J_1o⁻ᵀ J_ioᵀ R̄; 0; …; R̄ (rows of robot i); …]``, R̄ = blockdiag(R_z(φ), 1): a basis
of null(J_oᵀ) of dimension 4(m − 1) that turns with the object.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from coopctl.identifiability import BaseParameters, find_base_parameters
from coopctl.kernels import RobotKernels
from coopctl.linalg import cholesky_solve, symmetric_triple_product

N_OBJECT = 4   # x_o = [x, y, z, φ]
N_QUASI = 4    # ζ̇_i


def spec_lever_arms(grasps: Sequence[np.ndarray]) -> tuple[float, float] | None:
    """(l_c1, l_c2) when the grasps are SPEC §2's: two robots on the object's long axis on
    either side of its centre; None otherwise."""
    if len(grasps) != 2:
        return None
    (a1, b1, *_), (a2, b2, *_) = grasps
    if b1 == 0.0 and b2 == 0.0 and a1 < 0.0 < a2:
        return -float(a1), float(a2)
    return None


def _blockdiag(blocks: Sequence[ca.SX]) -> ca.SX:
    return ca.diagcat(*blocks)


@dataclass
class CoupledKinematics:
    """Jacobians of the closed chain at (x_o, ẋ_o, q_1..q_m)."""

    rob: RobotKernels
    grasps: tuple[np.ndarray, ...]
    x_o: ca.SX
    xdot_o: ca.SX
    qs: tuple[ca.SX, ...]

    def __post_init__(self):
        k = self.rob.symbolic
        self.J_io = [k["J_io"](self.x_o, g) for g in self.grasps]
        self.J_io_dot = [k["J_io_dot"](self.x_o, self.xdot_o, g) for g in self.grasps]
        self.J_ie = [k["J_e"](q) for q in self.qs]
        self.J_ie_inv = [k["J_e_inv"](q) for q in self.qs]     # closed form, generated
        self.L = [ca.mtimes(Ji, J_o) for Ji, J_o in zip(self.J_ie_inv, self.J_io)]
        self.zeta_dot = [ca.mtimes(L, self.xdot_o) for L in self.L]
        self.J_ie_dot = [k["J_e_dot"](q, zd) for q, zd in zip(self.qs, self.zeta_dot)]
        self.H_bar = [k["H_bar"](q) for q in self.qs]

    @cached_property
    def L_dot(self) -> list[ca.SX]:
        """L̇_i = J_ie⁻¹ (J̇_io − J̇_ie L_i) as matrices (only 𝒞 itself needs them)."""
        return [ca.mtimes(Ji, J_o_dot - ca.mtimes(J_e_dot, L)) for Ji, J_o_dot, J_e_dot, L
                in zip(self.J_ie_inv, self.J_io_dot, self.J_ie_dot, self.L)]

    def L_dot_times(self, v: ca.SX, L_v: Sequence[ca.SX] | None = None) -> list[ca.SX]:
        """L̇_i v = J_ie⁻¹ (J̇_io v − J̇_ie (L_i v)) without forming L̇_i (``L_v``: the L_i v
        already at hand)."""
        L_v = L_v if L_v is not None else [ca.mtimes(L, v) for L in self.L]
        return [ca.mtimes(Ji, ca.mtimes(J_o_dot, v) - ca.mtimes(J_e_dot, Lv)) for Ji, J_o_dot, J_e_dot, Lv
                in zip(self.J_ie_inv, self.J_io_dot, self.J_ie_dot, L_v)]

    @cached_property
    def L_dot_xdot_o(self) -> list[ca.SX]:
        """L̇_i ẋ_o, the velocity-product part of ζ̈_i."""
        return self.L_dot_times(self.xdot_o, self.zeta_dot)

    @property
    def m(self) -> int:
        return len(self.qs)

    @cached_property
    def J_o(self) -> ca.SX:
        return ca.vertcat(*self.J_io)

    @cached_property
    def J_e(self) -> ca.SX:
        return _blockdiag(self.J_ie)

    @cached_property
    def J_oT_pinv(self) -> ca.SX:
        """(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹ (4m × 4)."""
        return cholesky_solve(ca.mtimes(self.J_o.T, self.J_o), self.J_o.T).T

    @cached_property
    def LT_pinv(self) -> ca.SX:
        """(Lᵀ)⁺ := J_eᵀ (J_oᵀ)⁺, the right inverse of Lᵀ of SPEC §5 (not Moore–Penrose)."""
        return ca.mtimes(self.J_e.T, self.J_oT_pinv)

    @cached_property
    def W(self) -> ca.SX:
        """Internal-force basis, J_oᵀ W = 0 (see the module docstring)."""
        lever = spec_lever_arms(self.grasps)
        if lever is not None:
            return self.rob.symbolic["W"](self.x_o, ca.DM(lever))
        c, s = ca.cos(self.x_o[3]), ca.sin(self.x_o[3])
        R = ca.SX.eye(4)
        R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
        columns = []
        for i in range(1, self.m):
            block = ca.SX.zeros(4 * self.m, 4)
            block[0:4, :] = -ca.solve(self.J_io[0].T, ca.mtimes(self.J_io[i].T, R))
            block[4 * i:4 * i + 4, :] = R
            columns.append(block)
        return ca.horzcat(*columns)


class CoupledDynamics:
    """ℳ, 𝒞, 𝒢, 𝒟, M*, C*ẋ_o, G*, Z for per-robot standard parameters π_i, object
    parameters p_o = [m_o, I_o] and disturbances d_i (q coordinates)."""

    def __init__(self, kin: CoupledKinematics, robot_parameters: Sequence[ca.SX], p_o: ca.SX,
                 disturbances: Sequence[ca.SX]):
        k = kin.rob.symbolic
        self.kin = kin
        self.M1 = [k["M1"](q, p) for q, p in zip(kin.qs, robot_parameters)]
        self.C1 = [k["C1"](q, zd, p) for q, zd, p in zip(kin.qs, kin.zeta_dot, robot_parameters)]
        self.G1 = [k["G1"](q, p) for q, p in zip(kin.qs, robot_parameters)]
        self.d1 = [ca.mtimes(H.T, d) for H, d in zip(kin.H_bar, disturbances)]
        self.M_o = k["M_o"](p_o)
        self.C_o = k["C_o"](kin.xdot_o, p_o)
        self.G_o = k["G_o"](p_o)

    # ---- object-space model (10) ---------------------------------------------------
    @cached_property
    def inertia(self) -> ca.SX:
        """ℳ = Σ L_iᵀ M¹_i L_i + M_o."""
        return sum((symmetric_triple_product(L, M) for L, M in zip(self.kin.L, self.M1)), self.M_o)

    def coriolis_matrix(self) -> ca.SX:
        """𝒞 = Σ L_iᵀ (M¹_i L̇_i + C¹_i L_i) + C_o."""
        return sum((ca.mtimes(L.T, ca.mtimes(M, Ld) + ca.mtimes(C, L))
                    for L, Ld, M, C in zip(self.kin.L, self.kin.L_dot, self.M1, self.C1)), self.C_o)

    @cached_property
    def robot_bias(self) -> list[ca.SX]:
        """M¹_i L̇_i ẋ_o + C¹_i ζ̇_i: the robots' velocity-product forces along the motion."""
        return [ca.mtimes(M, Ldx) + ca.mtimes(C, zd)
                for M, Ldx, C, zd in zip(self.M1, self.kin.L_dot_xdot_o, self.C1, self.kin.zeta_dot)]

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
        return sum((ca.mtimes(L.T, d) for L, d in zip(self.kin.L, self.d1)), ca.SX.zeros(N_OBJECT))

    def object_acceleration(self, LT_U: ca.SX) -> ca.SX:
        """ẍ_o from (10): ℳ ẍ_o = Lᵀ U − 𝒞 ẋ_o − 𝒢 − 𝒟."""
        rhs = LT_U - self.coriolis_force - self.gravity - self.disturbance
        return cholesky_solve(self.inertia, rhs)

    # ---- robot-space quantities of (11) --------------------------------------------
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
        """λ_I = Z (U − C* ẋ_o − G* − D) (11)."""
        return ca.mtimes(self.Z, U - self.C_star_xdot - self.G_star - self.D)

    # ---- the same through the robots' equations: no M*, no Z ---------------------------
    @cached_property
    def _sensor_map(self) -> ca.SX:
        """−(WᵀW)⁻¹ Wᵀ: gripper wrenches F_e → the internal force a sensor reads (SPEC §2)."""
        W = self.kin.W
        return -cholesky_solve(ca.mtimes(W.T, W), W.T)

    def internal_force_of_motion(self, xddot_o: ca.SX) -> ca.SX:
        """λ_I⁰ for the object acceleration ẍ_o that U_a produces (SPEC §5's corrected (24)):
        λ_I⁰ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ (M ζ̈ + C ζ̇ + G + D),  ζ̈_i = L_i ẍ_o + L̇_i ẋ_o.

        The robots' equations give the gripper wrenches F_e = J_e⁻ᵀ(Mζ̈ + Cζ̇ + G + D − U),
        and U_a = (Lᵀ)⁺(…) drops out because Wᵀ J_e⁻ᵀ (Lᵀ)⁺ = Wᵀ (J_oᵀ)⁺ = 0. Equal to
        Z(U_a − C*ẋ_o − G* − D) (tested) at a fraction of the cost: no 4m × 4m system."""
        wrenches = [ca.mtimes(Ji.T, ca.mtimes(M, ca.mtimes(L, xddot_o)) + b + G + d)
                    for Ji, M, L, b, G, d in zip(self.kin.J_ie_inv, self.M1, self.kin.L,
                                                 self.robot_bias, self.G1, self.d1)]
        return ca.mtimes(self._sensor_map, ca.vertcat(*wrenches))

    def internal_force_map(self) -> ca.SX:
        """Z (Lᵀ)⁺ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ M L ℳ⁻¹ (n_λ × 4): the internal force an object-space
        force (Lᵀ)⁺f causes; the (Lᵀ)⁺ part itself drops out as above."""
        inverse = cholesky_solve(self.inertia, ca.SX.eye(N_OBJECT))
        blocks = [ca.mtimes([Ji.T, M, L, inverse])
                  for Ji, M, L in zip(self.kin.J_ie_inv, self.M1, self.kin.L)]
        return ca.mtimes(self._sensor_map, ca.vertcat(*blocks))


def _regressor_blocks(kin: CoupledKinematics, xdot_or: ca.SX,
                      xddot_or: ca.SX) -> tuple[list[ca.SX], ca.SX]:
    """Y_i(q_i, ζ̇_i, L_i ẋ_or, L_i ẍ_or + L̇_i ẋ_or) per robot, and Y_o(ẍ_or)."""
    k = kin.rob.symbolic
    zeta_r = [ca.mtimes(L, xdot_or) for L in kin.L]
    zeta_r_dot = [ca.mtimes(L, xddot_or) + Ld
                  for L, Ld in zip(kin.L, kin.L_dot_times(xdot_or, zeta_r))]
    robots = [k["Y"](q, zd, zr, zrd)
              for q, zd, zr, zrd in zip(kin.qs, kin.zeta_dot, zeta_r, zeta_r_dot)]
    return robots, k["Y_o"](xddot_or)


def coupled_regressor(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX) -> ca.SX:
    """𝒴 over the full coupled parameter set [robot base parameters (shared by identical
    robots); m_o, I_o; biases d_1 … d_m (5 each, q coordinates)] (SPEC §4):
    𝒴 = Σ L_iᵀ Y_i(q_i, ζ̇_i, L_i ẋ_or, L_i ẍ_or + L̇_i ẋ_or) | Y_o(ẍ_or) | L_iᵀ H̄_iᵀ …"""
    robots, Y_o = _regressor_blocks(kin, xdot_or, xddot_or)
    shared = sum((ca.mtimes(L.T, Y) for L, Y in zip(kin.L, robots)),
                 ca.SX.zeros(N_OBJECT, len(kin.rob.base_names)))
    biases = [ca.mtimes(L.T, H.T) for L, H in zip(kin.L, kin.H_bar)]
    return ca.horzcat(shared, Y_o, *biases)


def coupled_regressor_products(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX,
                               theta: ca.SX, r: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(𝒴 ϑ, 𝒴ᵀ r) over the full coupled set without forming 𝒴: matrix–vector products
    robot by robot instead of 4 × n products of matrices.
    𝒴ϑ = Σ L_iᵀ (Y_i ϑ_r + H̄_iᵀ ϑ_di) + Y_o ϑ_o,  𝒴ᵀr = [Σ Y_iᵀ L_i r; Y_oᵀ r; H̄_i L_i r …]."""
    robots, Y_o = _regressor_blocks(kin, xdot_or, xddot_or)
    nb = len(kin.rob.base_names)
    theta_r, theta_o = theta[:nb], theta[nb:nb + 2]
    theta_d = [theta[nb + 2 + 5 * i:nb + 7 + 5 * i] for i in range(kin.m)]
    Y_theta = ca.mtimes(Y_o, theta_o)
    for L, Y, H, td in zip(kin.L, robots, kin.H_bar, theta_d):
        Y_theta += ca.mtimes(L.T, ca.mtimes(Y, theta_r) + ca.mtimes(H.T, td))
    L_r = [ca.mtimes(L, r) for L in kin.L]
    shared = sum((ca.mtimes(Y.T, Lr) for Y, Lr in zip(robots, L_r)), ca.SX.zeros(nb))
    YT_r = ca.vertcat(shared, ca.mtimes(Y_o.T, r), *(ca.mtimes(H, Lr) for H, Lr in zip(kin.H_bar, L_r)))
    return Y_theta, YT_r


def coupled_parameter_names(rob: RobotKernels, m: int) -> list[str]:
    """Names of the full coupled parameter set, in the column order of coupled_regressor."""
    return ([*rob.base_names, "object.m", "object.Izz"]
            + [f"d_{i + 1}.{c}" for i in range(m) for c in rob.manifest["coordinates"]])


def random_coupled_state(rob: RobotKernels, grasps: Sequence[np.ndarray],
                         rng: np.random.Generator) -> tuple[np.ndarray, list[np.ndarray]]:
    """A random object pose and robot configurations that close the chain (random headings;
    |sin θ| ≥ 0.3 for the paper's quasi-velocities, arms away from the J_e singularity)."""
    from coopctl.closure import grasp_configuration

    while True:
        pitch = 1.5 * np.pi + rng.uniform(-1.0, 1.0)
        height = rob.fk(np.array([0, 0, 0, 0, pitch]))[2] - grasps[0][2]
        x_o = np.array([*rng.uniform(-2, 2, 2), height, rng.uniform(-np.pi, np.pi)])
        qs = []
        for g in grasps:
            heading = rng.uniform(-np.pi, np.pi)
            if rob.quasi_velocities == "paper":
                heading = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, np.pi - 0.3)
            q = grasp_configuration(rob, rob.object.grasp_pose(x_o, g), heading, pitch)
            if q is None or abs(np.sin(q[4])) < 0.2:
                break
            qs.append(q)
        if len(qs) == len(grasps):
            return x_o, qs


def coupled_base_parameters(rob: RobotKernels, grasps: Sequence[np.ndarray],
                            samples: int = 40, seed: int = 20260102) -> BaseParameters:
    """The coupled base set of SPEC §4 for this grasp geometry: the full coupled parameter
    set reduced by the rank-revealing method of :mod:`coopctl.identifiability`, applied to
    𝒴 at random states that close the chain."""
    m = len(grasps)
    x_o, xdot_o, xdot_or, xddot_or = (ca.SX.sym(n, N_OBJECT) for n in ("x_o", "xd", "xdr", "xddr"))
    q = ca.SX.sym("q", 5 * m)
    kin = CoupledKinematics(rob, tuple(grasps), x_o, xdot_o,
                            tuple(q[5 * i:5 * i + 5] for i in range(m)))
    Y = ca.Function("coupled_regressor", [x_o, xdot_o, q, xdot_or, xddot_or],
                    [coupled_regressor(kin, xdot_or, xddot_or)])

    def sample(rng: np.random.Generator) -> np.ndarray:
        pose, qs = random_coupled_state(rob, grasps, rng)
        return np.array(Y(pose, *(rng.normal(size=N_OBJECT) for _ in range(1)),
                          np.concatenate(qs), *(rng.normal(size=N_OBJECT) for _ in range(2))))

    return find_base_parameters(sample, coupled_parameter_names(rob, m), samples, seed,
                                prefix="")
