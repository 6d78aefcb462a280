"""How much traction a motion needs (MODEL §10): per robot, the ground forces on its wheels
and supports that its motion, its wheel torques and the load at its gripper ask for, and the
least wheel–ground friction coefficient μ that holds them.

The model's wheels roll without slip at any traction; a real tyre holds |f_t| ≤ μ f_n.
From the state, the quasi-accelerations, the torques and the gripper wrench (what the model
plant computes at every step), the robot's bodies (:mod:`coopctl.model.body_tree`) give

- the ground's total wrench on the robot: the rate of change of its momentum (every body's,
  the wheels' spin included) less gravity, the load at the gripper and the disturbance;
- each drive wheel's traction along its rolling direction, from its spin equation
  I_a ψ̈ = τ − f_v ψ̇ − r f (the traction its torque asks for);
- the lateral force that holds the platform on its rolling constraint: the ground wrench's
  lateral part, which only the wheels carry (the supports are frictionless), shared between
  the two wheels in proportion to their normal loads (equal use of friction; a rigid axle's
  two tyres at one slip angle with cornering stiffness proportional to load);
- the normal loads: the vertical force and the two horizontal moments of the ground wrench
  on the wheels' and supports' contact points — with more than three, statically
  indeterminate, the loads of a rigid platform on elastic contacts (each load its stiffness
  times its compression, the compressions those of a rigid body: f = K Pᵀ (P K Pᵀ)⁻¹ b),
  equally stiff unless told;
- the required μ of each wheel, |f_t| / f_n (infinite when a wheel's load is not positive:
  it would lift off).

All of it is CasADi SX in per-robot quantities: :func:`wheel_traction` is a
``casadi.Function`` to evaluate, or to call on symbols and inline into a larger expression.
"""
from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import casadi as ca
import numpy as np

from coopctl.dynamics.task import TaskSpace
from coopctl.model.body_tree import BodyTree, body_tree
from coopctl.model.robot import RobotModel
from coopctl.model_format.inertial import implied_parameters

GRAVITY = 9.81
"""m/s², along −z (MODEL §1)."""
WRENCH = "wrench"
"""The gripper wrench input: [f; m], the force and moment the load (the object) exerts on the
gripper, world axes, the moment about the gripper frame's origin. A planar grasp (MODEL §2's
F_e = [f_x, f_y, f_z, τ_β]) is [f_x, f_y, f_z, 0, 0, τ_β]."""


def _skew_vector(S: ca.SX) -> ca.SX:
    """ω from the skew-symmetric [ω]× (averaged over its two halves)."""
    return ca.vertcat(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]) / 2


def _standard(p: ca.SX, tree: BodyTree, body: int) -> tuple[ca.SX, ca.SX, ca.SX]:
    """A body's mass, first moment h = m c and inertia about its frame origin (its frame),
    from the standard parameters (a wheel's subset completed as MODEL §1, §9 say)."""
    names = tree.bodies[body].parameters
    v = implied_parameters({name.rsplit(".", 1)[1]: p[k] for name, k in zip(names, tree.index(names))})
    inertia = ca.vertcat(ca.horzcat(v["Ixx"], v["Ixy"], v["Ixz"]), ca.horzcat(v["Ixy"], v["Iyy"], v["Iyz"]),
                         ca.horzcat(v["Ixz"], v["Iyz"], v["Izz"]))
    return v["m"], ca.vertcat(v["mx"], v["my"], v["mz"]), inertia


def _rate(expression: ca.SX, position: ca.SX, velocity: ca.SX) -> ca.SX:
    """d/dt of a matrix expression of the position symbols along their velocity."""
    rows, columns = expression.shape
    return ca.reshape(ca.jtimes(ca.vec(expression), position, velocity), rows, columns)


