"""The coupled system of m robots holding one object, paper (9)–(11), as CasADi SX (MODEL §3, §4).

Built from the generated kernels of each robot's own model (their SX versions, inlined), so
a team may mix robots of different geometry. For robots i = 1..m with grasps g_i,
``L_i = J_ie⁻¹ J_io``, ``ζ̇_i = L_i ẋ_o``, ``L̇_i = J_ie⁻¹ (J̇_io − J̇_ie L_i)`` and

    ℳ = Σ L_iᵀ M¹_i L_i + M_o      𝒞 = Σ L_iᵀ (M¹_i L̇_i + C¹_i L_i) + C_o
    𝒢 = Σ L_iᵀ G¹_i + G_o          𝒟 = Σ L_iᵀ d¹_i,  d¹_i = H̄_iᵀ d_i
    M* = M + J_eᵀ (J_oᵀ)⁺ M_o J_o⁺ J_e,   C* ẋ_o = M L̇ ẋ_o + C ζ̇ + J_eᵀ (J_oᵀ)⁺ C_o ẋ_o
    G* = G + J_eᵀ (J_oᵀ)⁺ G_o,   Z = (Wᵀ J_e M*⁻¹ J_eᵀ W)⁻¹ Wᵀ J_e M*⁻¹

with M, C, G, D the stacked reduced robot quantities and ``(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹``.

Internal forces (MODEL §2): for two robots grasping on the object's long axis from either
side, W is the table of MODEL §2 (compression, shear, bending, vertical shear). For any
other grasp set, W has, for each robot i ≥ 2, four columns: the wrench robot i applies
(force x, y, z and moment about z, in the object's axes) balanced by robot 1,
``W_i = [−J_1o⁻ᵀ J_ioᵀ R̄; 0; …; R̄ (rows of robot i); …]``, R̄ = blockdiag(R_z(φ), 1): a basis
of null(J_oᵀ) of dimension 4(m − 1) that turns with the object.

Parameters (MODEL §4): robots of one model share one set of base parameters (the paper's
identical robots); robots of different models have their own. The full coupled parameter
set is [the base parameters of each distinct model, in order of first appearance;
m_o, I_o; the biases d_1 … d_m (5 each, q coordinates)].
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from coopctl.kernels import Dimensions, RobotModel
from coopctl.linalg import cholesky_solve, symmetric_triple_product
from coopctl.model_format.identifiability import BaseParameters, find_base_parameters

N_OBJECT = 4   # x_o = [x, y, z, φ]; also the size of a gripper wrench [f_x, f_y, f_z, τ_β]


def spec_lever_arms(grasps: Sequence[np.ndarray]) -> tuple[float, float] | None:
    """(l_c1, l_c2) when the grasps are MODEL §2's: two robots on the object's long axis on
    either side of its centre; None otherwise."""
    if len(grasps) != 2:
        return None
    (a1, b1, *_), (a2, b2, *_) = grasps
    if b1 == 0.0 and b2 == 0.0 and a1 < 0.0 < a2:
        return -float(a1), float(a2)
    return None


@dataclass(frozen=True)
class Team:
    """The robot models of a team, per robot, and the distinct models among them."""

    robots: tuple[RobotModel, ...]

    @cached_property
    def models(self) -> tuple[RobotModel, ...]:
        """The distinct models, in order of first appearance."""
        seen: dict = {}
        for rob in self.robots:
            seen.setdefault(rob.directory, rob)
        return tuple(seen.values())

    @cached_property
    def group(self) -> tuple[int, ...]:
        """Per robot, the index of its model in :attr:`models`."""
        order = [rob.directory for rob in self.models]
        return tuple(order.index(rob.directory) for rob in self.robots)

    @property
    def m(self) -> int:
        return len(self.robots)

    @cached_property
    def dims(self) -> Dimensions:
        """The sizes every robot of the team shares (coordinates, quasi-velocities, standard
        parameters); the base parameters are each model's own."""
        first = self.robots[0].dims
        for rob in self.robots:
            if (rob.dims.coordinates, rob.dims.quasi_velocities, rob.dims.standard) != \
                    (first.coordinates, first.quasi_velocities, first.standard):
                raise ValueError(f"{rob.name} and {self.robots[0].name} are not of one family of robots")
        return first

    @cached_property
    def base_offsets(self) -> tuple[int, ...]:
        """Where each model's base parameters start in the full coupled parameter set."""
        offsets, total = [], 0
        for rob in self.models:
            offsets.append(total)
            total += rob.dims.base
        return (*offsets, total)

    def parameter_names(self) -> list[str]:
        """Names of the full coupled parameter set, in the column order of the regressor."""
        single = len(self.models) == 1
        names = [name if single else f"{rob.name}:{name}" for rob in self.models for name in rob.base_names]
        names += ["object.m", "object.Izz"]
        return names + [f"d_{i + 1}.{c}" for i, rob in enumerate(self.robots) for c in rob.coordinates]

    def full_parameters(self, standard: Sequence[np.ndarray], object_parameters: np.ndarray,
                        biases: Sequence[np.ndarray]) -> np.ndarray:
        """The full coupled parameter vector from per-robot standard parameters (each model's
        base parameters from its first robot's), the object's [m_o, I_o] and the biases."""
        first = {rob.directory: p for rob, p in zip(self.robots, standard)}
        base = [rob.to_base(first[rob.directory]) for rob in self.models]
        return np.concatenate([*base, object_parameters, *biases])


