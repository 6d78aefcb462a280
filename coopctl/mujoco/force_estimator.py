"""Online estimate of the robots' base parameters from the measured internal force, for the
internal-force feed-forward (``force_estimator = true`` with ``force_law = "integral"``).

The internal force the robots' own dynamics cause is linear in their base parameters
(SPEC §5's corrected (24), through the robots' equations; identical robots share π_b):

    λ_I⁰ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ (M ζ̈ + C ζ̇ + G + D) = Φ(x_o, q, ζ̇, ζ̈) π_b + (disturbances)
    Φ = S0 R̄(φ)ᵀ [J_1e⁻ᵀ Y_1(q_1, ζ̇_1, ζ̇_1, ζ̈_1); J_2e⁻ᵀ Y_2(q_2, …); …]

with Y_i the robot regressor (``rob.Y``) and S0 R̄(φ)ᵀ = −(WᵀW)⁻¹Wᵀ. What the chain carries is
λ_I = λ_I⁰ + U_b (at its static gain), so y = λ_I − U_b, with U_b the command of the period
the measurement covers, is a linear measurement of π_b. Recursive least squares, per control
step k:

    ζ̈_k = (ζ̇_k − ζ̇_{k−1}) / dt                            (difference quotient)
    Φ_f ← Φ_f + α (Φ_k − Φ_f),  y_f ← y_f + α (y_k − y_f),  α = dt / (T_e + dt)
    n² = 1 + w τ_e tr(Φ_f P Φ_fᵀ),  H = Φ_f / n,  η = y_f / n         (normalisation)
    K = w dt P Hᵀ (I + w dt H P Hᵀ)⁻¹
    π̂ ← π̂ + K (η − H π̂),  P ← P − K H P

from π̂ = the nominal model's base parameters, P = p0 I. The filter (T_e) keeps the chain's
fast force transients and the differencing noise out; w [1/s] weighs the information a
second of data brings. The normalisation bounds what one step can do: no step removes more
than ≈ dt/τ_e of the prediction error, and the huge regressor of a start transient cannot
drive P indefinite (without it the estimate of the paper run with a 10 kg object ran away
within 25 ms). τ_e = 1 ms (one control period) is what was measured best on the paper
scenario; τ_e = 0.1 s converges too slowly there (max ‖e_I‖ after 1 s 1.3 N adaptive,
8.6 N non-adaptive). The
continuous-time form: d(P⁻¹)/dt = w Φ_fᵀΦ_f / n², dπ̂/dt = w P Φ_fᵀ (y_f − Φ_f π̂) / n²,
T_e dΦ_f/dt = Φ − Φ_f, T_e dy_f/dt = y − y_f, n² = 1 + w τ_e tr(Φ_f P Φ_fᵀ). The
feed-forward then uses π̂ in place of the nominal robot parameters; the object's nominal
parameters stay (they do not enter λ_I⁰ except through the motion).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.compiled import compile_functions
from coopctl.kernels import Kernel
from coopctl.linalg import cholesky_solve, symmetric_triple_product


@dataclass(frozen=True)
class EstimatorSettings:
    """``estimator_weight`` w [1/s], ``estimator_prior`` p0, ``estimator_filter`` T_e [s],
    ``estimator_time`` τ_e [s] (no step moves the estimate faster than dt/τ_e of its error)."""

    estimator_weight: float = 1000.0
    estimator_prior: float = 10.0
    estimator_filter: float = 0.01
    estimator_time: float = 0.001


def _regressor_sx(rob, S0: np.ndarray, x_o, qs, zeta_dots, zeta_ddots) -> ca.SX:
    c, s = ca.cos(x_o[3]), ca.sin(x_o[3])
    R = ca.SX.eye(4)
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, s, -s, c
    k = rob.symbolic
    blocks = [ca.mtimes([R, k["J_e_inv"](q).T, k["Y"](q, zd, zd, zdd)])
              for q, zd, zdd in zip(qs, zeta_dots, zeta_ddots)]
    return ca.mtimes(ca.DM(S0), ca.vertcat(*blocks))


def estimator_functions(rob, S0: np.ndarray, m: int) -> list[ca.Function]:
    """``internal_force_regressor`` (x_o, q, ζ̇, ζ̈) → Φ and ``estimator_step`` (x_o, q, ζ̇,
    ζ̈, y, π̂, P, Φ_f, y_f, α, w dt) → (π̂, P, Φ_f, y_f): one step of the filtered recursive
    least squares of the module docstring, as CasADi functions (q, ζ̇, ζ̈ stacked robot by
    robot; P and Φ_f column-major)."""
    n_b, n_l = len(rob.base_names), S0.shape[0]
    x_o = ca.SX.sym("x_o", 4)
    q, zd, zdd = ca.SX.sym("q", 5 * m), ca.SX.sym("zeta_dot", 4 * m), ca.SX.sym("zeta_ddot", 4 * m)
    split5 = [q[5 * i:5 * i + 5] for i in range(m)]
    split4 = [(zd[4 * i:4 * i + 4], zdd[4 * i:4 * i + 4]) for i in range(m)]
    Phi = _regressor_sx(rob, S0, x_o, split5, [a for a, _ in split4], [b for _, b in split4])
    regressor = ca.Function("internal_force_regressor", [x_o, q, zd, zdd], [Phi],
                            ["x_o", "q", "zeta_dot", "zeta_ddot"], ["Phi"], {"cse": True})
    y, b = ca.SX.sym("y", n_l), ca.SX.sym("b", n_b)
    P, Phi_f, y_f = ca.SX.sym("P", n_b, n_b), ca.SX.sym("Phi_f", n_l, n_b), ca.SX.sym("y_f", n_l)
    alpha, weight, steps = ca.SX.sym("alpha"), ca.SX.sym("weight"), ca.SX.sym("steps")
    Phi_new = Phi_f + alpha * (Phi - Phi_f)
    y_new = y_f + alpha * (y - y_f)
    # normalised: a step brings at most about as much information as the estimate already has
    HPHt = symmetric_triple_product(Phi_new.T, P)
    scale = ca.sqrt(1 + steps * weight * ca.trace(HPHt))
    H, target = Phi_new / scale, y_new / scale
    HP = ca.mtimes(H, P)
    innovation = ca.SX.eye(n_l) + weight * HPHt / scale ** 2                     # I + w H P Hᵀ
    gain = weight * cholesky_solve(innovation, HP).T                             # w P Hᵀ (…)⁻¹
    b_new = b + ca.mtimes(gain, target - ca.mtimes(H, b))
    P_new = P - ca.mtimes([gain, H, P])
    P_new = (P_new + P_new.T) / 2
    step = ca.Function("estimator_step", [x_o, q, zd, zdd, y, b, P, Phi_f, y_f, alpha, weight, steps],
                       [b_new, P_new, Phi_new, y_new],
                       ["x_o", "q", "zeta_dot", "zeta_ddot", "y", "b", "P", "Phi_f", "y_f", "alpha",
                        "weight", "steps"], ["b_next", "P_next", "Phi_f_next", "y_f_next"], {"cse": True})
    return [regressor, step]


class InternalForceParameterEstimator:
    """The estimator of the module docstring with its state (π̂, P, Φ_f, y_f), stepped by
    one compiled function (cached under the project's build folder)."""

    def __init__(self, rob, S0: np.ndarray, b_nominal: np.ndarray, dt: float,
                 settings: EstimatorSettings | None = None, m: int = 2):
        settings = settings or EstimatorSettings()
        self.rob, self.S0, self.dt, self.m = rob, S0, dt, m
        self.b = np.array(b_nominal, dtype=float)
        self.P = settings.estimator_prior * np.eye(len(self.b))
        self.blend = dt / (settings.estimator_filter + dt)
        self.weight = settings.estimator_weight * dt
        self.steps = settings.estimator_time / dt
        self.previous_zeta_dot: np.ndarray | None = None
        # the filters start at zero: the first samples, while the chain takes up the first
        # command, then weigh little
        self.y_f = np.zeros(S0.shape[0])
        self.Phi_f = np.zeros((S0.shape[0], len(self.b)))
        digest = hashlib.sha256(S0.tobytes()).hexdigest()[:8]
        compiled = compile_functions(f"estimator_{rob.name}_m{m}_{digest}", estimator_functions(rob, S0, m))
        self._regressor = Kernel(compiled["internal_force_regressor"])
        self._step = Kernel(compiled["estimator_step"])

    def regressor(self, x_o, q, zeta_dot, zeta_ddot) -> np.ndarray:
        """Φ (n_λ × n_b) at the measured state and accelerations (q: m × 5, ζ̇, ζ̈: m × 4)."""
        return self._regressor(x_o, np.ravel(q), np.ravel(zeta_dot), np.ravel(zeta_ddot))

    def update(self, x_o, q, zeta_dot, lambda_I, U_b_applied,
               zeta_ddot: np.ndarray | None = None) -> np.ndarray:
        """One control step with its measurements; returns π̂_b. ``zeta_ddot``: the
        accelerations where a plant knows them (the model plant), else the difference
        quotient of ζ̇."""
        if zeta_ddot is None:
            if self.previous_zeta_dot is None:
                self.previous_zeta_dot = np.array(zeta_dot, dtype=float)
                return self.b
            zeta_ddot = (zeta_dot - self.previous_zeta_dot) / self.dt
            self.previous_zeta_dot = np.array(zeta_dot, dtype=float)
        y = lambda_I - U_b_applied
        self.b, self.P, self.Phi_f, self.y_f = self._step(
            x_o, np.ravel(q), np.ravel(zeta_dot), np.ravel(zeta_ddot), y, self.b, self.P,
            self.Phi_f, self.y_f, self.blend, self.weight, self.steps)
        return self.b
