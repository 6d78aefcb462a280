"""The closed chain's kinematics, paper (9) and its redundant extension (MODEL §3, §11).

For robots i = 1..m with grasps g_i, J_ie (n_o × n_ζ) the task rows of robot i's gripper
Jacobian and J_ie⁺ its right inverse (J_ie⁻¹ when square; for a redundant robot the one
weighted by its joints' speed limits, J_ie⁺ = V J_ieᵀ (J_ie V J_ieᵀ)⁻¹ with V = diag(v_max²),
which asks each joint for motion in proportion to how fast it can go):

    L_i = J_ie⁺ J_io,   P_i = I − J_ie⁺ J_ie,   ζ̇_i = L_i ẋ_o + P_i ν_i,

with ν_i the robot's own velocity (only its null-space part counts: the part the chain fixes
is L_i ẋ_o, so a drifting record of it cannot open the chain), and
L̇_i v = J̇_ie⁺ J_io v + J_ie⁺ J̇_io v. Each robot is built from its own model's kernels (their
SX versions, inlined), so a team may mix robots of different geometry.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from coopctl.dynamics.grasps import ObjectGrasps
from coopctl.dynamics.task import PLANAR4, TaskSpace, vee
from coopctl.dynamics.team import Team
from coopctl.model.robot import RobotModel
from coopctl.symbolic.linalg import cholesky_solve


def _blockdiag(blocks: Sequence[ca.SX]) -> ca.SX:
    return ca.diagcat(*blocks)


def task_jacobian(rob: RobotModel, task: TaskSpace, q: ca.SX) -> ca.SX:
    """J_ie(q): the task rows of the gripper's 6 × n_ζ Jacobian (a paper robot's own 4-D J_e
    for ``planar4``)."""
    k = rob.symbolic
    if task is PLANAR4 and "J_e" in k:
        return k["J_e"](q)
    return k["gripper_jacobian"](q)[list(task.rows), :]


def task_jacobian_dot(rob: RobotModel, task: TaskSpace, q: ca.SX, zeta_dot: ca.SX) -> ca.SX:
    """J̇_ie along q̇ = H̄ ζ̇ (the rows of :func:`task_jacobian`)."""
    k = rob.symbolic
    if task is PLANAR4 and "J_e_dot" in k:
        return k["J_e_dot"](q, zeta_dot)
    return k["gripper_jacobian_dot"](q, zeta_dot)[list(task.rows), :]


def gripper_pose(rob: RobotModel, task: TaskSpace, q: ca.SX) -> ca.SX:
    """The gripper's pose in the task space: a paper robot's [x, y, z, β] for ``planar4``,
    else from its frame T: [position; yaw of its x axis] or T itself (``spatial6``)."""
    k = rob.symbolic
    if task is PLANAR4 and "fk" in k:
        return k["fk"](q)
    T = k["gripper_pose"](q)
    return T if task.spatial else ca.vertcat(T[:3, 3], ca.atan2(T[1, 0], T[0, 0]))


def pose_mismatch(task: TaskSpace, gripper: ca.SX, grasp: ca.SX) -> ca.SX:
    """gripper − grasp in the task space: position, then the yaw difference wrapped, or the
    rotation vector's sine form vee(R_g R_tᵀ) (the closure residual, metres and radians)."""
    if task.spatial:
        return ca.vertcat(gripper[:3, 3] - grasp[:3, 3], vee(ca.mtimes(gripper[:3, :3], grasp[:3, :3].T)))
    d = gripper[3] - grasp[3]
    return ca.vertcat(gripper[:3] - grasp[:3], ca.atan2(ca.sin(d), ca.cos(d)))


SPEED_CAP = 10.0
"""The speed [m/s or rad/s] that stands for a quasi-velocity without a limit in the weights."""


def rate_weights(rob: RobotModel) -> np.ndarray:
    """diag(V) = v_max² of each quasi-velocity, capped at :data:`SPEED_CAP`: the platform's
    forward speed and turn rate from its wheels' limit (r φ̇_max, r φ̇_max / l), then the joints'."""
    limits = rob.limits
    wheel = min(float(limits.wheel_speed), SPEED_CAP / rob.geometry["r"])
    speeds = np.concatenate([[rob.geometry["r"] * wheel, rob.geometry["r"] * wheel / rob.geometry["l"]],
                             limits.velocity])
    return np.minimum(speeds, SPEED_CAP) ** 2