def _blockdiag(blocks: Sequence[ca.SX]) -> ca.SX:
    return ca.diagcat(*blocks)


@dataclass
class CoupledKinematics:
    """Jacobians of the closed chain at (x_o, ẋ_o, q_1..q_m)."""

    team: Team
    grasps: tuple[np.ndarray, ...]
    x_o: ca.SX
    xdot_o: ca.SX
    qs: tuple[ca.SX, ...]

    def __post_init__(self):
        obj = self.team.robots[0].symbolic            # the object's kernels, in every model
        k = [rob.symbolic for rob in self.team.robots]
        self.J_io = [obj["J_io"](self.x_o, g) for g in self.grasps]
        self.J_io_dot = [obj["J_io_dot"](self.x_o, self.xdot_o, g) for g in self.grasps]
        self.J_ie = [ki["J_e"](q) for ki, q in zip(k, self.qs)]
        self.J_ie_inv = [ki["J_e_inv"](q) for ki, q in zip(k, self.qs)]     # closed form, generated
        self.L = [ca.mtimes(Ji, J_o) for Ji, J_o in zip(self.J_ie_inv, self.J_io)]
        self.zeta_dot = [ca.mtimes(L, self.xdot_o) for L in self.L]
        self.J_ie_dot = [ki["J_e_dot"](q, zd) for ki, q, zd in zip(k, self.qs, self.zeta_dot)]
        self.H_bar = [ki["H_bar"](q) for ki, q in zip(k, self.qs)]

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
        """(Lᵀ)⁺ := J_eᵀ (J_oᵀ)⁺, the right inverse of Lᵀ of MODEL §5 (not Moore–Penrose)."""
        return ca.mtimes(self.J_e.T, self.J_oT_pinv)

    @cached_property
    def W(self) -> ca.SX:
        """Internal-force basis, J_oᵀ W = 0 (see the module docstring)."""
        lever = spec_lever_arms(self.grasps)
        if lever is not None:
            return self.team.robots[0].symbolic["W"](self.x_o, ca.DM(lever))
        c, s = ca.cos(self.x_o[3]), ca.sin(self.x_o[3])
        R = ca.SX.eye(N_OBJECT)
        R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
        columns = []
        for i in range(1, self.m):
            block = ca.SX.zeros(N_OBJECT * self.m, N_OBJECT)
            block[0:N_OBJECT, :] = -ca.solve(self.J_io[0].T, ca.mtimes(self.J_io[i].T, R))
            block[N_OBJECT * i:N_OBJECT * (i + 1), :] = R
            columns.append(block)
        return ca.horzcat(*columns)


