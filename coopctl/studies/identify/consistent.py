"""A physically consistent fit of the standard parameters (optional extra ``identify``: cvxpy
and an open-source conic solver, Clarabel, else SCS).

Least squares estimates the base parameters b = P π; it may give a b that no rigid bodies
have, and it says nothing of the combinations P does not see. This fit chooses standard
parameters π with

    minimise  ‖R (P π − b̂)‖² + λ ‖(π − π₀) / s‖²
    subject to  J_i(π) ⪰ δ I  for every rigid body i,   armatures ≥ 0,   damping ≥ 0

(Wensing, Kim, Slotine 2017) — within the parameters the robot file's form can state
(:class:`Form`: tied parameters equal, the others it cannot state at its values) — accepted when every body passes the robot file's own check
(a solver's inaccurate optimum too; armatures and damping a solver leaves at −1e-10 are set
to 0): R the information root of the weighted least-squares fit (a
deviation of one standard deviation in any direction costs 1), b̂ its estimate, π₀ the robot
file's parameters and s their scales (per body and kind — mass, first moments, inertias — the
largest of the robot file's values of that kind, :func:`scales`);
λ = 1 weighs a deviation of one scale as one standard deviation of the data, so the robot
file's values decide where the data do not excite a direction and nowhere else (λ is raised
to :data:`PRIOR_FLOOR` of the data's strongest direction when the data are far more precise,
so that the solver still sees it). J_i is body i's pseudo-inertia

    J = [[½ tr(I) 1 − I, h], [hᵀ, m]]   (I about the frame origin, h = m c),

positive semi-definite exactly when the body's mass is non-negative and its inertia about
its mass centre satisfies the triangle inequality; δ = :data:`MARGIN` keeps it clear of the
boundary the robot file's check (:func:`coopctl.model_format.inertial.check_physical`) refuses,
and |h| ≤ ½ MAX_OFFSET m keeps the mass centre within that check's bound (a massless wheel's
near-zero mass would otherwise put it kilometres away).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from coopctl.model.robot import RobotModel
from coopctl.model_format.errors import CoopctlError, InputError
from coopctl.model_format.inertial import MAX_OFFSET, STANDARD_PARAMETERS, check_physical, implied_parameters
from coopctl.studies.identify.least_squares import Fit

INSTALL_HINT = "the physically consistent fit needs cvxpy and a conic solver: pip install 'coopctl[identify]'"
MARGIN = 1e-8
"""kg, kg m²: how far inside the cone each pseudo-inertia is kept — above the solver's accuracy
(a flat disc sits on the triangle inequality's boundary), below any second moment that
matters to a motion."""
PRIOR_FLOOR = 1e-16
SOLVER_OPTIONS = {"CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "max_iter": 500},
                  "SCS": {"eps": 1e-9, "max_iters": 100000}}
"""Tolerances below the defaults' 1e-8: the weakly excited directions weigh 1e-8 of the
strongest in the objective, and they must be solved too."""
_KINDS = {"m": ("m",), "first": ("mx", "my", "mz"), "inertia": ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")}


@dataclass(frozen=True)
class Form:
    """What a robot file's form can state of the standard parameters: ``tied`` pairs (i, j)
    it gives one value (an ``[arm]`` robot file's one ``[wheel]`` table for both wheels), and
    ``fixed`` parameters it cannot give at all (kept at the robot file's values)."""

    tied: tuple[tuple[int, int], ...] = ()
    fixed: tuple[int, ...] = ()

    def basis(self, n: int) -> np.ndarray:
        """The n × k map of the form's free coordinates to the scaled change x of the n
        standard parameters (π = π₀ + s ∘ x: tied parameters, of equal π₀ and s, move as one)."""
        second = {j: i for i, j in self.tied}
        free = [k for k in range(n) if k not in second and k not in self.fixed]
        T = np.zeros((n, len(free)))
        for column, k in enumerate(free):
            T[k, column] = 1.0
        for j, i in second.items():
            T[j] = T[i]
        return T


@dataclass(frozen=True)
class ConsistentFit:
    """The standard parameters of the fit, their base parameters, the solver and its status."""

    standard: np.ndarray
    base: np.ndarray
    solver: str
    status: str


def available() -> bool:
    """Whether cvxpy and a solver of its that takes semi-definite constraints are installed."""
    try:
        import cvxpy as cp
    except ImportError:
        return False
    return bool({"CLARABEL", "SCS"} & set(cp.installed_solvers()))


def _rigid_bodies(rob: RobotModel) -> dict[str, list[str]]:
    return {body: names for body, names in rob.body_parameter_names.items() if set(names) <= set(STANDARD_PARAMETERS)}


def _full(names: list[str]) -> np.ndarray:
    """The 10 × k map of a body's k parameters to all 10 (:func:`implied_parameters`)."""
    columns = []
    for k in range(len(names)):
        values = implied_parameters(dict(zip(names, np.eye(len(names))[k])))
        columns.append([values[p] for p in STANDARD_PARAMETERS])
    return np.array(columns).T


def scales(rob: RobotModel, nominal: np.ndarray) -> np.ndarray:
    """Per standard parameter its scale s: the largest of the robot file's values of its body
    and kind (a joint's armature and damping each their own kind); where those are all 0 (a
    massless wheel's mass and first moments), the median of the other bodies' scales of that
    kind, else 1."""
    index = {name: k for k, name in enumerate(rob.standard_names)}
    groups: dict[str, list[list[int]]] = {}
    for body, names in rob.body_parameter_names.items():
        kinds = _KINDS.items() if set(names) <= set(STANDARD_PARAMETERS) else [(n, [n]) for n in names]
        for kind, members in kinds:
            found = [index[f"{body}.{p}"] for p in names if p in members]
            if found:
                groups.setdefault(kind, []).append(found)
    out = np.ones(rob.dims.standard)
    for members in groups.values():
        largest = [float(np.abs(nominal[m]).max()) for m in members]
        given = [v for v in largest if v > 0]
        for m, value in zip(members, largest):
            out[m] = value if value > 0 else (float(np.median(given)) if given else 1.0)
    return out


def least_change(rob: RobotModel, base: np.ndarray, nominal: np.ndarray | None = None,
                 form: Form = Form()) -> np.ndarray:
    """The standard parameters of ``form`` nearest ``nominal`` (the robot file's by default),
    in units of their :func:`scales`, whose base parameters are nearest ``base`` (``base``
    itself when the form can have it; physical or not)."""
    nominal = rob.standard_defaults() if nominal is None else nominal
    s = scales(rob, nominal)
    T = form.basis(rob.dims.standard)
    return nominal + s * (T @ np.linalg.lstsq(rob.base_map * s @ T, base - rob.base_map @ nominal, rcond=None)[0])


def consistent_fit(rob: RobotModel, fit: Fit, nominal: np.ndarray | None = None,
                   form: Form = Form()) -> ConsistentFit:
    """The fit of the module docstring; without cvxpy, an error that says what to install."""
    try:
        import cvxpy as cp
    except ImportError:
        raise CoopctlError(INSTALL_HINT) from None
    solvers = [s for s in ("CLARABEL", "SCS") if s in cp.installed_solvers()]
    if not solvers:
        raise CoopctlError(INSTALL_HINT)
    nominal = rob.standard_defaults() if nominal is None else nominal
    s = scales(rob, nominal)
    P = rob.base_map
    norm = np.linalg.norm(fit.information_root, 2)
    R = fit.information_root / norm
    prior = max(1.0 / norm ** 2, PRIOR_FLOOR)
    # in units of the scales: π = π₀ + s ∘ x; the objective divided by its value at the least
    # change of π₀ that has the estimate's base parameters (its optimum if that is physical),
    # so that the solver's tolerances are relative to the optimum's size
    T = form.basis(rob.dims.standard)
    z = cp.Variable(T.shape[1])
    x = T @ z if form.tied or form.fixed else z       # as before forms: a product by I reaches the solver worse posed
    pi = nominal + cp.multiply(s, x)
    change = (least_change(rob, fit.estimate, nominal, form) - nominal) / s
    size = prior * float(change @ change) or 1.0
    objective = (cp.sum_squares(R @ (P @ pi) - R @ fit.estimate) + prior * cp.sum_squares(x)) / size
    index = {name: k for k, name in enumerate(rob.standard_names)}
    constraints = []
    for body, names in _rigid_bodies(rob).items():
        full = _full(names) @ pi[[index[f"{body}.{p}"] for p in names]]
        m, h = full[0], full[1:4]
        Ixx, Ixy, Ixz, Iyy, Iyz, Izz = (full[k] for k in range(4, 10))
        half_trace = (Ixx + Iyy + Izz) / 2
        J = cp.Variable((4, 4), PSD=True)
        rows = [[half_trace - Ixx, -Ixy, -Ixz, h[0]], [-Ixy, half_trace - Iyy, -Iyz, h[1]],
                [-Ixz, -Iyz, half_trace - Izz, h[2]], [h[0], h[1], h[2], m]]
        constraints += [J[i, j] == rows[i][j] - (MARGIN if i == j else 0.0) for i in range(4) for j in range(i, 4)]
        constraints += [cp.abs(h) <= MAX_OFFSET / 2 * m]
    joints = [k for k, name in enumerate(rob.standard_names) if name.endswith((".Ia", ".fv"))]
    if joints:
        constraints.append(pi[joints] >= 0)
    problem = cp.Problem(cp.Minimize(objective), constraints)
    status = "not solved"
    for solver in solvers:
        try:
            with warnings.catch_warnings():             # an inaccurate optimum is checked below
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, **SOLVER_OPTIONS.get(solver, {}))
        except cp.error.SolverError as error:
            status = f"{solver}: {error}"
            continue
        status = problem.status
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            standard = nominal + s * (T @ np.asarray(z.value, dtype=float))
            standard[joints] = np.maximum(standard[joints], 0.0)      # a solver's −1e-10
            if _physical(rob, standard):
                return ConsistentFit(standard, P @ standard, solver, status)
            status = f"{solver}: {status}, but a body is not physical"
    raise CoopctlError(f"the physically consistent fit failed ({status})")


def _physical(rob: RobotModel, standard: np.ndarray) -> bool:
    """Whether every rigid body passes the robot file's check (within its tolerance)."""
    try:
        for body, inertial in rob.inertials(standard).items():
            if body in _rigid_bodies(rob):
                check_physical(inertial, None, body)
    except InputError:
        return False
    return True
