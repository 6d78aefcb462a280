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

Everything is built robot by robot, so that its cost is linear in m: each robot's pieces
(:class:`GraspedRobot`, :class:`RobotDynamics` → :class:`RobotTerms`,
:func:`robot_regressor_terms`) and the object's side applied block by block
(:class:`ObjectGrasps`: (J_oᵀ)⁺ f, W λ and the coordinates of a wrench in W with 4×4
systems); the sums (:class:`ObjectSpaceModel`, :func:`regressor_products`) take the robots'
pieces wherever they were computed — inlined here, or in the closed loop's per-robot
functions (:mod:`coopctl.robot_functions`). The dense matrices of paper (11) (J_e, W, M*,
Z) remain for the tests and for reference.

Parameters (MODEL §4): robots of one model share one set of base parameters (the paper's
identical robots); robots of different models have their own. The full coupled parameter
set is [the base parameters of each distinct model, in order of first appearance;
m_o, I_o; the biases d_1 … d_m (5 each, q coordinates)].
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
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


def _object_rotation(phi: ca.SX) -> ca.SX:
    """R̄ = blockdiag(R_z(φ), 1): the object's axes, for wrenches [f_x, f_y, f_z, τ_β]."""
    c, s = ca.cos(phi), ca.sin(phi)
    R = ca.SX.eye(N_OBJECT)
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
    return R


class ObjectGrasps:
    """The object's side of the closed chain at x_o: the grasp Jacobians J_io (MODEL §2),
    J_oᵀJ_o = Σ J_ioᵀJ_io, the minimum-norm distribution (J_oᵀ)⁺ and the internal-force
    basis W (see the module docstring), each applied robot by robot, so that the cost is
    linear in the number of robots; the dense 4m-row matrices only on request (tests,
    paper (11))."""

    def __init__(self, obj: Mapping[str, ca.Function], x_o: ca.SX, grasps: Sequence[np.ndarray]):
        self.x_o = x_o
        self.grasps = tuple(grasps)
        self.m = len(self.grasps)
        self.n_lambda = N_OBJECT * (self.m - 1)
        self.lever = spec_lever_arms(self.grasps)
        self._obj = obj
        self.J_io = [obj["J_io"](x_o, g) for g in self.grasps]

    @cached_property
    def gram(self) -> ca.SX:
        """J_oᵀ J_o = Σ J_ioᵀ J_io (4×4, symmetric positive definite)."""
        identity = ca.SX.eye(N_OBJECT)
        return sum((symmetric_triple_product(J, identity) for J in self.J_io), ca.SX.zeros(N_OBJECT, N_OBJECT))

    def distribution(self, f: ca.SX) -> list[ca.SX]:
        """The blocks J_io (J_oᵀJ_o)⁻¹ f of (J_oᵀ)⁺ f: the minimum-norm gripper wrenches
        that exert the object-space force f."""
        a = cholesky_solve(self.gram, f)
        return [ca.mtimes(J, a) for J in self.J_io]

    @cached_property
    def J_o(self) -> ca.SX:
        return ca.vertcat(*self.J_io)

    @cached_property
    def J_oT_pinv(self) -> ca.SX:
        """(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹ (4m × 4)."""
        return cholesky_solve(self.gram, self.J_o.T).T

    @cached_property
    def _rotation(self) -> ca.SX:
        return _object_rotation(self.x_o[3])

    @cached_property
    def W(self) -> ca.SX:
        """Internal-force basis, J_oᵀ W = 0 (see the module docstring), as a dense matrix."""
        if self.lever is not None:
            return self._obj["W"](self.x_o, ca.DM(self.lever))
        R = self._rotation
        columns = []
        for i in range(1, self.m):
            block = ca.SX.zeros(N_OBJECT * self.m, N_OBJECT)
            block[0:N_OBJECT, :] = -ca.solve(self.J_io[0].T, ca.mtimes(self.J_io[i].T, R))
            block[N_OBJECT * i:N_OBJECT * (i + 1), :] = R
            columns.append(block)
        return ca.horzcat(*columns)

    def internal_wrenches(self, lam: ca.SX) -> list[ca.SX]:
        """The blocks (W λ)_i of the gripper wrenches of internal force λ: for the general
        basis R̄ λ_i for robot i ≥ 2, and −J_1o⁻ᵀ Σ_i J_ioᵀ R̄ λ_i for robot 1."""
        if self.lever is not None:
            Wl = ca.mtimes(self.W, lam)
            return [Wl[N_OBJECT * i:N_OBJECT * (i + 1), :] for i in range(self.m)]
        R = self._rotation
        others = [ca.mtimes(R, lam[N_OBJECT * (i - 1):N_OBJECT * i, :]) for i in range(1, self.m)]
        moment = sum((ca.mtimes(J.T, w) for J, w in zip(self.J_io[1:], others)), 0)
        return [-ca.solve(self.J_io[0].T, moment), *others]

    def internal_force_coordinates(self, wrenches: Sequence[ca.SX]) -> ca.SX:
        """λ = −(WᵀW)⁻¹ Wᵀ F_e: the internal force a force sensor reads from the gripper
        wrenches F_e (blocks, each 4 × k) (MODEL §2). For the general basis without forming
        W: Wλ = −(F_e − J_o (J_oᵀJ_o)⁻¹ J_oᵀ F_e) (W spans null(J_oᵀ), the orthogonal
        complement of the range of J_o) and its block of robot i ≥ 2 is R̄ λ_i, so
        λ_i = −R̄ᵀ (F_ie − J_io (J_oᵀJ_o)⁻¹ Σ_j J_joᵀ F_je): one 4×4 system for any m."""
        if self.lever is not None:
            W = self.W
            return -cholesky_solve(ca.mtimes(W.T, W), ca.mtimes(W.T, ca.vertcat(*wrenches)))
        moment = sum((ca.mtimes(J.T, F) for J, F in zip(self.J_io, wrenches)), 0)
        w = cholesky_solve(self.gram, moment)
        R = self._rotation
        return ca.vertcat(*(-ca.mtimes(R.T, F - ca.mtimes(J, w))
                            for J, F in zip(self.J_io[1:], wrenches[1:])))


