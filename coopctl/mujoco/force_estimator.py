"""Online estimate of the robots' base parameters from the measured internal force, for the
internal-force feed-forward (``force_estimator = true`` with ``force_law = "integral"``).

The internal force the robots' own dynamics cause is linear in their base parameters
(MODEL §5's corrected (24), through the robots' equations; robots of one model share π_b,
π_b stacks the base parameters of each distinct model of the team):

    λ_I⁰ = −(WᵀW)⁻¹ Wᵀ J_e⁻ᵀ (M ζ̈ + C ζ̇ + G + D) = Φ(x_o, q, ζ̇, ζ̈) π_b + (disturbances)
    Φ π_b = S(x_o) [J_1e⁻ᵀ Y_1(q_1, ζ̇_1, ζ̇_1, ζ̈_1) π_b,k(1); J_2e⁻ᵀ Y_2(q_2, …) π_b,k(2); …]

with Y_i robot i's regressor (``rob.Y``), k(i) its model and S(x_o) = −(WᵀW)⁻¹Wᵀ the wrist
sensors' map. What the chain carries is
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

from collections.abc import Sequence

import casadi as ca
import numpy as np

from coopctl.compiled import compile_functions
from coopctl.coupled import N_OBJECT, Team
from coopctl.kernels import Kernel
from coopctl.linalg import cholesky_solve, symmetric_triple_product
from coopctl.scenario import ForceLaw


def _regressor_sx(team: Team, S: ca.SX, qs, zeta_dots, zeta_ddots) -> ca.SX:
    """Φ: per robot S_i J_ie⁻ᵀ Y_i on the columns of its model's base parameters."""
    offsets = team.base_offsets
    Phi = ca.SX.zeros(S.shape[0], offsets[-1])
    for i, (rob, q, zd, zdd) in enumerate(zip(team.robots, qs, zeta_dots, zeta_ddots)):
        k = team.group[i]
        block = ca.mtimes([S[:, N_OBJECT * i:N_OBJECT * (i + 1)], rob.symbolic["J_e_inv"](q).T,
                           rob.symbolic["Y"](q, zd, zd, zdd)])
        Phi[:, offsets[k]:offsets[k + 1]] += block
    return Phi


