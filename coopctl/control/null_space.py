"""The secondary task of a redundant robot (MODEL §11): what its null space does while the
object is carried.

A posture cost with a barrier at the joint limits,

    H(q) = ½ Σ_j ((q_j − q̄_j)/Δ_j)² + w Σ_j (Δ_j² / (4 (q_j − lo_j)(hi_j − q_j)) − 1),
    Δ_j = hi_j − lo_j (1 and no barrier for a joint without limits),

descends along ζ̇_0 = −k_0 V H̄ᵀ ∇_q H (V = diag(v_max²), the speed limits' metric of the
chain's pseudo-inverse, :func:`coopctl.dynamics.chain.rate_weights`): the reference motion
takes its null-space part P_i ζ̇_0 (:func:`coopctl.dynamics.regressor.reference_motion`), and
as P_i V is symmetric positive semi-definite, H decreases as far as the carried object lets
it, while the motion it asks for never moves the object.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from coopctl.dynamics.chain import rate_weights
from coopctl.model.robot import RobotModel


def posture_cost(rob: RobotModel, q: ca.SX, posture: ca.SX, limit_weight: ca.SX) -> ca.SX:
    """H(q) of the module docstring for the joints q[3:] and the preferred ``posture``."""
    lower, upper = rob.joint_limits()
    joints = q[3:]
    cost = 0
    for j, (lo, hi) in enumerate(zip(lower, upper)):
        bounded = bool(np.isfinite(lo) and np.isfinite(hi))
        span = float(hi - lo) if bounded else 1.0
        cost += 0.5 * ((joints[j] - posture[j]) / span) ** 2
        if bounded:
            cost += limit_weight * (span ** 2 / (4 * (joints[j] - lo) * (hi - joints[j])) - 1)
    return cost


def secondary_motion(rob: RobotModel, q: ca.SX, zeta_dot: ca.SX, posture: ca.SX, gain: ca.SX,
                     limit_weight: ca.SX, gain_rate: ca.SX | float = 0.0) -> tuple[ca.SX, ca.SX]:
    """(ζ̇_0, ζ̇_0'): the descent ζ̇_0 = −k_0 V H̄ᵀ ∇_q H and its rate along q̇ = H̄ ζ̇, with k̇_0
    ``gain_rate`` (the desired motion's start from rest runs k_0 on its clock, MODEL §11)."""
    H_bar = rob.symbolic["H_bar"](q)
    descent = -ca.DM(rate_weights(rob)) * ca.mtimes(H_bar.T, ca.gradient(posture_cost(rob, q, posture,
                                                                                     limit_weight), q))
    return gain * descent, gain * ca.jtimes(descent, q, ca.mtimes(H_bar, zeta_dot)) + gain_rate * descent