class GraspedRobot:
    """Robot i of the closed chain, its gripper held at its grasp: paper (9),
    L_i = J_ie⁻¹ J_io, ζ̇_i = L_i ẋ_o, L̇_i = J_ie⁻¹ (J̇_io − J̇_ie L_i), from its own model's
    kernels."""

    def __init__(self, rob: RobotModel, q: ca.SX, xdot_o: ca.SX, J_io: ca.SX, J_io_dot: ca.SX):
        k = rob.symbolic
        self.rob, self.q, self.xdot_o = rob, q, xdot_o
        self.J_io, self.J_io_dot = J_io, J_io_dot
        self.J_ie = k["J_e"](q)
        self.J_ie_inv = k["J_e_inv"](q)                         # closed form, generated
        self.L = ca.mtimes(self.J_ie_inv, J_io)
        self.zeta_dot = ca.mtimes(self.L, xdot_o)
        self.J_ie_dot = k["J_e_dot"](q, self.zeta_dot)
        self.H_bar = k["H_bar"](q)

    @classmethod
    def at(cls, rob: RobotModel, q: ca.SX, x_o: ca.SX, xdot_o: ca.SX, grasp: ca.SX) -> GraspedRobot:
        """The robot with the grasp Jacobians computed from the object's pose and its grasp."""
        k = rob.symbolic
        return cls(rob, q, xdot_o, k["J_io"](x_o, grasp), k["J_io_dot"](x_o, xdot_o, grasp))

    @cached_property
    def L_dot(self) -> ca.SX:
        """L̇_i as a matrix (only 𝒞 itself needs it)."""
        return ca.mtimes(self.J_ie_inv, self.J_io_dot - ca.mtimes(self.J_ie_dot, self.L))

    def L_dot_times(self, v: ca.SX, L_v: ca.SX | None = None) -> ca.SX:
        """L̇_i v = J_ie⁻¹ (J̇_io v − J̇_ie (L_i v)) without forming L̇_i (``L_v``: L_i v, if
        at hand)."""
        L_v = L_v if L_v is not None else ca.mtimes(self.L, v)
        return ca.mtimes(self.J_ie_inv, ca.mtimes(self.J_io_dot, v) - ca.mtimes(self.J_ie_dot, L_v))

    @cached_property
    def L_dot_xdot_o(self) -> ca.SX:
        """L̇_i ẋ_o, the velocity-product part of ζ̈_i."""
        return self.L_dot_times(self.xdot_o, self.zeta_dot)

    @cached_property
    def q_dot(self) -> ca.SX:
        """q̇_i = H̄_i ζ̇_i."""
        return ca.mtimes(self.H_bar, self.zeta_dot)

    @cached_property
    def torque_map(self) -> ca.SX:
        """(B¹_i)⁻¹ J_ieᵀ: the wheel and joint torques τ_i that exert the gripper wrench f_i,
        τ_i = (B¹_i)⁻¹ J_ieᵀ f_i (paper (13))."""
        return ca.solve(self.rob.symbolic["B1"](self.q), self.J_ie.T)


