"""The control law on its own, as a compiled step function (MODEL §5), for users who close
the loop on another simulator or on real robots.

``Controller(description)`` takes gains, grasps, the nominal model and the desired motion
from a controller description (:class:`~coopctl.control.description.ControllerDescription`,
or a scenario's: ``Controller(load_scenario("paper"))``) and nothing of the plant;
:meth:`Controller.step` maps the time, the measured object pose and
velocity, the robots' configurations, the estimate ϑ̂ and the measured internal force λ_I
to the torques and the estimate's rate, which the caller integrates.

One compiled function does the whole step: the desired motion at t (x_od integrated from
the previous call's time by Gauss–Legendre quadrature, ẋ_od and ẍ_od in closed form) and
the law. What the controller carries from call to call is its *state*
(:func:`controller_state_layout`: the previous call's t and x_od), an input of the compiled
step that returns the next state as an output. The integral force law for measured forces
(``force_law = "integral"``, :mod:`coopctl.control.force_law`) carries its own there — z, the
estimator's π̂, P, Φ_f, y_f, the time of its last sample and, for the estimator's
difference quotient and measurement, that sample's ζ̇ and U_b — and advances it by the
call interval (:func:`integral_law_step`: repeats and steps back change nothing, a gap of
more than :data:`~coopctl.control.force_law.LAW_GAP_PERIODS` periods restarts the sampling); its
estimator also needs the robots' measured quasi-velocities ζ̇. Every input and output of
the compiled step is a numpy array bound once (a ``FunctionBuffer``): a step copies the
arguments in, runs the compiled code, and copies the outputs out, with no casadi call
machinery. A controller owns these buffers and its state: use one per thread.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.control.description import ControllerDescription
from coopctl.control.law import tracking
from coopctl.control.structure import ControllerStructure, controller_structure
from coopctl.control.force_law import LAW_GAP_PERIODS, robot_force_regressor
from coopctl.control.null_space import secondary_motion
from coopctl.symbolic.kernel import Kernel
from coopctl.symbolic.layout import Layout


def per_robot(vector: ca.SX, sizes: Sequence[int]) -> list[ca.SX]:
    """The robots' vectors of one stacked vector (robot after robot, each its own size)."""
    starts = np.cumsum([0, *sizes])
    return [vector[int(a):int(b)] for a, b in zip(starts[:-1], starts[1:])]


def desired_now(structure: ControllerStructure, t: ca.SX, x_od: ca.SX, P: dict[str, ca.SX]) -> ca.SX:
    """[x_od; ẋ_od; ẍ_od] at t in the task space from the integrated x_od = [p; φ]: the
    ``spatial6`` pose adds the tilt (:meth:`~coopctl.control.desired_motion.DesiredMotion.spatial`)."""
    if structure.task.spatial:
        return ca.vertcat(*structure.desired.spatial(t, x_od, P["desired"]))
    return ca.vertcat(x_od, *structure.desired.symbolic(t, P["desired"]))


def posture_gains(structure: ControllerStructure, t: ca.SX, P: dict[str, ca.SX]) -> tuple[ca.SX, ca.SX]:
    """(k_0 σ̇(t), k_0 σ̈(t)): the secondary motion's gain on the desired motion's clock, so that
    a start from rest starts the null space from rest too (MODEL §11); k_0 without a start."""
    _, rate, acceleration = structure.desired.clock(t, P["desired"])
    return P["posture_gain"] * rate, P["posture_gain"] * acceleration


def secondary_motions(structure: ControllerStructure, kin, t: ca.SX, P: dict[str, ca.SX]) -> list:
    """(ζ̇_0, ζ̇_0') of each redundant robot (None for a square one), MODEL §11."""
    gain, gain_rate = posture_gains(structure, t, P)
    return [secondary_motion(robot.rob, robot.q, robot.zeta_dot, P["posture"][i], gain, P["limit_weight"],
                             gain_rate) if robot.redundant else None
            for i, robot in enumerate(kin.robots)]