def estimator_functions(team: Team, sensor_map: ca.Function) -> list[ca.Function]:
    """``internal_force_regressor`` (x_o, q, ζ̇, ζ̈) → Φ and ``estimator_step`` (x_o, q, ζ̇,
    ζ̈, y, π̂, P, Φ_f, y_f, α, w dt, τ_e/dt) → (π̂, P, Φ_f, y_f): one step of the filtered
    recursive least squares of the module docstring, as CasADi functions (q, ζ̇, ζ̈ stacked
    robot by robot; P and Φ_f column-major); ``sensor_map`` x_o → S."""
    n_b, n_l = team.base_offsets[-1], sensor_map.size1_out(0)
    n_q, n_z = team.dims.coordinates, team.dims.quasi_velocities
    m = team.m
    x_o = ca.SX.sym("x_o", N_OBJECT)
    q, zd, zdd = ca.SX.sym("q", n_q * m), ca.SX.sym("zeta_dot", n_z * m), ca.SX.sym("zeta_ddot", n_z * m)
    Phi = _regressor_sx(team, sensor_map(x_o), [q[n_q * i:n_q * (i + 1)] for i in range(m)],
                        [zd[n_z * i:n_z * (i + 1)] for i in range(m)],
                        [zdd[n_z * i:n_z * (i + 1)] for i in range(m)])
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
    one compiled function (cached in the user cache) whose buffers hold the state: a step
    writes the measurements in, runs the code and copies the next state over the current."""

    def __init__(self, team: Team, sensor_map: ca.Function, nominal: Sequence[np.ndarray],
                 dt: float, settings: ForceLaw):
        """``nominal``: each robot's nominal standard parameters (π̂(0) is each model's base
        parameters of its first robot's)."""
        self.team, self.dt = team, dt
        stem = f"estimator_{'_'.join(rob.name for rob in team.models)}_m{team.m}"
        compiled = compile_functions(stem, estimator_functions(team, sensor_map))
        self._regressor = Kernel(compiled["internal_force_regressor"])
        self._step = Kernel(compiled["estimator_step"])
        (self._x_o, self._q, self._zeta_dot, self._zeta_ddot, self._y, self._b, self._P, self._Phi_f,
         self._y_f, alpha, weight, steps) = self._step.inputs
        self._next = self._step.outputs                     # π̂, P, Φ_f, y_f after the step
        b = team.full_parameters(nominal, np.zeros(0), [])
        self._b[:] = b
        self._P[:] = (settings.estimator_prior * np.eye(len(b))).ravel(order="F")
        # the filters start at zero: the first samples, while the chain takes up the first
        # command, then weigh little
        self._Phi_f[:], self._y_f[:] = 0.0, 0.0
        alpha[0] = dt / (settings.estimator_filter + dt)
        weight[0] = settings.estimator_weight * dt
        steps[0] = self.steps = settings.estimator_time / dt
        self._started = False
        # where write_standard_parameters puts which base parameter: robot i's standard
        # parameters in column i, each base parameter of its model on the one leading it
        n_standard, offsets = team.dims.standard, team.base_offsets
        positions, sources = [], []
        for i, k in enumerate(team.group):
            rob = team.models[k]
            marked = rob.from_base(np.arange(1, rob.dims.base + 1))       # j + 1 where b_j goes
            where = np.flatnonzero(marked)
            positions.append(i * n_standard + where)
            sources.append(offsets[k] + marked[where].astype(int) - 1)
        self._positions, self._sources = np.concatenate(positions), np.concatenate(sources)

    @property
    def b(self) -> np.ndarray:
        """π̂_b now (a view, updated by every step)."""
        return self._b

    @property
    def P(self) -> np.ndarray:
        return self._P.reshape(len(self._b), len(self._b), order="F")

    def write_standard_parameters(self, target: np.ndarray) -> None:
        """Each robot's standard parameters with the dynamics of the estimate, into ``target``
        (standard × m, column-major flat, as the closed loop's ``robot_nominal`` block):
        the base parameters on the standard ones that lead them, the rest zero."""
        target[:] = 0.0
        target[self._positions] = self._b[self._sources]

    def regressor(self, x_o, q, zeta_dot, zeta_ddot) -> np.ndarray:
        """Φ (n_λ × n_b) at the measured state and accelerations (q: m × 5, ζ̇, ζ̈: m × 4)."""
        return self._regressor(x_o, np.ravel(q), np.ravel(zeta_dot), np.ravel(zeta_ddot))

    def update(self, x_o, q, zeta_dot, lambda_I, U_b_applied,
               zeta_ddot: np.ndarray | None = None) -> np.ndarray:
        """One control step with its measurements; returns π̂_b (:attr:`b`). ``zeta_ddot``:
        the accelerations where a plant knows them (the model plant), else the difference
        quotient of ζ̇ (the first call only records ζ̇)."""
        if zeta_ddot is None:
            if not self._started:
                self._started = True
                self._zeta_dot[:] = np.ravel(zeta_dot)
                return self._b
            np.subtract(np.ravel(zeta_dot), self._zeta_dot, out=self._zeta_ddot)
            self._zeta_ddot /= self.dt
        else:
            self._zeta_ddot[:] = np.ravel(zeta_ddot)
        self._x_o[:], self._q[:], self._zeta_dot[:] = x_o, np.ravel(q), np.ravel(zeta_dot)
        np.subtract(lambda_I, U_b_applied, out=self._y)
        self._step.evaluate()
        for state, following in zip((self._b, self._P, self._Phi_f, self._y_f), self._next):
            state[:] = following
        return self._b