@dataclass
class CoupledKinematics:
    """Jacobians of the closed chain at (x_o, ẋ_o, q_1..q_m): the object's side
    (:class:`ObjectGrasps`) and each robot's (:class:`GraspedRobot`)."""

    team: Team
    grasps: tuple[np.ndarray, ...]
    x_o: ca.SX
    xdot_o: ca.SX
    qs: tuple[ca.SX, ...]

    def __post_init__(self):
        obj = self.team.robots[0].symbolic            # the object's kernels, in every model
        self.object = ObjectGrasps(obj, self.x_o, self.grasps)
        self.robots = [GraspedRobot(rob, q, self.xdot_o, J, obj["J_io_dot"](self.x_o, self.xdot_o, g))
                       for rob, q, J, g in zip(self.team.robots, self.qs, self.object.J_io, self.grasps)]

    @property
    def m(self) -> int:
        return len(self.qs)

    # per robot, as lists
    J_io = property(lambda self: self.object.J_io)
    J_io_dot = property(lambda self: [r.J_io_dot for r in self.robots])
    J_ie = property(lambda self: [r.J_ie for r in self.robots])
    J_ie_inv = property(lambda self: [r.J_ie_inv for r in self.robots])
    J_ie_dot = property(lambda self: [r.J_ie_dot for r in self.robots])
    L = property(lambda self: [r.L for r in self.robots])
    L_dot = property(lambda self: [r.L_dot for r in self.robots])
    L_dot_xdot_o = property(lambda self: [r.L_dot_xdot_o for r in self.robots])
    zeta_dot = property(lambda self: [r.zeta_dot for r in self.robots])
    H_bar = property(lambda self: [r.H_bar for r in self.robots])

    def L_dot_times(self, v: ca.SX, L_v: Sequence[ca.SX] | None = None) -> list[ca.SX]:
        """L̇_i v for every robot (``L_v``: the L_i v already at hand)."""
        L_v = L_v if L_v is not None else [None] * self.m
        return [r.L_dot_times(v, Lv) for r, Lv in zip(self.robots, L_v)]

    @property
    def J_o(self) -> ca.SX:
        return self.object.J_o

    @cached_property
    def J_e(self) -> ca.SX:
        return _blockdiag(self.J_ie)

    @property
    def J_oT_pinv(self) -> ca.SX:
        """(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹ (4m × 4)."""
        return self.object.J_oT_pinv

    @cached_property
    def LT_pinv(self) -> ca.SX:
        """(Lᵀ)⁺ := J_eᵀ (J_oᵀ)⁺, the right inverse of Lᵀ of MODEL §5 (not Moore–Penrose)."""
        return ca.mtimes(self.J_e.T, self.J_oT_pinv)

    def LT_pinv_times(self, f: ca.SX) -> ca.SX:
        """(Lᵀ)⁺ f = [J_ieᵀ J_io (J_oᵀJ_o)⁻¹ f]_i, robot by robot."""
        return ca.vertcat(*(ca.mtimes(r.J_ie.T, d) for r, d in zip(self.robots, self.object.distribution(f))))

    @property
    def W(self) -> ca.SX:
        """Internal-force basis, J_oᵀ W = 0 (see the module docstring)."""
        return self.object.W


@dataclass(frozen=True)
class RobotTerms:
    """Robot i's contributions to the object-space model (10) and to its gripper wrench,
    for given parameters: with u_i⁰ = M¹_i L̇_i ẋ_o + C¹_i ζ̇_i + G¹_i + d¹_i,

        inertia = L_iᵀ M¹_i L_i,   force = L_iᵀ u_i⁰,
        F_ie = J_ie⁻ᵀ (M¹_i ζ̈_i + u_i⁰ − u_i) = wrench_map ẍ_o + wrench_offset − J_ie⁻ᵀ u_i,
        wrench_map = J_ie⁻ᵀ M¹_i L_i,   wrench_offset = J_ie⁻ᵀ u_i⁰."""

    inertia: ca.SX
    force: ca.SX
    wrench_map: ca.SX
    wrench_offset: ca.SX


