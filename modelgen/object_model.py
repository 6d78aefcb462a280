"""The carried object (6), (7), (25): M_o, G_o, grasp Jacobians, internal-force basis W,
object regressor (MODEL §2), and the spatial object of MODEL §11.

The object is a rigid body held level, with coordinates x_o = [x, y, z, φ] (mass centre and
yaw); its M_o, C_o, G_o come from its Lagrangian like the robot's. A grasp is a point fixed
in the object frame at offset a = (a_x, a_y, a_z), with the gripper yawed β_0 from the
object: p_ie = p_o + R_z(φ) a, β_ie = φ + β_0, J_io = ∂(p_ie, β_ie)/∂x_o.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from modelgen.kinematics import GRAVITY, child_frame, rotation_z, world_frame
from modelgen.lagrangian import LagrangianDynamics, lagrangian_dynamics
from modelgen.parameters import BodyParameters
from modelgen.trig_polynomials import Array, TrigPolynomialRing, matmul

OBJECT_COORDINATES = ("x_o", "y_o", "z_o", "phi")
OBJECT_VELOCITIES = tuple(f"{c}_dot" for c in OBJECT_COORDINATES)
OBJECT_PARAMETERS = ("object.m", "object.Izz")
"""ϑ_o = [m_o, I_o]."""
GRASP = ("a_x", "a_y", "a_z", "beta_0")
"""A grasp: its point in the object frame and the gripper's yaw relative to the object."""
XDDOT_R = tuple(f"x_o_ddot_r_{i}" for i in range(4))
LEVER_ARMS = ("l_c1", "l_c2")
"""MODEL §2: robot 1 grasps at −l_c1, robot 2 at +l_c2 on the object's long (x) axis."""


@dataclass(frozen=True)
class SymbolicObjectModel:
    ring: TrigPolynomialRing
    lagrangian: LagrangianDynamics
    grasp_pose: Array            # [p_ie; β_ie](x_o, grasp)
    grasp_jacobian: Array        # J_io (4×4)
    grasp_jacobian_dot: Array    # J̇_io(x_o, ẋ_o, grasp)
    internal_force_basis: Array  # W (8×4) for two grasps on the long axis
    regressor: Array             # Y_o(ẍ_r) with M_o ẍ_r + G_o = Y_o ϑ_o


def object_ring() -> TrigPolynomialRing:
    return TrigPolynomialRing(OBJECT_COORDINATES, ("phi",),
                              [*OBJECT_VELOCITIES, *OBJECT_PARAMETERS, *GRASP, *XDDOT_R,
                               *LEVER_ARMS])


def internal_force_basis(ring: TrigPolynomialRing) -> Array:
    """W (MODEL §2's table): columns compression λ_Ix, shear λ_Iy, bending λ_Iβ, vertical
    shear λ_Iz; rows f_1x f_1y f_1z τ_1β f_2x f_2y f_2z τ_2β."""
    c, s = ring.cos("phi"), ring.sin("phi")
    l1, l2 = ring.gen("l_c1"), ring.gen("l_c2")
    return np.array([
        [c, -s, 0, 0], [s, c, 0, 0], [0, 0, 0, 1], [0, l1, 1, 0],
        [-c, s, 0, 0], [-s, -c, 0, 0], [0, 0, 0, -1], [0, l2, -1, 0],
    ], dtype=object) + ring.zeros(8, 4)


def derive_object_model() -> SymbolicObjectModel:
    ring = object_ring()
    m_o, i_o = (ring.gen(n) for n in OBJECT_PARAMETERS)
    z = ring.ring.zero
    body = child_frame(ring, world_frame(ring), "object",
                       ring.gens(OBJECT_COORDINATES[:3]),
                       rotation_z(ring, ring.cos("phi"), ring.sin("phi")),
                       ring.vector(0, 0, 1), ring.gen("phi_dot"))
    # Held level: only yaw turns it, so of its inertia only I_zz (= I_o) ever acts.
    params = BodyParameters(mass=m_o, first_moment=ring.vector(0, 0, 0),
                            inertia=np.array([[z, z, z], [z, z, z], [z, z, i_o]], dtype=object))
    lag = lagrangian_dynamics(ring, [body], {"object": params}, OBJECT_COORDINATES,
                              OBJECT_VELOCITIES)

    point = ring.reduce_all(body.position + matmul(body.rotation, ring.gens(GRASP[:3])))
    pose = np.array([*point, ring.gen("phi") + ring.gen("beta_0")], dtype=object)
    J = ring.jacobian(pose, OBJECT_COORDINATES)
    rates = {c: ring.gen(v) for c, v in zip(OBJECT_COORDINATES, OBJECT_VELOCITIES)}
    lhs = matmul(lag.inertia_matrix, ring.gens(XDDOT_R)) + lag.gravity_vector
    return SymbolicObjectModel(
        ring=ring, lagrangian=lag, grasp_pose=pose, grasp_jacobian=J,
        grasp_jacobian_dot=ring.time_derivative(J, rates),
        internal_force_basis=internal_force_basis(ring),
        regressor=ring.coefficient_jacobian(ring.reduce_all(lhs), OBJECT_PARAMETERS))