def _tracked_motion(structure: ControllerStructure, x_o: ca.SX, xdot_o: ca.SX, q: ca.SX, zeta_dot: ca.SX | None,
                    theta_hat: ca.SX, t: ca.SX, desired: ca.SX, P: dict[str, ca.SX]) -> tuple:
    """What every force law's step starts from: the kinematics at the measured state (the
    robots' stacked q and, for redundant robots, ζ̇), the tracking of [x_od; ẋ_od; ẍ_od]
    (paper (13)), the motion's law (16) and ẍ_od."""
    task, team = structure.task, structure.team
    n, n_pose = task.size, task.pose_size
    x_od, xdot_od, xddot_od = desired[:n_pose], desired[n_pose:n_pose + n], desired[n_pose + n:]
    nus = None
    if any(structure.redundant):
        nus = [nu if redundant else None for nu, redundant in
               zip(per_robot(zeta_dot, [r.dims.quasi_velocities for r in team.robots]), structure.redundant)]
    kin = structure.kinematics(x_o, xdot_o, per_robot(q, [r.dims.coordinates for r in team.robots]), nus)
    trk = tracking(task, x_o, xdot_o, x_od, xdot_od, xddot_od, P["K_o"])
    null = {} if nus is None else {
        "secondary": secondary_motions(structure, kin, t, P), "K_n": P["null_gain"],
        "null_inertias": [robot.rob.symbolic["M1"](robot.q, p) if robot.redundant else None
                          for robot, p in zip(kin.robots, P["robot_nominal"])]}
    return kin, trk, structure.law.motion(kin, trk, theta_hat, P["K_p"], P["gamma"], **null), xddot_od


def _law_outputs(structure: ControllerStructure, kin, trk, motion, U_b: ca.SX, kappa: ca.SX) -> list[ca.SX]:
    """τ, ϑ̂̇, U_a, U_b, e_o, r, κ: the step's outputs (:data:`STEP_OUTPUTS`) once U_b is known."""
    law = structure.law
    U = law.generalized_input(kin, motion.U_a, U_b)
    return [ca.vertcat(*law.torques(kin, U)), motion.theta_hat_dot, motion.U_a, U_b, trk.e_o, trk.r, kappa]


def step_input_sizes(structure: ControllerStructure) -> dict[str, int]:
    """The measured inputs of the step and their sizes: x_o, ẋ_o, the robots' q stacked, ϑ̂,
    λ_I, and their ζ̇ stacked when a robot is redundant or the integral law estimates."""
    team, task = structure.team, structure.task
    sizes = {"x_o": task.pose_size, "xdot_o": task.size, "q": sum(r.dims.coordinates for r in team.robots),
             "theta_hat": len(structure.base.kept), "lambda_I": structure.n_lambda}
    if any(structure.redundant) or (structure.integral is not None and structure.integral.estimator):
        sizes["zeta_dot"] = sum(r.dims.quasi_velocities for r in team.robots)
    return sizes


def controller_function(structure: ControllerStructure) -> ca.Function:
    """(x_o, ẋ_o, q, [ζ̇,] ϑ̂, λ_I measured, t, [x_od; ẋ_od; ẍ_od], P) → τ, ϑ̂̇, U_a, U_b, e_o, r,
    κ: paper (13), (16)–(18) with the measured λ_I in U_b = λ_Id − K_f e_I + F (the integral
    law, which has a state, is :func:`integral_law_step`)."""
    law, task = structure.law, structure.task
    measured = {name: ca.SX.sym(name, size) for name, size in step_input_sizes(structure).items()}
    t, desired = ca.SX.sym("t"), ca.SX.sym("desired", task.pose_size + 2 * task.size)
    P_vec, P = structure.parameter_layout.symbols()
    kin, trk, motion, xddot_od = _tracked_motion(structure, measured["x_o"], measured["xdot_o"], measured["q"],
                                                 measured.get("zeta_dot"), measured["theta_hat"], t, desired, P)
    F, kappa = law.feedforward(kin, P["robot_nominal"], P["object_nominal"], motion, xddot_od)
    U_b = law.internal_force_input(P["lambda_Id"], P["K_f"], measured["lambda_I"] - P["lambda_Id"], F)
    return ca.Function("controller_law", [*measured.values(), t, desired, P_vec],
                       _law_outputs(structure, kin, trk, motion, U_b, kappa),
                       [*measured, "t", "desired", "P"], list(STEP_OUTPUTS[:-1]), {"cse": True})


def controller_state_layout(structure: ControllerStructure) -> Layout:
    """What a controller carries between calls: the previous call's time and x_od there, and
    the integral force law's state (:meth:`coopctl.control.force_law.IntegralForceLaw.add_state`)."""
    layout = Layout("c").add("t", 1).add("x_od", len(structure.desired.x0))
    if structure.integral is not None:
        structure.integral.add_state(layout, step=True)
    return layout