def redundancy(rob: RobotModel, task: TaskSpace) -> int:
    """n_ζ − n_o: the dimension of robot ``rob``'s null space in ``task`` (0: square, the paper's)."""
    return rob.dims.quasi_velocities - task.size


class GraspedRobot:
    """Robot i of the closed chain, its gripper held at its grasp (module docstring), from its
    own model's kernels; ``nu``: a redundant robot's velocity ν_i (None: no null-space motion)."""

    def __init__(self, rob: RobotModel, task: TaskSpace, q: ca.SX, xdot_o: ca.SX, J_io: ca.SX,
                 J_io_dot: ca.SX, nu: ca.SX | None = None):
        k = rob.symbolic
        self.rob, self.task, self.q, self.xdot_o = rob, task, q, xdot_o
        self.J_io, self.J_io_dot = J_io, J_io_dot
        self.J_ie = task_jacobian(rob, task, q)
        self.redundant = redundancy(rob, task) > 0
        if self.redundant:
            self._speeds = ca.DM(rate_weights(rob))                            # diag(V)
            self._VJT = self._speeds * self.J_ie.T                               # V Jᵀ
            self._gram = ca.mtimes(self.J_ie, self._VJT)                         # J V Jᵀ
            self.J_ie_pinv = cholesky_solve(self._gram, self._VJT.T).T           # V Jᵀ (J V Jᵀ)⁻¹
            self.P = ca.SX.eye(rob.dims.quasi_velocities) - ca.mtimes(self.J_ie_pinv, self.J_ie)
        elif task is PLANAR4 and "J_e_inv" in k:
            self.J_ie_pinv, self.P = k["J_e_inv"](q), None                  # closed form, generated
        else:
            self.J_ie_pinv, self.P = ca.solve(self.J_ie, ca.SX.eye(task.size)), None
        self.L = ca.mtimes(self.J_ie_pinv, J_io)
        self.zeta_dot = ca.mtimes(self.L, xdot_o)
        if self.redundant and nu is not None:
            self.zeta_dot = self.zeta_dot + ca.mtimes(self.P, nu)
        self.J_ie_dot = task_jacobian_dot(rob, task, q, self.zeta_dot)
        self.H_bar = k["H_bar"](q)

    @classmethod
    def at(cls, rob: RobotModel, task: TaskSpace, q: ca.SX, x_o: ca.SX, xdot_o: ca.SX, grasp: ca.SX,
           nu: ca.SX | None = None) -> GraspedRobot:
        """The robot with the grasp Jacobians computed from the object's pose and its grasp."""
        obj = task.object_kernels(rob.symbolic)
        return cls(rob, task, q, xdot_o, obj["J_io"](x_o, grasp), obj["J_io_dot"](x_o, xdot_o, grasp), nu)

    def pinv_dot_times(self, w: ca.SX) -> ca.SX:
        """J̇_ie⁺ w: −J⁻¹ J̇ J⁻¹ w when square; V J̇ᵀ a − J⁺ (J̇ V Jᵀ + J V J̇ᵀ) a, a = (J V Jᵀ)⁻¹ w."""
        J, J_dot = self.J_ie, self.J_ie_dot
        if not self.redundant:
            return -ca.mtimes(self.J_ie_pinv, ca.mtimes(J_dot, ca.mtimes(self.J_ie_pinv, w)))
        a = cholesky_solve(self._gram, w)
        VJdT_a = self._speeds * ca.mtimes(J_dot.T, a)
        return VJdT_a - ca.mtimes(self.J_ie_pinv, ca.mtimes(J_dot, ca.mtimes(self._VJT, a)) + ca.mtimes(J, VJdT_a))

    @cached_property
    def L_dot(self) -> ca.SX:
        """L̇_i as a matrix (only 𝒞 itself needs it)."""
        return self.L_dot_times(ca.SX.eye(self.task.size))

    def L_dot_times(self, v: ca.SX, L_v: ca.SX | None = None) -> ca.SX:
        """L̇_i v without forming L̇_i (``L_v``: L_i v, if at hand): J_ie⁻¹ (J̇_io v − J̇_ie L_i v)
        when square, else J̇_ie⁺ J_io v + J_ie⁺ J̇_io v."""
        if self.redundant:
            return self.pinv_dot_times(ca.mtimes(self.J_io, v)) + ca.mtimes(self.J_ie_pinv, ca.mtimes(self.J_io_dot, v))
        L_v = L_v if L_v is not None else ca.mtimes(self.L, v)
        return ca.mtimes(self.J_ie_pinv, ca.mtimes(self.J_io_dot, v) - ca.mtimes(self.J_ie_dot, L_v))

    def P_dot_times(self, w: ca.SX) -> ca.SX:
        """Ṗ_i w = −(J̇_ie⁺ J_ie w + J_ie⁺ J̇_ie w) (zero for a square robot: no null space)."""
        return -(self.pinv_dot_times(ca.mtimes(self.J_ie, w)) + ca.mtimes(self.J_ie_pinv, ca.mtimes(self.J_ie_dot, w)))

    def null(self, w: ca.SX) -> ca.SX:
        """P_i w, the part of the velocity w in the null space of J_ie (0 for a square robot)."""
        return ca.mtimes(self.P, w) if self.redundant else ca.SX.zeros(w.shape)

    def null_force(self, f: ca.SX) -> ca.SX:
        """P_iᵀ f: the part of the force f that does no work on a motion of the chain's
        (range) part, only on null-space motions (0 for a square robot)."""
        return ca.mtimes(self.P.T, f) if self.redundant else ca.SX.zeros(f.shape)

    @cached_property
    def L_dot_xdot_o(self) -> ca.SX:
        """L̇_i ẋ_o, the velocity-product part of ζ̈_i for a square robot."""
        return self.L_dot_times(self.xdot_o, self.zeta_dot)

    @cached_property
    def constraint_bias(self) -> ca.SX:
        """c_i = J̇_io ẋ_o − J̇_ie ζ̇_i: the chain's acceleration constraint J_ie ζ̈_i = J_io ẍ_o + c_i."""
        return ca.mtimes(self.J_io_dot, self.xdot_o) - ca.mtimes(self.J_ie_dot, self.zeta_dot)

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
    """Jacobians of the closed chain at (x_o, ẋ_o, q_1..q_m) in a task space: the object's side
    (:class:`ObjectGrasps`) and each robot's (:class:`GraspedRobot`); ``nus``: the redundant
    robots' velocities ν_i (None for a square robot)."""

    team: Team
    task: TaskSpace
    grasps: tuple[np.ndarray, ...]
    x_o: ca.SX
    xdot_o: ca.SX
    qs: tuple[ca.SX, ...]
    nus: tuple[ca.SX | None, ...] | None = None

    def __post_init__(self):
        symbolic = self.team.robots[0].symbolic            # the object's kernels, in every model
        self.object = ObjectGrasps(self.task, symbolic, self.x_o, self.grasps)
        J_io_dot = self.task.object_kernels(symbolic)["J_io_dot"]
        nus = self.nus if self.nus is not None else (None,) * len(self.qs)
        self.robots = [GraspedRobot(rob, self.task, q, self.xdot_o, J, J_io_dot(self.x_o, self.xdot_o, g), nu)
                       for rob, q, J, g, nu in zip(self.team.robots, self.qs, self.object.J_io, self.grasps, nus)]

    @property
    def m(self) -> int:
        return len(self.qs)

    # per robot, as lists
    J_io = property(lambda self: self.object.J_io)
    J_io_dot = property(lambda self: [r.J_io_dot for r in self.robots])
    J_ie = property(lambda self: [r.J_ie for r in self.robots])
    J_ie_pinv = property(lambda self: [r.J_ie_pinv for r in self.robots])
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
        """(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹ (n_o m × n_o)."""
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