# ---- the spatial object (MODEL §11) ---------------------------------------------------------
SPATIAL_COORDINATES = ("x_o", "y_o", "z_o", "q_w", "q_x", "q_y", "q_z")
"""x_o = [p; the unit quaternion of its orientation]: the mass centre and the body axes."""
SPATIAL_VELOCITIES = ("x_o_dot", "y_o_dot", "z_o_dot", "omega_x", "omega_y", "omega_z")
"""ν_o = [ṗ; ω], ω in world axes."""
SPATIAL_PARAMETERS = ("object.m", "object.Ixx", "object.Ixy", "object.Ixz", "object.Iyy", "object.Iyz",
                      "object.Izz")
"""ϑ_o: the mass and the inertia tensor about the mass centre in the body axes."""
SPATIAL_GRASP = ("a_x", "a_y", "a_z", "roll", "pitch", "yaw")
"""A rigid grasp: the gripper frame's origin in the object frame and its orientation there,
R_g = R_z(yaw) R_y(pitch) R_x(roll) (as URDF's rpy)."""


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))


def _quaternion_rotation(w, x, y, z) -> ca.SX:
    return ca.vertcat(ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
                      ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
                      ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _rpy(roll, pitch, yaw) -> ca.SX:
    cr, sr, cp, sp, cy, sy = ca.cos(roll), ca.sin(roll), ca.cos(pitch), ca.sin(pitch), ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
                      ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
                      ca.horzcat(-sp, cp * sr, cp * cr))


@dataclass(frozen=True)
class SpatialObjectModel:
    """The spatial object's kernels as SX expressions of its inputs (MODEL §11)."""

    inputs: dict[str, ca.SX]
    kernels: dict[str, ca.SX]


def derive_spatial_object_model() -> SpatialObjectModel:
    """The rigid body of MODEL §11 from its Lagrangian in the quasi-velocities ν = [ṗ; ω]:
    T = ½ m |ṗ|² + ½ ωᵀ R I Rᵀ ω, V = m g z, so M_o = ∂²T/∂ν², the world-frame momentum balance
    d/dt (M_o ν) = F gives M_o ν̇ + Ṁ_o ν, written C_o ν with C_o = ½ Ṁ_o − ½ S(I_w ω) (Ṁ_o − 2 C_o
    skew, C_o ω = ω × I_w ω), G_o = ∂V/∂p; a grasp's frame p + R a, R R_g and its Jacobian
    J_io = [I, −S(R a); 0, I]; the regressor Y_o ϑ_o = M_o ν̇_r + C_o ν_r + G_o."""
    x_o, nu = ca.SX.sym("x_o", 7), ca.SX.sym("xdot_o", 6)
    p_o, grasp = ca.SX.sym("p_o", 7), ca.SX.sym("grasp", 6)
    nu_r, nu_r_dot = ca.SX.sym("xdot_r", 6), ca.SX.sym("xddot_r", 6)
    R = _quaternion_rotation(*(x_o[3 + i] for i in range(4)))
    m = p_o[0]
    I_body = ca.vertcat(ca.horzcat(p_o[1], p_o[2], p_o[3]), ca.horzcat(p_o[2], p_o[4], p_o[5]),
                        ca.horzcat(p_o[3], p_o[5], p_o[6]))
    I_world = ca.mtimes([R, I_body, R.T])
    T = 0.5 * m * ca.sumsqr(nu[:3]) + 0.5 * ca.mtimes([nu[3:].T, I_world, nu[3:]])
    M_o = ca.hessian(T, nu)[0]
    w, v = x_o[3], x_o[4:7]
    quaternion_rate = 0.5 * ca.vertcat(-ca.dot(nu[3:], v), w * nu[3:] + ca.cross(nu[3:], v))
    M_dot = ca.jtimes(M_o, x_o, ca.vertcat(nu[:3], quaternion_rate))
    gyroscopic = ca.SX.zeros(6, 6)
    gyroscopic[3:, 3:] = _skew(ca.mtimes(I_world, nu[3:]))
    C_o = 0.5 * M_dot - 0.5 * gyroscopic
    G_o = ca.vertcat(ca.gradient(m * float(GRAVITY) * x_o[2], x_o[:3]), ca.SX.zeros(3))   # ∂V/∂p, no moment
    offset = ca.mtimes(R, grasp[:3])
    frame = ca.SX.eye(4)
    frame[:3, :3] = ca.mtimes(R, _rpy(grasp[3], grasp[4], grasp[5]))
    frame[:3, 3] = x_o[:3] + offset
    J_io = ca.SX.eye(6)
    J_io[:3, 3:] = -_skew(offset)
    J_io_dot = ca.jtimes(J_io, x_o, ca.vertcat(nu[:3], quaternion_rate))
    force = ca.mtimes(M_o, nu_r_dot) + ca.mtimes(C_o, nu_r) + G_o
    inputs = {"x_o": x_o, "xdot_o": nu, "p_o": p_o, "grasp": grasp, "xdot_r": nu_r, "xddot_r": nu_r_dot}
    return SpatialObjectModel(inputs, {"M_o": M_o, "C_o": C_o, "G_o": G_o, "grasp_pose": frame, "J_io": J_io,
                                       "J_io_dot": J_io_dot, "Y_o": ca.jacobian(force, p_o)})