def integral_law_step(structure: ControllerStructure, state: dict[str, ca.SX], t: ca.SX, x_o: ca.SX,
                      xdot_o: ca.SX, q: ca.SX, theta_hat: ca.SX, lambda_I: ca.SX, zeta_dot: ca.SX | None,
                      desired: ca.SX, P: dict[str, ca.SX]) -> tuple[list[ca.SX], dict[str, ca.SX]]:
    """The step's law with the integral force law (:mod:`coopctl.control.force_law`) on the
    measured λ_I (and, for the estimator, the measured ζ̇, stacked robot after robot): (τ, ϑ̂̇,
    U_a, U_b, e_o, r, κ) and the law's next state.

    h = t − the law's last sample time. A call with 0 < h ≤ :data:`~coopctl.control.force_law.LAW_GAP_PERIODS`
    control periods after a sample advances the law: z ← z + h e_I and one estimator update
    (ζ̈ the difference quotient of the measured ζ̇, y = λ_I − the previous call's U_b), then
    F(π̂) with the updated estimate. The first call, and a call after a longer gap, only takes the
    sample (t, ζ̇, U_b) from which the next call differences: nothing is integrated over an
    interval the law did not see. A call at or before the last sample's time (a repeat, a
    step back) changes nothing: its U_b is the law with the state as it is."""
    law, integral = structure.law, structure.integral
    kin, trk, motion, xddot_od = _tracked_motion(structure, x_o, xdot_o, q, zeta_dot, theta_hat, t, desired, P)
    e_I = lambda_I - P["lambda_Id"]
    h = t - state["law_time"]
    sampled = state["law_sampled"] > 0
    advance = ca.logic_and(sampled, ca.logic_and(h > 0, h <= LAW_GAP_PERIODS * P["dt"]))
    latest = ca.logic_or(ca.logic_not(sampled), h > 0)         # this call is the law's newest sample
    z = state["force_integral"] + ca.if_else(advance, h, 0) * e_I
    following = {"force_integral": z, "law_time": ca.if_else(latest, t, state["law_time"]),
                 "law_sampled": ca.SX(1)}
    if integral.estimator:
        interval = ca.if_else(advance, h, P["dt"])                 # finite where nothing advances
        sizes = [robot.rob.dims.quasi_velocities for robot in kin.robots]
        zeta_ddot = per_robot((zeta_dot - ca.vertcat(*state["zeta_dot_previous"])) / interval, sizes)
        Phi = integral.regressor(kin.object, [robot_force_regressor(robot, a, v) for robot, a, v
                                              in zip(kin.robots, zeta_ddot, per_robot(zeta_dot, sizes))])
        updated = integral.estimator_step(state, Phi, lambda_I - state["U_b_previous"], interval, P)
        following.update({name: ca.if_else(advance, value, ca.densify(state[name]))
                          for name, value in updated.items()})
    nominal = integral.feedforward_parameters(following, kin.qs, P["robot_nominal"])
    F, kappa = law.feedforward(kin, nominal, P["object_nominal"], motion, xddot_od)
    U_b = integral.force_input(P, F, e_I, z)
    if integral.estimator:
        following["zeta_dot_previous"] = per_robot(ca.if_else(latest, zeta_dot, ca.vertcat(*state["zeta_dot_previous"])),
                                                   sizes)
        following["U_b_previous"] = ca.if_else(latest, U_b, state["U_b_previous"])
    return _law_outputs(structure, kin, trk, motion, U_b, kappa), following


MAX_GAP_PANELS = 100_000
"""The longest jump of t between two calls, in quadrature panels (≈ 0.15 s to cross)."""

STEP_OUTPUTS = ("tau", "theta_hat_dot", "U_a", "U_b", "e_o", "r", "kappa", "state_next")


STEP_FUNCTIONS = ("controller_step", "desired_panel", "desired_panel_length")
"""The compiled functions of a controller (:func:`controller_step_functions`), the ones the
exported C package (:mod:`coopctl.deploy`) carries too."""


