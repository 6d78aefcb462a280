"""An internal-force law that works with *measured* internal forces (``force_law = "integral"``).

Why the paper's law cannot: (17) ``U_b = λ_Id − K_f e_I + F`` with K_f = 5000 relies on the
rigid model's force loop ``λ_I = λ_I⁰ + U_b``, which holds *at once*; there the loop is an
algebraic equation with the solution ``e_I = (I + K_f)⁻¹ (λ_I⁰ + F)``. In a chain with any
compliance a commanded internal force appears in the measurement only as the chain deforms.
On the MuJoCo plant (contacts and grasps with a 1 ms time constant) a step of U_b appears in
the shear and bending within 1–2 ms, but in the compression and the vertical shear only
after ≈ 10 ms, overshooting by 35–45 % at 12–20 ms (a mode near 170 rad/s, damping ≈ 0.3).
Compression is produced by yawing the platforms: the gripper force is radial to the arm and
reaches the platform at the mount point, d ahead of the axle, so the chain's compliance works
against an equivalent mass I_z/d² ≈ 31/0.09 ≈ 340 kg. A static gain of 5000 around such a
response (and the sample delay of a digital loop) diverges within milliseconds.

The law keeps the structure (feed-forward plus feedback) and gives each part what it can do:

    U_b = λ_Id + F(π̂) − K_P e_I − K_I z,     ż = e_I = λ_I − λ_Id    (z(0) = 0)

- F(π̂), the κ ``model`` feed-forward F = −Ẑ(U_a − Ĉ*ẋ_o − Ĝ* − D̂), the prediction of the
  internal force the motion causes, evaluated with the robots' base parameters π̂ estimated
  online from the measured internal force (:mod:`coopctl.mujoco.force_estimator`; the
  nominal ones with ``force_estimator = false``). It carries the squeeze: the internal force
  the robots' own inertia causes is large (≈ 90 N in compression here while the platforms
  turn), and no loop on this plant is fast enough to follow it;
- integral action on the measured error removes what the feed-forward still gets wrong
  (disturbances, the object's nominal parameters in the predicted motion), slowly enough
  that at its crossover (≈ K_I rad/s) the chain's force response is still its static gain,
  1 (at rest the chain carries exactly λ_I⁰ + U_b). At the slowest channel's mode the loop
  gain is K_I/(2ζω_n): K_I = 40 s⁻¹ makes it ≈ 0.4 (on MuJoCo the paper run still runs at
  K_I = 80 and diverges at 100, near where that estimate puts the limit);
- an optional proportional part K_P (dimensionless; keep it below 1: the high-frequency loop
  gain).

Scenario keys (``[controller]``, :class:`coopctl.scenario.ForceLaw`): ``force_law = "paper" |
"integral"``; ``K_fi`` (K_I, 1/s, default 40) and ``K_fp`` (K_P, default 0), each a number
(× I), a list (diagonal) or an n_λ × n_λ matrix; ``force_estimator`` (default true) with
``estimator_weight``, ``estimator_prior``, ``estimator_filter``, ``estimator_time`` (see the
estimator); ``kappa = "model"`` is implied (K_f is not used by this law).

On the rigid model plant (λ_I = λ_I⁰ + U_b at once) the closed loop gains the state z, with
e_I = (I + K_P)⁻¹(λ_I⁰ + F(π̂) − K_I z), ż = e_I, and the estimator's states fed with
y = λ_I − U_b = λ_I⁰ and the model's ζ̈. With K_P = 0 there is no algebraic loop.

Measured on MuJoCo (paper scenario, 10 s, max ‖e_I‖ after 1 s): without the estimator
(nominal feed-forward) the error is (d/dt)(λ_I⁰ + F)/K_I, 6.9 N adaptive and 5.1 N
non-adaptive, because the nominal platform and wheel yaw inertia is 16 kg m² instead of 31
(the rigid model plant's loop, :func:`on_model_plant`, gives the same to 5 %: tested). With
the estimator it is 0.48 N adaptive and 1.3 N non-adaptive. In the non-adaptive run the
feed-forward's predicted motion, built from the nominal object and without disturbances, is
what remains wrong. ``paper_mass_switch`` (a 10 kg object from t = 0) does not run with
measured forces under this law: the grippers leave their grasp points (closure residual
beyond 1e-4) within 0.07 s, with or without the estimator; with the closure bound lifted
the run diverges within 0.3 s.
"""
from __future__ import annotations

import numpy as np

from coopctl.scenario import ForceLaw


class IntegralForceLaw:
    """The law at the control period dt with the measured λ_I: z advanced by backward Euler,
    so that each step's correction already contains that step's measurement."""

    def __init__(self, settings: ForceLaw, dt: float):
        self.K_I, self.K_P = np.asarray(settings.K_fi, dtype=float), np.asarray(settings.K_fp, dtype=float)
        n_lambda = len(self.K_I)
        self.dt = dt
        self.integral = np.zeros(n_lambda)
        # [K_P  K_I] acting on [e_I; z] in one product
        self._gains = -np.hstack([self.K_P, self.K_I])
        self._stacked = np.zeros(2 * n_lambda)

    def correction(self, e_I: np.ndarray) -> np.ndarray:
        """−K_P e_I − K_I z for this step's measured error e_I = λ_I − λ_Id."""
        n = len(self.integral)
        self.integral += self.dt * e_I
        self._stacked[:n], self._stacked[n:] = e_I, self.integral
        return self._gains @ self._stacked


def on_model_plant(lambda_0_plus_F: np.ndarray, dt: float, settings: ForceLaw) -> np.ndarray:
    """e_I(t) of the law on the rigid model plant, where λ_I = λ_I⁰ + U_b holds at once, from
    the samples of λ_I⁰ + F along a run (the motion does not depend on U_b): the exact loop
    e_I = (I + K_P)⁻¹(λ_I⁰ + F − K_I z), ż = e_I, z integrated by the trapezoidal rule."""
    n = lambda_0_plus_F.shape[1]
    K_I, K_P = np.asarray(settings.K_fi, dtype=float), np.asarray(settings.K_fp, dtype=float)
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
