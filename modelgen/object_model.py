"""The carried object (6), (7), (25): M_o, G_o, grasp Jacobians, internal-force basis W,
object regressor (MODEL §2).

The object is a rigid body held level, with coordinates x_o = [x, y, z, φ] (mass centre and
yaw); its M_o, C_o, G_o come from its Lagrangian like the robot's. A grasp is a point fixed
in the object frame at offset a = (a_x, a_y, a_z), with the gripper yawed β_0 from the
object: p_ie = p_o + R_z(φ) a, β_ie = φ + β_0, J_io = ∂(p_ie, β_ie)/∂x_o.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modelgen.kinematics import child_frame, rotation_z, world_frame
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