def controller_step_functions(structure: ControllerStructure) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The compiled step, the desired motion's panel and the panel's length:

    - ``controller_step`` (state, t, x_o, ẋ_o, q, ϑ̂, λ_I, [ζ̇,] P) → τ, ϑ̂̇, U_a, U_b, e_o, r, κ,
      state_next: x_od(t) by one Gauss–Legendre panel from the state's (t, x_od), ẋ_od(t),
      ẍ_od(t) in closed form, then :func:`controller_function`'s law;
    - ``desired_panel`` (state, t, P) → state_next: that panel alone, for the caller to
      cross gaps longer than a panel;
    - ``desired_panel_length`` (P) → the longest panel [s] for P's desired motion."""
    layout = controller_state_layout(structure)
    state_vec, state = layout.symbols()
    t = ca.SX.sym("t")
    P_vec, P = structure.parameter_layout.symbols()
    x_od = structure.desired.gauss_legendre_panel(state["t"], state["x_od"], t, P["desired"])
    # the panel carries the law's state through unchanged
    panel = ca.Function("desired_panel", [state_vec, t, P_vec], [layout.join({**state, "t": t, "x_od": x_od})],
                        ["state", "t", "P"], ["state_next"], {"cse": True})
    panel_length = ca.Function("desired_panel_length", [P_vec], [structure.desired.panel_length(P["desired"])],
                               ["P"], ["panel_length"])
    measured = {name: ca.SX.sym(name, size) for name, size in step_input_sizes(structure).items()}
    desired = desired_now(structure, t, x_od, P)
    if structure.integral is None:
        outputs, law_state = controller_function(structure)(*measured.values(), t, desired, P_vec), {}
    else:
        outputs, law_state = integral_law_step(structure, state, t, measured["x_o"], measured["xdot_o"],
                                               measured["q"], measured["theta_hat"], measured["lambda_I"],
                                               measured.get("zeta_dot"), desired, P)
    state_next = layout.join({"t": t, "x_od": x_od, **law_state})
    step = ca.Function("controller_step", [state_vec, t, *measured.values(), P_vec],
                       [*outputs, state_next], ["state", "t", *measured, "P"], list(STEP_OUTPUTS), {"cse": True})
    return step, panel, panel_length


def robot_rows(buffer: np.ndarray, sizes: Sequence[int]) -> np.ndarray | tuple[np.ndarray, ...]:
    """Views of a stacked per-robot buffer, one robot a row: an m × n array when the robots are
    of one size, else a tuple of their rows."""
    if len(set(sizes)) == 1:
        return buffer.reshape(len(sizes), sizes[0])
    starts = np.cumsum([0, *sizes])
    return tuple(buffer[a:b] for a, b in zip(starts[:-1], starts[1:]))


@dataclass
class ControlOutput:
    """One step's outputs. From :meth:`Controller.step`: arrays of their own; as
    :attr:`Controller.output`: views of the compiled step's buffers (``kappa`` a 0-d
    array), overwritten by the next step."""

    tau: np.ndarray | tuple        # per robot τ_l, τ_r, then its joints' (m × n_ζ, or rows of their sizes)
    theta_hat_dot: np.ndarray      # ϑ̂̇ = −Γ 𝒴ᵀ r on the coupled base set (18)
    U_a: np.ndarray                # (16), 4m
    U_b: np.ndarray                # λ_Id − K_f e_I + F (17), n_λ
    e_o: np.ndarray                # x_o − x_od
    r: np.ndarray                  # ė_o + K_o e_o
    kappa: float | np.ndarray      # κ of (17) (0 unless κ ``paper``)
    force_integral: np.ndarray | None = None       # the integral law's z = ∫ e_I (None with the paper's law)
    robot_base_estimate: np.ndarray | None = None  # its estimate π̂ of the robots' base parameters


@dataclass(frozen=True)
class ControlInput:
    """The compiled step's measured inputs, as bound arrays to write into (see
    :meth:`Controller.evaluate`)."""

    x_o: np.ndarray                # object pose: [x, y, z, φ], or [p; quaternion (w, x, y, z)] (spatial6)
    xdot_o: np.ndarray             # its velocity: ẋ_o, or the twist [ṗ; ω] (world axes)
    q: np.ndarray | tuple          # robot i's coordinates in row i (rows of their sizes for mixed robots)
    theta_hat: np.ndarray          # ϑ̂ on the coupled base set
    lambda_I: np.ndarray           # measured internal force, n_λ
    zeta_dot: np.ndarray | tuple | None = None   # measured quasi-velocities, per robot: redundant robots and the estimator