class RobotDynamics:
    """Robot i's reduced dynamics (5) along the chain for standard parameters p and a
    disturbance d (q coordinates)."""

    def __init__(self, robot: GraspedRobot, p: ca.SX, d: ca.SX):
        k = robot.rob.symbolic
        self.robot = robot
        self.M1 = k["M1"](robot.q, p)
        self.C1 = k["C1"](robot.q, robot.zeta_dot, p)
        self.G1 = k["G1"](robot.q, p)
        self.d1 = ca.mtimes(robot.H_bar.T, d)

    @cached_property
    def bias(self) -> ca.SX:
        """M¹_i L̇_i ẋ_o + C¹_i ζ̇_i: the velocity-product forces along the motion."""
        return ca.mtimes(self.M1, self.robot.L_dot_xdot_o) + ca.mtimes(self.C1, self.robot.zeta_dot)

    @cached_property
    def terms(self) -> RobotTerms:
        r = self.robot
        u0 = self.bias + self.G1 + self.d1
        return RobotTerms(inertia=symmetric_triple_product(r.L, self.M1), force=ca.mtimes(r.L.T, u0),
                          wrench_map=ca.mtimes([r.J_ie_inv.T, self.M1, r.L]),
                          wrench_offset=ca.mtimes(r.J_ie_inv.T, u0))


class ObjectSpaceModel:
    """Paper (10) from the robots' terms (:class:`RobotTerms`), wherever they were computed:

        ℳ = Σ L_iᵀ M¹_i L_i + M_o,   𝒞 ẋ_o + 𝒢 + 𝒟 = Σ L_iᵀ u_i⁰ + C_o ẋ_o + G_o,

    and the internal force of a motion through the robots' equations (MODEL §5)."""

    def __init__(self, grasps: ObjectGrasps, terms: Sequence[RobotTerms], obj: Mapping[str, ca.Function],
                 xdot_o: ca.SX, p_o: ca.SX):
        """``obj``: the object's kernels; ``p_o`` = [m_o, I_o]."""
        self.grasps = grasps
        self.terms = list(terms)
        self.M_o, self.C_o, self.G_o = obj["M_o"](p_o), obj["C_o"](xdot_o, p_o), obj["G_o"](p_o)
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
        inverse = cholesky_solve(self.inertia, ca.SX.eye(N_OBJECT))
        return self.grasps.internal_force_coordinates([ca.mtimes(t.wrench_map, inverse) for t in self.terms])


class CoupledDynamics:
    """ℳ, 𝒞, 𝒢, 𝒟, M*, C*ẋ_o, G*, Z for per-robot standard parameters π_i, object
    parameters p_o = [m_o, I_o] and disturbances d_i (q coordinates), every robot inlined."""

    def __init__(self, kin: CoupledKinematics, robot_parameters: Sequence[ca.SX], p_o: ca.SX,
                 disturbances: Sequence[ca.SX]):
        self.kin = kin
        self.robots = [RobotDynamics(r, p, d) for r, p, d in zip(kin.robots, robot_parameters, disturbances)]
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
        return sum((ca.mtimes(L.T, d) for L, d in zip(self.kin.L, self.d1)), ca.SX.zeros(N_OBJECT))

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


@dataclass(frozen=True)
class RegressorTerms:
    """Robot i's part of the regressor products (MODEL §4), for its model's base parameters
    ϑ_k and its bias ϑ_di: Y_theta = L_iᵀ (Y_i ϑ_k + H̄_iᵀ ϑ_di), YT_Lr = Y_iᵀ L_i r,
    H_Lr = H̄_i L_i r."""

    Y_theta: ca.SX
    YT_Lr: ca.SX
    H_Lr: ca.SX


