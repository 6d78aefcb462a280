"""Kinetic and potential energy of rigid bodies, and M, C, G from the Lagrangian (1), (6).

``M = ∂²T/∂q̇²``, ``C`` from Christoffel symbols of the first kind (so that ``Ṁ − 2C`` is
skew-symmetric), ``G = ∂V/∂q`` (MODEL §1). Used for the robot and for the object.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from modelgen.kinematics import GRAVITY, BodyFrame, body_velocity
from modelgen.parameters import BodyParameters
from modelgen.trig_polynomials import Array, Poly, TrigPolynomialRing, matmul


@dataclass(frozen=True)
class LagrangianDynamics:
    kinetic_energy: Poly          # T(q, q̇)
    potential_energy: Poly        # V(q)
    inertia_matrix: Array         # M(q)
    coriolis_matrix: Array        # C(q, q̇)
    gravity_vector: Array         # G(q)


def _cross(a: Array, b: Array) -> Array:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]], dtype=object)


def body_kinetic_energy(ring: TrigPolynomialRing, frame: BodyFrame, params: BodyParameters,
                        rates: Mapping[str, Poly]) -> Poly:
    """T = ½ m vᵀv + vᵀ(ω × m c) + ½ ωᵀ I_o ω, all in the body frame: linear in the 10
    standard parameters about the origin."""
    v, w = body_velocity(ring, frame, rates)
    half = ring.const("1/2")
    return ring.reduce(half * params.mass * v.dot(v) + v.dot(_cross(w, params.first_moment))
                       + half * w.dot(matmul(params.inertia, w)))


def body_potential_energy(ring: TrigPolynomialRing, frame: BodyFrame,
                          params: BodyParameters) -> Poly:
    """V = g (m z_origin + (R m c)_z)."""
    height = params.mass * frame.position[2] + matmul(frame.rotation, params.first_moment)[2]
    return ring.reduce(ring.const(GRAVITY) * height)


def inertia_matrix(ring: TrigPolynomialRing, kinetic_energy: Poly,
                   velocities: Sequence[str]) -> Array:
    """M = ∂²T/∂q̇² (T is quadratic in q̇)."""
    gradient = ring.coefficient_jacobian([kinetic_energy], velocities)[0]
    return ring.coefficient_jacobian(gradient, velocities)


def coriolis_matrix(ring: TrigPolynomialRing, M: Array, coordinates: Sequence[str],
                    velocities: Sequence[str]) -> Array:
    """C_kj = Σ_i ½ (∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k) q̇_i (Christoffel, first kind)."""
    n = len(coordinates)
    dM = [np.vectorize(lambda p, q=q: ring.diff(p, q), otypes=[object])(M) for q in coordinates]
    qdot = ring.gens(velocities)
    half = ring.const("1/2")
    C = ring.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = ring.reduce(half * sum(
                ((dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qdot[i] for i in range(n)),
                ring.ring.zero))
    return C


def lagrangian_dynamics(ring: TrigPolynomialRing, bodies: Sequence[BodyFrame],
                        params: Mapping[str, BodyParameters], coordinates: Sequence[str],
                        velocities: Sequence[str]) -> LagrangianDynamics:
    """T, V summed over ``bodies`` (each using ``params[body.name]``), then M, C, G."""
    rates = {q: ring.gen(v) for q, v in zip(coordinates, velocities)}
    T = sum((body_kinetic_energy(ring, b, params[b.name], rates) for b in bodies), ring.ring.zero)
    V = sum((body_potential_energy(ring, b, params[b.name]) for b in bodies), ring.ring.zero)
    M = inertia_matrix(ring, T, velocities)
    return LagrangianDynamics(kinetic_energy=T, potential_energy=V, inertia_matrix=M,
                              coriolis_matrix=coriolis_matrix(ring, M, coordinates, velocities),
                              gravity_vector=ring.jacobian([V], coordinates)[0])