class CoupledDynamics:
    """ℳ, 𝒞, 𝒢, 𝒟, M*, C*ẋ_o, G*, Z for per-robot standard parameters π_i, object
    parameters p_o = [m_o, I_o] and disturbances d_i (q coordinates)."""

    def __init__(self, kin: CoupledKinematics, robot_parameters: Sequence[ca.SX], p_o: ca.SX,
                 disturbances: Sequence[ca.SX]):
        k = [rob.symbolic for rob in kin.team.robots]
        obj = k[0]
        self.kin = kin
        self.M1 = [ki["M1"](q, p) for ki, q, p in zip(k, kin.qs, robot_parameters)]
        self.C1 = [ki["C1"](q, zd, p) for ki, q, zd, p in zip(k, kin.qs, kin.zeta_dot, robot_parameters)]
        self.G1 = [ki["G1"](q, p) for ki, q, p in zip(k, kin.qs, robot_parameters)]
        self.d1 = [ca.mtimes(H.T, d) for H, d in zip(kin.H_bar, disturbances)]
        self.M_o = obj["M_o"](p_o)
        self.C_o = obj["C_o"](kin.xdot_o, p_o)
        self.G_o = obj["G_o"](p_o)

    # ---- object-space model, paper (10) ------------------------------------------------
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
        """ẍ_o from paper (10): ℳ ẍ_o = Lᵀ U − 𝒞 ẋ_o − 𝒢 − 𝒟."""
        rhs = LT_U - self.coriolis_force - self.gravity - self.disturbance
        return cholesky_solve(self.inertia, rhs)

    # ---- robot-space quantities of paper (11) ------------------------------------------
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
    @cached_property
    def _sensor_map(self) -> ca.SX:
        """−(WᵀW)⁻¹ Wᵀ: gripper wrenches F_e → the internal force a sensor reads (MODEL §2)."""
        W = self.kin.W
        return -cholesky_solve(ca.mtimes(W.T, W), W.T)

    def internal_force_of_motion(self, xddot_o: ca.SX) -> ca.SX:
        """λ_I⁰ for the object acceleration ẍ_o that U_a produces (MODEL §5, the paper's (24)
        corrected): λ_I⁰ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ (M ζ̈ + C ζ̇ + G + D),  ζ̈_i = L_i ẍ_o + L̇_i ẋ_o.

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
    zeta_r = [ca.mtimes(L, xdot_or) for L in kin.L]
    zeta_r_dot = [ca.mtimes(L, xddot_or) + Ld
                  for L, Ld in zip(kin.L, kin.L_dot_times(xdot_or, zeta_r))]
    robots = [rob.symbolic["Y"](q, zd, zr, zrd)
              for rob, q, zd, zr, zrd in zip(kin.team.robots, kin.qs, kin.zeta_dot, zeta_r, zeta_r_dot)]
    return robots, kin.team.robots[0].symbolic["Y_o"](xddot_or)


def coupled_regressor(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX) -> ca.SX:
    """𝒴 over the full coupled parameter set (see the module docstring, MODEL §4):
    𝒴 = [Σ_{i of model k} L_iᵀ Y_i(q_i, ζ̇_i, L_i ẋ_or, L_i ẍ_or + L̇_i ẋ_or) per model k | Y_o(ẍ_or) | L_iᵀ H̄_iᵀ …]."""
    team = kin.team
    robots, Y_o = _regressor_blocks(kin, xdot_or, xddot_or)
    per_model = [ca.SX.zeros(N_OBJECT, rob.dims.base) for rob in team.models]
    for group, L, Y in zip(team.group, kin.L, robots):
        per_model[group] = per_model[group] + ca.mtimes(L.T, Y)
    biases = [ca.mtimes(L.T, H.T) for L, H in zip(kin.L, kin.H_bar)]
    return ca.horzcat(*per_model, Y_o, *biases)


def coupled_regressor_products(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX,
                               theta: ca.SX, r: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(𝒴 ϑ, 𝒴ᵀ r) over the full coupled set without forming 𝒴: matrix–vector products
    robot by robot instead of 4 × n products of matrices.
    𝒴ϑ = Σ L_iᵀ (Y_i ϑ_k(i) + H̄_iᵀ ϑ_di) + Y_o ϑ_o,  𝒴ᵀr = [Σ_{i of k} Y_iᵀ L_i r per k; Y_oᵀ r; H̄_i L_i r …]."""
    team = kin.team
    robots, Y_o = _regressor_blocks(kin, xdot_or, xddot_or)
    offsets = team.base_offsets
    n_base = offsets[-1]
    theta_models = [theta[offsets[k]:offsets[k + 1]] for k in range(len(team.models))]
    theta_o = theta[n_base:n_base + 2]
    widths = [rob.dims.coordinates for rob in team.robots]
    starts = np.cumsum([n_base + 2, *widths])
    theta_d = [theta[int(a):int(b)] for a, b in zip(starts[:-1], starts[1:])]
    Y_theta = ca.mtimes(Y_o, theta_o)
    for group, L, Y, H, td in zip(team.group, kin.L, robots, kin.H_bar, theta_d):
        Y_theta += ca.mtimes(L.T, ca.mtimes(Y, theta_models[group]) + ca.mtimes(H.T, td))
    L_r = [ca.mtimes(L, r) for L in kin.L]
    shared = [ca.SX.zeros(rob.dims.base) for rob in team.models]
    for group, Y, Lr in zip(team.group, robots, L_r):
        shared[group] = shared[group] + ca.mtimes(Y.T, Lr)
    YT_r = ca.vertcat(*shared, ca.mtimes(Y_o.T, r), *(ca.mtimes(H, Lr) for H, Lr in zip(kin.H_bar, L_r)))
    return Y_theta, YT_r