def wheel_traction(rob: RobotModel, tree: BodyTree | None = None,
                   stiffness: Sequence[float] | None = None) -> ca.Function:
    """The traction a motion needs (see the module docstring), as
    ``(q, zeta_dot, zeta_ddot, tau, wrench, d, p) → (normal_loads, wheel_forces,
    required_friction, max_required_friction, residual)``, with ``d`` the disturbance in q
    coordinates (MODEL §6: its platform part a force −(d_x, d_y) at the platform origin and a
    moment −d_θ about the vertical, as the MuJoCo plant applies it; its joint part acts between
    bodies) and ``p`` the standard parameters:

    - ``normal_loads`` (2 + supports): the left and right wheels', then each support's [N];
    - ``wheel_forces`` (2 × 2): per wheel (left, right) the ground's force [f_x, f_y] in the
      platform's axes (forward, left) [N];
    - ``required_friction`` (2): per wheel |f_t| / f_n (∞ when f_n ≤ 0);
    - ``max_required_friction`` (1): the larger;
    - ``residual`` (2): the ground wrench's forward force and yaw moment less those of the
      wheel tractions [N, N m] — zero when ζ̈ is the model's response to τ, the wrench and d.

    ``tree`` defaults to the model's own (:func:`~coopctl.model.body_tree.body_tree`);
    ``stiffness``, the contacts' relative normal stiffnesses (wheels, then supports), to equal."""
    tree = tree or body_tree(rob)
    n, nz = rob.dims.coordinates, rob.dims.quasi_velocities
    q, zeta_dot, zeta_ddot = ca.SX.sym("q", n), ca.SX.sym("zeta_dot", nz), ca.SX.sym("zeta_ddot", nz)
    tau, wrench, p = ca.SX.sym("tau", nz), ca.SX.sym(WRENCH, 6), ca.SX.sym("p", rob.dims.standard)
    d = ca.SX.sym("d", n)
    H = rob.symbolic["H_bar"](q)
    qdot = ca.mtimes(H, zeta_dot)
    qddot = ca.mtimes(H, zeta_ddot) + ca.mtimes(rob.symbolic["H_bar_dot"](q, zeta_dot), zeta_dot)

    # the wheels' spin rates by rolling: the centre's speed along a × ẑ over r (a its axle)
    wheels, r = tree.wheels, tree.wheels.radius
    R_p = tree.frames(q)[0][0]
    o_p = ca.vertcat(q[0], q[1], 0)
    rolling, spin_rate = [], []
    for body, side in zip(tree.wheel_bodies, (1.0, -1.0)):
        a = tree.bodies[body].placement.rotation @ tree.bodies[body].joint.axis
        forward = np.cross(a, [0.0, 0.0, 1.0])
        centre = o_p + ca.mtimes(R_p, ca.DM(wheels.midpoint + side * wheels.half_axle * np.array([0.0, 1.0, 0.0])))
        direction = ca.mtimes(R_p, ca.DM(forward / (forward @ forward)))
        rolling.append(forward / np.linalg.norm(forward))
        spin_rate.append(ca.dot(ca.jtimes(centre, q, qdot), direction) / r)
    psi = ca.SX.sym("psi", 2)
    psi_dot = ca.vertcat(*spin_rate)
    psi_ddot = ca.jtimes(psi_dot, ca.vertcat(q, zeta_dot), ca.vertcat(qdot, zeta_ddot))
    # kinematics in the coordinates Q = [q, ψ] and symbols of their rates, which the motion
    # then fills in: (Q̇, Q̈) = ([q̇, ψ̇], [q̈, ψ̈])
    Q = ca.vertcat(q, psi)
    V, A = ca.SX.sym("V", n + 2), ca.SX.sym("A", n + 2)

    # momentum of every body about the world origin, and gravity's force and moment
    g = ca.DM([0.0, 0.0, -GRAVITY])
    P, L, weight, weight_moment = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3)
    frames = tree.frames(Q, (psi[0], psi[1]))
    inertial = [_standard(p, tree, i) for i in range(len(tree.bodies))]
    for (R, o), (m, h, I_o) in zip(frames, inertial):
        o_dot, R_dot = _rate(o, Q, V), _rate(R, Q, V)
        omega_body = _skew_vector(ca.mtimes(R.T, R_dot))
        Rh = ca.mtimes(R, h)
        P += m * o_dot + ca.mtimes(R_dot, h)
        L += m * ca.cross(o, o_dot) + ca.cross(o, ca.mtimes(R_dot, h)) + ca.cross(Rh, o_dot) \
            + ca.mtimes(R, ca.mtimes(I_o, omega_body))
        weight += m * g
        weight_moment += ca.cross(m * o + Rh, g)
    state, rate = ca.vertcat(Q, V), ca.vertcat(V, A)
    body, frame = tree.gripper
    R_b, o_b = frames[body]
    p_e = o_b + ca.mtimes(R_b, ca.DM(frame.translation))
    f_e, m_e = wrench[:3], wrench[3:]
    # the disturbance's platform part: −(d_x, d_y) at the platform origin, −d_θ about the vertical
    f_d, m_d = ca.vertcat(-d[0], -d[1], 0), ca.vertcat(0, 0, -d[2])
    force = ca.jtimes(P, state, rate) - weight - f_e - f_d
    moment = ca.jtimes(L, state, rate) - weight_moment - ca.cross(p_e, f_e) - m_e - ca.cross(o_p, f_d) - m_d
    motion = ca.vertcat(psi, V, A)
    force, moment = ca.substitute([force, moment], [motion],
                                  [ca.vertcat(0, 0, qdot, psi_dot, qddot, psi_ddot)])
    # the ground's wrench about the platform origin (on the ground), in the platform's axes
    F = ca.mtimes(R_p.T, force)
    M = ca.mtimes(R_p.T, moment - ca.cross(o_p, force))

    # contact points on the ground (platform frame): under the wheel centres, the supports
    c, l = wheels.midpoint, wheels.half_axle
    points = [(c[0], c[1] + l), (c[0], c[1] - l), *((s.centre[0], s.centre[1]) for s in tree.supports)]
    statics = np.array([[1.0] * len(points), [y for _, y in points], [-x for x, _ in points]])
    K = np.diag(np.ones(len(points)) if stiffness is None else np.asarray(stiffness, dtype=float))
    if K.shape != (len(points),) * 2 or np.any(np.diag(K) <= 0):
        raise ValueError(f"expected {len(points)} positive contact stiffnesses (wheels, then supports)")
    distribution = K @ statics.T @ np.linalg.inv(statics @ K @ statics.T)
    normal = ca.mtimes(ca.DM(distribution), ca.vertcat(F[2], M[0], M[1]))

    # traction along each wheel's rolling direction from its spin equation
    damping = [tree.bodies[b].joint.damping for b in tree.wheel_bodies]
    longitudinal = []
    for k, b in enumerate(tree.wheel_bodies):
        axis = ca.DM(tree.bodies[b].joint.axis)
        axial = ca.mtimes(axis.T, ca.mtimes(inertial[b][2], axis))
        friction = p[tree.index([damping[k]])[0]] * psi_dot[k] if damping[k] else 0
        longitudinal.append((tau[k] - friction - axial * psi_ddot[k]) / r)
    wheel_x = [longitudinal[k] * rolling[k][0] for k in range(2)]
    share = normal[0] + normal[1]
    safe = ca.if_else(ca.fabs(share) > 0, share, 1)
    wheel_y = [F[1] * normal[k] / safe for k in range(2)]
    forces = ca.vertcat(ca.horzcat(wheel_x[0], wheel_y[0]), ca.horzcat(wheel_x[1], wheel_y[1]))
    required = []
    for k in range(2):
        tangential = ca.sqrt(wheel_x[k] ** 2 + wheel_y[k] ** 2)
        required.append(ca.if_else(normal[k] > 0, tangential / ca.fmax(normal[k], 1e-300), ca.inf))
    required = ca.vertcat(*required)
    yaw = sum(points[k][0] * wheel_y[k] - points[k][1] * wheel_x[k] for k in range(2))
    residual = ca.vertcat(F[0] - wheel_x[0] - wheel_x[1], M[2] - yaw)
    outputs = [normal, forces, required, ca.mmax(required), residual]
    return ca.Function(f"{rob.name}_wheel_traction", [q, zeta_dot, zeta_ddot, tau, wrench, d, p], outputs,
                       ["q", "zeta_dot", "zeta_ddot", "tau", WRENCH, "d", "p"],
                       ["normal_loads", "wheel_forces", "required_friction", "max_required_friction", "residual"],
                       {"cse": True})


@lru_cache(maxsize=None)
def _traction_of(rob: RobotModel) -> ca.Function:
    return wheel_traction(rob)


def grasped_traction(rob: RobotModel, task: TaskSpace, q: ca.SX, zeta_dot: ca.SX, zeta_ddot: ca.SX, tau: ca.SX,
                     grasp_wrench: ca.SX, d: ca.SX, p: ca.SX) -> tuple[ca.SX, ca.SX]:
    """The larger required μ of a grasping robot's two wheels and the :func:`wheel_traction`
    residual, with ``grasp_wrench`` the object's wrench on the gripper in the task's
    coordinates (MODEL §2, §11: the task rows of [f; m]), equally stiff contacts."""
    wrench = ca.SX.zeros(6)
    for row, k in zip(task.rows, range(task.size)):
        wrench[row] = grasp_wrench[k]
    out = _traction_of(rob).call({"q": q, "zeta_dot": zeta_dot, "zeta_ddot": zeta_ddot, "tau": tau,
                                  WRENCH: wrench, "d": d, "p": p})
    return out["max_required_friction"], out["residual"]
