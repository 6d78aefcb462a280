"""Slotine–Li regressor: M¹ ζ̈_r + C¹(q, ζ̇) ζ̇_r + G¹ = Y(q, ζ̇, ζ̇_r, ζ̈_r) π (MODEL §4).

M¹, C¹, G¹ are linear in the standard parameters π, so Y's columns are the partial
derivatives of the left-hand side with respect to them.
"""
from __future__ import annotations

from modelgen.nonholonomic import N_QUASI, ReducedDynamics
from modelgen.trig_polynomials import Array, TrigPolynomialRing, matmul

ZETA_DOT_R = tuple(f"zeta_dot_r_{i}" for i in range(N_QUASI))
ZETA_DDOT_R = tuple(f"zeta_ddot_r_{i}" for i in range(N_QUASI))


def slotine_li_regressor(ring: TrigPolynomialRing, reduced: ReducedDynamics,
                         parameters: tuple[str, ...]) -> Array:
    """Y over the standard parameters (4 × len(parameters))."""
    lhs = (matmul(reduced.M1, ring.gens(ZETA_DDOT_R)) + matmul(reduced.C1, ring.gens(ZETA_DOT_R))
           + reduced.G1)
    return ring.coefficient_jacobian(ring.reduce_all(lhs), parameters)
