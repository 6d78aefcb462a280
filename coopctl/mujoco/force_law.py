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

    U_b = λ_Id + F − K_P e_I − K_I z,     ż = e_I = λ_I − λ_Id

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
    """``K_fi`` [1/s] and ``K_fp`` [–]: scalars (× I) or n_λ × n_λ matrices."""

    K_fi: float | np.ndarray = 40.0
    K_fp: float | np.ndarray = 0.0


def _gain(value: float | np.ndarray, n: int) -> np.ndarray:
    value = np.asarray(value, dtype=float)
    return value * np.eye(n) if value.ndim == 0 else value


class IntegralForceLaw:
    """The law at the control period dt with the measured λ_I: z advanced by backward Euler,
    so that each step's correction already contains that step's measurement."""

    def __init__(self, settings: IntegralForceSettings, n_lambda: int, dt: float):
        self.K_I, self.K_P = _gain(settings.K_fi, n_lambda), _gain(settings.K_fp, n_lambda)
        self.dt = dt
        self.integral = np.zeros(n_lambda)

    def correction(self, e_I: np.ndarray) -> np.ndarray:
        """−K_P e_I − K_I z for this step's measured error e_I = λ_I − λ_Id."""
        self.integral += self.dt * e_I
        return -(self.K_P @ e_I + self.K_I @ self.integral)


def on_model_plant(lambda_0_plus_F: np.ndarray, dt: float, settings: IntegralForceSettings) -> np.ndarray:
    """e_I(t) of the law on the rigid model plant, where λ_I = λ_I⁰ + U_b holds at once, from
    the samples of λ_I⁰ + F along a run (the motion does not depend on U_b): the exact loop
    e_I = (I + K_P)⁻¹(λ_I⁰ + F − K_I z), ż = e_I, z integrated by the trapezoidal rule."""
    n = lambda_0_plus_F.shape[1]
    K_I, K_P = _gain(settings.K_fi, n), _gain(settings.K_fp, n)
    A = np.linalg.inv(np.eye(n) + K_P)
    # z_{k+1} = z_k + dt/2 (e_k + e_{k+1}), e = A (v − K_I z): solve for z_{k+1}
    step = np.linalg.inv(np.eye(n) + dt / 2 * A @ K_I)
    z = np.zeros(n)
    out = np.empty_like(lambda_0_plus_F)
    e = A @ lambda_0_plus_F[0]
    out[0] = e
    for k in range(1, len(lambda_0_plus_F)):
        z = step @ (z + dt / 2 * (e + A @ lambda_0_plus_F[k]))
        e = A @ (lambda_0_plus_F[k] - K_I @ z)
        out[k] = e
    return out