def random_coupled_state(team: Team, grasps: Sequence[np.ndarray],
                         rng: np.random.Generator) -> tuple[np.ndarray, list[np.ndarray]]:
    """A random object pose and robot configurations that close the chain (random headings;
    |sin θ| ≥ 0.3 for the paper's quasi-velocities, arms away from the J_e singularity)."""
    from coopctl.closure import grasp_configuration

    first = team.robots[0]
    while True:
        pitch = 1.5 * np.pi + rng.uniform(-1.0, 1.0)
        height = first.fk(np.array([0, 0, 0, 0, pitch]))[2] - grasps[0][2]
        x_o = np.array([*rng.uniform(-2, 2, 2), height, rng.uniform(-np.pi, np.pi)])
        qs = []
        for rob, g in zip(team.robots, grasps):
            heading = rng.uniform(-np.pi, np.pi)
            if rob.quasi_velocities == "paper":
                heading = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, np.pi - 0.3)
            q = grasp_configuration(rob, first.object.grasp_pose(x_o, g), heading, pitch)
            if q is None or abs(np.sin(q[4])) < 0.2:
                break
            qs.append(q)
        if len(qs) == len(grasps):
            return x_o, qs


def coupled_base_parameters(team: Team, grasps: Sequence[np.ndarray],
                            samples: int = 40, seed: int = 20260102) -> BaseParameters:
    """The coupled base set of MODEL §4 for this team and grasp geometry: the full coupled
    parameter set reduced by the rank-revealing method of
    :mod:`coopctl.model_format.identifiability`, applied to 𝒴 at random states that close
    the chain."""
    x_o, xdot_o, xdot_or, xddot_or = (ca.SX.sym(n, N_OBJECT) for n in ("x_o", "xd", "xdr", "xddr"))
    qs = tuple(ca.SX.sym(f"q{i}", rob.dims.coordinates) for i, rob in enumerate(team.robots))
    kin = CoupledKinematics(team, tuple(grasps), x_o, xdot_o, qs)
    Y = ca.Function("coupled_regressor", [x_o, xdot_o, ca.vertcat(*qs), xdot_or, xddot_or],
                    [coupled_regressor(kin, xdot_or, xddot_or)])

    def sample(rng: np.random.Generator) -> np.ndarray:
        pose, q = random_coupled_state(team, grasps, rng)
        return np.array(Y(pose, rng.normal(size=N_OBJECT), np.concatenate(q),
                          rng.normal(size=N_OBJECT), rng.normal(size=N_OBJECT)))

    return find_base_parameters(sample, team.parameter_names(), samples, seed, prefix="")
