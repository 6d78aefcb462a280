"""An internal-force law that works with *measured* internal forces (``force_law = "integral"``).

Why the paper's law cannot: (17) ``U_b = λ_Id − K_f e_I + F`` with K_f = 5000 relies on the
rigid model's force loop ``λ_I = λ_I⁰ + U_b``, which holds *at once*: there the loop is an
algebraic equation with the solution ``e_I = (I + K_f)⁻¹ (λ_I⁰ + F)``. A real chain of robots
and object is compliant: a commanded internal force appears in the measurement only after the
contacts and grasps have deformed, over milliseconds (and partly, with cross-coupling, within
one sample). Closing a static gain of 5000 around such a lag — and around the one-sample delay
of any digital loop — has a loop gain of thousands at frequencies where the phase has long
turned: it diverges within milliseconds.

The law here keeps the structure (feed-forward plus feedback) but lets each part do what it
can on a compliant plant:

    U_b = λ_Id + F − K_P ē_I − K_I z,     ż = ē_I,     T_f dē_I/dt + ē_I = e_I = λ_I − λ_Id

- F, the feed-forward of the κ setting — ``model``: F = −Ẑ(U_a − Ĉ*ẋ_o − Ĝ* − D̂), the nominal
  model's prediction of the internal force the motion causes, which carries most of the
  squeeze dynamics without any loop;
- the integral of the (filtered) measured error removes what the nominal model gets wrong
  (wrong masses, the unknown disturbances): slow, so that at its crossover (≈ K_I rad/s) the
  plant's force response is still its static gain, which is 1 (at rest the chain carries
  exactly λ_I⁰ + U_b), and the compliance lag and the sample delay cost little phase;
- an optional proportional part K_P (dimensionless, < 1 keeps the high-frequency loop gain
  below one) and a first-order measurement filter T_f (0: none).

State: z (n_λ) and, when T_f > 0, ē_I (n_λ); both start at 0. Parameters (scenario keys of
``[controller]``): ``force_law = "integral"``, ``K_fi`` (K_I, 1/s), ``K_fp`` (K_P), ``force_filter``
(T_f, s); K_f is not used by this law.

On the rigid model plant, λ_I = λ_I⁰ + U_b holds exactly, so the closed loop gains the states
z (and ē_I) with
    T_f > 0:  ż = ē_I,  dē_I/dt = (λ_I⁰ + F − K_P ē_I − K_I z − ē_I) / T_f   (no algebraic loop)
    T_f = 0:  ē_I = e_I = (I + K_P)⁻¹ (λ_I⁰ + F − K_I z),  ż = e_I.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FORCE_LAWS = ("paper", "integral")


@dataclass(frozen=True)
class IntegralForceSettings:
    """``K_fi`` [1/s], ``K_fii`` [1/s²] and ``K_fp`` [–] (scalars × I, or n_λ × n_λ),
    ``force_filter`` T_f [s]."""

    K_fi: float | np.ndarray = 40.0
    K_fii: float | np.ndarray = 0.0
    K_fp: float | np.ndarray = 0.0
    force_filter: float = 0.0


class IntegralForceLaw:
    """The discrete-time law at the control period dt: backward-Euler filter and integrator,
    so that the correction at a step already uses that step's measurement."""

    def __init__(self, settings: IntegralForceSettings, n_lambda: int, dt: float):
        self.settings = settings
        def matrix(value):
            value = np.asarray(value, dtype=float)
            return value * np.eye(n_lambda) if value.ndim == 0 else value
        self.K_I, self.K_II, self.K_P = (matrix(v) for v in (settings.K_fi, settings.K_fii, settings.K_fp))
        self.dt = dt
        self.blend = dt / (settings.force_filter + dt)
        self.filtered = np.zeros(n_lambda)
        self.integral = np.zeros(n_lambda)
        self.double_integral = np.zeros(n_lambda)

    def correction(self, e_I: np.ndarray) -> np.ndarray:
        """−K_P ē_I − K_I z₁ − K_II z₂ after this step's measured error e_I = λ_I − λ_Id."""
        self.filtered += self.blend * (e_I - self.filtered)
        self.integral += self.dt * self.filtered
        self.double_integral += self.dt * self.integral
        return -(self.K_P @ self.filtered + self.K_I @ self.integral + self.K_II @ self.double_integral)