class Controller:
    """The control law as a compiled step function (see the module docstring).

    :meth:`step` takes the measurements as arguments and returns a :class:`ControlOutput`
    of its own arrays. For an allocation-free loop, write the measurements into the bound
    arrays of :attr:`input`, call :meth:`evaluate` and read :attr:`output` (views,
    overwritten by the next call). Times may come at any spacing, also backwards: x_od(t)
    depends on t alone (to round-off); gaps longer than a panel are crossed panel by panel,
    up to :data:`MAX_GAP_PANELS`. A controller serves one thread: its buffers and state are
    its own, so controllers of one set-up on different threads are independent.
    """

    def __init__(self, description: ControllerDescription, structure: ControllerStructure | None = None):
        """``description``: a controller description, or an object that carries one as
        ``controller`` (a :class:`~coopctl.sim.description.Scenario`); ``structure``: its
        compiled structure, when at hand (else found, and compiled on first use)."""
        description = getattr(description, "controller", description)
        structure = structure if structure is not None else controller_structure(description)
        self.description, self.structure = description, structure
        # the compiled functions, their library and the C it was built from (what the exported
        # C package carries, coopctl.deploy)
        self.compiled = structure.compiled_once("controller", list(STEP_FUNCTIONS),
                                                lambda: controller_step_functions(structure))
        self._step = Kernel(self.compiled["controller_step"])
        self._panel = Kernel(self.compiled["desired_panel"])
        self.state_layout = controller_state_layout(structure)
        self.theta_hat0 = structure.theta_hat0(description)
        robots = structure.team.robots
        step = (dict(zip(self._step.function.name_in(), self._step.inputs))
                | dict(zip(STEP_OUTPUTS, self._step.outputs)))
        self.parameters = structure.parameters(description)
        self.panel_length = float(Kernel(self.compiled["desired_panel_length"])(self.parameters)[0])
        step["P"][:] = self.parameters
        self._panel.inputs[2][:] = self.parameters
        self._state, self._state_next, self._t = step["state"], step["state_next"], step["t"]
        self._buffers = step
        law = ({} if structure.integral is None else
               structure.integral.initial_state([r.nominal_parameters for r in description.robots],
                                                description.force_law.estimator_prior, step=True))
        self.initial_state = self.state_layout.pack({"t": 0.0, "x_od": description.desired.x0, **law})
        self._state[:] = self.initial_state
        coordinates = [rob.dims.coordinates for rob in robots]
        rates = [rob.dims.quasi_velocities for rob in robots]
        self.input = ControlInput(x_o=step["x_o"], xdot_o=step["xdot_o"], q=robot_rows(step["q"], coordinates),
                                  theta_hat=step["theta_hat"], lambda_I=step["lambda_I"],
                                  zeta_dot=robot_rows(step["zeta_dot"], rates) if "zeta_dot" in step else None)
        blocks = self.state_layout.blocks
        held = {name: self._state[self.state_layout.slice(name)]
                for name in ("force_integral", "robot_base_estimate") if name in blocks}
        self.output = ControlOutput(tau=robot_rows(step["tau"], rates), theta_hat_dot=step["theta_hat_dot"],
                                    U_a=step["U_a"], U_b=step["U_b"], e_o=step["e_o"], r=step["r"],
                                    kappa=step["kappa"].reshape(()), **held)

    @property
    def state(self) -> np.ndarray:
        """What the controller carries between calls (:attr:`state_layout`): the bound array
        itself, so that a saved state can be written back (:attr:`initial_state` restarts)."""
        return self._state

    @property
    def t(self) -> float:
        """The time of the last step (0 before the first)."""
        return float(self._state[0])

    @property
    def x_od(self) -> np.ndarray:
        """x_od at :attr:`t`."""
        return self._state[self.state_layout.slice("x_od")].copy()

    def evaluate(self, t: float) -> None:
        """One step at time t on the measurements :attr:`input` holds, into :attr:`output`."""
        state = self._state
        if not abs(t - state[0]) <= self.panel_length:
            self._cross_gap(t)
        self._t[0] = t
        self._step.evaluate()
        state[:] = self._state_next

    def _cross_gap(self, t: float) -> None:
        """Advance the state by whole panels to the last panel before t (the step does that
        one): the gap split into equal panels of at most :attr:`panel_length`, the k-th edge
        t₀ + k·((t − t₀)/panels) — the exported C (:mod:`coopctl.deploy`) crosses a gap with
        the same operations, so that both give the same bits."""
        if not np.isfinite(t):
            raise ValueError(f"controller step: t must be a finite time, got {t!r}")
        panels = int(np.ceil(abs(t - self._state[0]) / self.panel_length))
        if panels > MAX_GAP_PANELS:
            raise ValueError(f"controller step: t = {t:g} s is {abs(t - self._state[0]):g} s from the "
                             f"previous call's {self._state[0]:g} s, more than {MAX_GAP_PANELS} panels "
                             f"of the desired motion's quadrature; t is the time since the desired "
                             f"motion's start (x_od(0) at t = 0), not a clock's")
        state, state_next, t_panel = self._panel.inputs[0], self._panel.outputs[0], self._panel.inputs[1]
        state[:] = self._state
        for edge in state[0] + np.arange(1, panels) * ((t - state[0]) / panels):
            t_panel[0] = edge
            self._panel.evaluate()
            state[:] = state_next
        self._state[:] = state

    @classmethod
    def _checked(cls, target: np.ndarray | tuple[np.ndarray, ...], value: object, name: str) -> np.ndarray:
        """``value`` as an array for the bound array ``target`` — refused unless it has
        ``target``'s shape (per-robot arrays one robot a row; robots of different sizes as a
        sequence of their rows) and finite entries: nothing is reshaped."""
        if isinstance(target, tuple):
            if not isinstance(value, (list, tuple)) or len(value) != len(target):
                raise ValueError(f"controller step: {name} must be {len(target)} rows, one per robot, "
                                 f"of sizes {[len(row) for row in target]}")
            return np.concatenate([cls._checked(row, v, f"{name}[{i}]") for i, (row, v) in enumerate(zip(target, value))])
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"controller step: {name} must be numbers of shape {target.shape}, "
                             f"got {type(value).__name__}") from None
        if array.shape != target.shape:
            raise ValueError(f"controller step: {name} must have shape {target.shape}"
                             + (" (one robot a row)" if target.ndim == 2 else "") + f", got {array.shape}")
        if not np.isfinite(array).all():
            raise ValueError(f"controller step: {name} has non-finite entries")
        return array

    def step(self, t: float, x_o: Sequence[float], xdot_o: Sequence[float],
             q: np.ndarray, theta_hat: Sequence[float], lambda_I: Sequence[float],
             zeta_dot: np.ndarray | None = None) -> ControlOutput:
        """Torques for the measured object pose and velocity, robot configurations ``q``
        (m × n_q, one robot a row), estimate ϑ̂ and measured internal force λ_I at time t;
        ``zeta_dot`` (the robots' measured quasi-velocities, one robot a row) is what redundant
        robots and the integral law's estimator need, and only they. A wrongly shaped or
        non-finite argument is refused with ``ValueError`` naming it, before anything changes."""
        i = self.input
        if (zeta_dot is None) != (i.zeta_dot is None):
            raise ValueError("controller step: zeta_dot (the robots' measured quasi-velocities) is needed by "
                             "the integral force law's estimator and by redundant robots"
                             + (", and only by them" if i.zeta_dot is None else ""))
        if not np.isfinite(t):
            raise ValueError(f"controller step: t must be a finite time, got {t!r}")
        staged = {"x_o": x_o, "xdot_o": xdot_o, "q": q, "theta_hat": theta_hat, "lambda_I": lambda_I}
        if zeta_dot is not None:
            staged["zeta_dot"] = zeta_dot
        checked = [(self._buffers[name], self._checked(getattr(i, name), value, name).ravel())
                   for name, value in staged.items()]
        for target, value in checked:
            target[:] = value
        self.evaluate(t)
        o = self.output
        tau = tuple(row.copy() for row in o.tau) if isinstance(o.tau, tuple) else o.tau.copy()
        return ControlOutput(tau=tau, theta_hat_dot=o.theta_hat_dot.copy(), U_a=o.U_a.copy(),
                             U_b=o.U_b.copy(), e_o=o.e_o.copy(), r=o.r.copy(), kappa=float(o.kappa),
                             **{name: np.copy(value) for name in ("force_integral", "robot_base_estimate")
                                if (value := getattr(o, name)) is not None})
