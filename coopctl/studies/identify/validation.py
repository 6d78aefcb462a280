"""The torque residual on held-out logs: per actuator, the RMS of τ − τ̂ with τ̂ = B¹⁻¹(Y π_b − J_gᵀw)
the torques a set of base parameters predicts from the logged motion (MODEL §4), for the
identified parameters and for the robot file's (the nominal model's)."""
from __future__ import annotations

import numpy as np

from coopctl.studies.identify.regression import Equations


def torque_rms(eq: Equations, base: np.ndarray) -> np.ndarray:
    """Per actuator (τ's order) the RMS of the torque residual over every sample of ``eq``."""
    residual = eq.tau - eq.torques(base)
    return np.sqrt((residual ** 2).mean(axis=0))