def robot_regressor(robot: GraspedRobot, xdot_or: ca.SX, xddot_or: ca.SX) -> ca.SX:
    """Y_i(q_i, ζ̇_i, L_i ẋ_or, L_i ẍ_or + L̇_i ẋ_or)."""
    zeta_r = ca.mtimes(robot.L, xdot_or)
    zeta_r_dot = ca.mtimes(robot.L, xddot_or) + robot.L_dot_times(xdot_or, zeta_r)
    return robot.rob.symbolic["Y"](robot.q, robot.zeta_dot, zeta_r, zeta_r_dot)


def robot_regressor_terms(robot: GraspedRobot, xdot_or: ca.SX, xddot_or: ca.SX, theta: ca.SX,
                          theta_d: ca.SX, r: ca.SX) -> RegressorTerms:
    """:class:`RegressorTerms` of one robot, matrix–vector products only (never 𝒴 itself)."""
    Y = robot_regressor(robot, xdot_or, xddot_or)
    L_r = ca.mtimes(robot.L, r)
    return RegressorTerms(
        Y_theta=ca.mtimes(robot.L.T, ca.mtimes(Y, theta) + ca.mtimes(robot.H_bar.T, theta_d)),
        YT_Lr=ca.mtimes(Y.T, L_r), H_Lr=ca.mtimes(robot.H_bar, L_r))


def split_parameters(team: Team, theta: ca.SX) -> tuple[list[ca.SX], ca.SX, list[ca.SX]]:
    """A vector over the full coupled parameter set split into each model's base
    parameters, the object's [m_o, I_o] and each robot's bias."""
    offsets = team.base_offsets
    n_base = offsets[-1]
    theta_models = [theta[offsets[k]:offsets[k + 1]] for k in range(len(team.models))]
    widths = [rob.dims.coordinates for rob in team.robots]
    starts = np.cumsum([n_base + 2, *widths])
    return theta_models, theta[n_base:n_base + 2], [theta[int(a):int(b)] for a, b in zip(starts[:-1], starts[1:])]


def regressor_products(team: Team, terms: Sequence[RegressorTerms], Y_o: ca.SX, theta_o: ca.SX,
                       r: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(𝒴 ϑ, 𝒴ᵀ r) over the full coupled set from the robots' terms:
    𝒴ϑ = Σ L_iᵀ (Y_i ϑ_k(i) + H̄_iᵀ ϑ_di) + Y_o ϑ_o,  𝒴ᵀr = [Σ_{i of k} Y_iᵀ L_i r per k; Y_oᵀ r; H̄_i L_i r …]."""
    Y_theta = sum((t.Y_theta for t in terms), ca.mtimes(Y_o, theta_o))
    shared = [ca.SX.zeros(rob.dims.base) for rob in team.models]
    for group, t in zip(team.group, terms):
        shared[group] = shared[group] + t.YT_Lr
    return Y_theta, ca.vertcat(*shared, ca.mtimes(Y_o.T, r), *(t.H_Lr for t in terms))


def coupled_regressor(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX) -> ca.SX:
    """𝒴 over the full coupled parameter set (see the module docstring, MODEL §4):
    𝒴 = [Σ_{i of model k} L_iᵀ Y_i(q_i, ζ̇_i, L_i ẋ_or, L_i ẍ_or + L̇_i ẋ_or) per model k | Y_o(ẍ_or) | L_iᵀ H̄_iᵀ …]."""
    team = kin.team
    per_model = [ca.SX.zeros(N_OBJECT, rob.dims.base) for rob in team.models]
    for group, robot in zip(team.group, kin.robots):
        per_model[group] = per_model[group] + ca.mtimes(robot.L.T, robot_regressor(robot, xdot_or, xddot_or))
    biases = [ca.mtimes(L.T, H.T) for L, H in zip(kin.L, kin.H_bar)]
    return ca.horzcat(*per_model, team.robots[0].symbolic["Y_o"](xddot_or), *biases)


def coupled_regressor_products(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX,
                               theta: ca.SX, r: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(𝒴 ϑ, 𝒴ᵀ r) over the full coupled set without forming 𝒴 (:func:`regressor_products`)."""
    team = kin.team
    theta_models, theta_o, theta_d = split_parameters(team, theta)
    terms = [robot_regressor_terms(robot, xdot_or, xddot_or, theta_models[group], td, r)
             for group, robot, td in zip(team.group, kin.robots, theta_d)]
    return regressor_products(team, terms, team.robots[0].symbolic["Y_o"](xddot_or), theta_o, r)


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
