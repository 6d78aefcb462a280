"""Closed-loop right-hand side, RK4, compiled rollout, monitoring, partial results.

The plant is the coupled model (10) with the scenario's true parameters, disturbances and
object schedule; the controller is :mod:`coopctl.controller`'s law with the nominal model;
the internal-force loop is resolved exactly at every evaluation (SPEC §5):
``e_I = (I + K_f)⁻¹ (λ_I⁰ + F)``, ``λ_I⁰ = Z (U_a − C* ẋ_o − G* − D)``.

(λ_I⁰ is computed through the robots' equations, equal to that and cheaper: see
:meth:`coopctl.coupled.CoupledDynamics.internal_force_of_motion`.)

State ``s = [x_o, ẋ_o, q_1 … q_m, ϑ̂, x_od, ∫ rᵀK_p r]``. Because U_b cannot move the
object (Lᵀ J_eᵀ W = J_oᵀ W = 0), the state derivative needs neither the force loop nor κ,
so the RK4 step evaluates the state derivative alone, four times, and the recorded
outputs (λ_I, τ, closure residual, cond J_e, κ, …) are a separate function of a record's
state. A chunk of steps is one generated function, a tower of unrolled loops of the
compiled step (10 × 10 × 5, like CasADi's ``mapaccum`` but with the parameter vector passed
once rather than once per step); the outputs of a chunk's records follow, mostly on a
second thread while the next chunk rolls out. Python calls both once per chunk, checks the
chunk (non-finite values, cond J_e, closure, headings, divergence) and stops at the first
bad step with everything before it kept. Batches of runs map the chunk over runs
(:mod:`coopctl.sweep`).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from coopctl.controller import ControlLaw, tracking
from coopctl.coupled import (CoupledDynamics, CoupledKinematics,
                             coupled_base_parameters)
from coopctl.compiled import CompiledFunctions, compile_functions
from coopctl.identifiability import BaseParameters
from coopctl.kernels import Kernel
from coopctl.layout import Layout
from coopctl.linalg import condition_number
from coopctl.scenario import Scenario

CHUNK_LEVELS = (10, 10, 5)
CHUNK = int(np.prod(CHUNK_LEVELS))
"""Steps per compiled rollout call: the granularity of monitoring and of progress."""
WORKER_RECORDS = 440
"""With two threads, the records of a chunk whose outputs the second thread computes; the
main thread, which also runs the rollout, takes the rest. Measured on the paper scenario:
an RK4 step (four state derivatives) costs 2.3 µs, the outputs of a record 2.9 µs, so
about 88 % of the outputs on the second thread balances the two."""


def repeated(step: ca.Function, levels: tuple[int, ...], name: str) -> ca.Function:
    """``step`` (s, t, u, P) → s_next applied Π levels times in sequence: nested functions
    of unrolled calls, each level feeding the last state on. Inputs t, u and the output X
    (the states after each step) are stacked horizontally over the steps; P is the same for
    every step."""
    f = step
    for depth, count in enumerate(levels):
        width = f.size2_in(1)
        s0 = ca.MX.sym("s", f.size1_in(0))
        t = ca.MX.sym("t", 1, count * width)
        u = ca.MX.sym("u", f.size1_in(2), count * width)
        P = ca.MX.sym("P", f.size1_in(3))
        s, states = s0, []
        for k in range(count):
            X = f(s, t[:, k * width:(k + 1) * width], u[:, k * width:(k + 1) * width], P)
            states.append(X)
            s = X[:, -1]
        level_name = name if depth == len(levels) - 1 else f"{name}_level{depth}"
        f = ca.Function(level_name, [s0, t, u, P], [ca.horzcat(*states)], ["s", "t", "u", "P"], ["X"])
    return f


def _angle_difference(a: ca.SX, b: ca.SX) -> ca.SX:
    d = a - b
    return ca.atan2(ca.sin(d), ca.cos(d))


class ClosedLoopStructure:
    """Everything about a scenario that is baked into the compiled code: number of robots,
    grasps, coupled base set, κ setting, desired-motion family, robot model. Values (gains,
    true and nominal parameters, disturbances, dt) are inputs, so one compiled loop serves
    every scenario of the same structure (sweeps, Γ studies, --no-adapt)."""

    def __init__(self, scenario: Scenario):
        self.rob = scenario.robot
        self.m = scenario.m
        self.grasps = tuple(np.asarray(r.grasp, dtype=float) for r in scenario.robots)
        self.kappa = scenario.kappa
        self.desired = scenario.desired
        self.base: BaseParameters = coupled_base_parameters(self.rob, self.grasps)
        self.law = ControlLaw(self.base, self.kappa)
        n_p, m, n_theta = len(self.rob.physical_names), self.m, len(self.base.kept)
        self.n_lambda = 4 * (m - 1)
        self.state = (Layout("s").add("x_o", 4).add("xdot_o", 4).add("q", 5, m)
                      .add("theta_hat", n_theta).add("x_od", 4).add("dissipation", 1))
        self.params = (Layout("P").add("dt", 1).add("robot_true", n_p, m)
                       .add("robot_nominal", n_p).add("object_nominal", 2)
                       .add("disturbance", 12, m).add("K_p", 4, 4).add("K_o", 4, 4)
                       .add("K_f", self.n_lambda, self.n_lambda).add("gamma", n_theta)
                       .add("lambda_Id", self.n_lambda).add("desired", self.desired.vector_size()))
        self.schedule = Layout("u").add("object_true", 2)
        self.outputs = (Layout("y").add("xdot_od", 4).add("xddot_od", 4).add("xddot_o", 4)
                        .add("zeta_dot", 4, m).add("lambda_I", self.n_lambda)
                        .add("lambda_Id", self.n_lambda).add("tau", 4, m).add("e_o", 4)
                        .add("r", 4).add("closure_residual", 1).add("cond_J_e", m)
                        .add("kappa", 1).add("rMr", 1))

    @property
    def theta_names(self) -> list[str]:
        return self.base.names

    # ---- numeric values of the inputs ----------------------------------------------
    def parameters(self, scenario: Scenario) -> np.ndarray:
        g = scenario.gains
        gamma = np.broadcast_to(np.asarray(g.Gamma, dtype=float) if scenario.adaptive else 0.0,
                                (len(self.base.kept),))
        return self.params.pack({
            "dt": scenario.dt,
            "robot_true": np.column_stack([r.true_parameters for r in scenario.robots]),
            "robot_nominal": scenario.nominal_parameters, "object_nominal": scenario.object_nominal,
            "disturbance": np.column_stack([r.disturbance.vector() for r in scenario.robots]),
            "K_p": g.K_p, "K_o": g.K_o, "K_f": g.K_f, "gamma": gamma, "lambda_Id": g.lambda_Id,
            "desired": scenario.desired.vector()})

    def full_parameters(self, robot_standard: np.ndarray, object_params, biases) -> np.ndarray:
        """The full coupled parameter vector [robot base; m_o, I_o; d_1 … d_m]."""
        return np.concatenate([self.rob.to_base(robot_standard), object_params,
                               np.concatenate(biases)])

    def theta_hat0(self, scenario: Scenario) -> np.ndarray:
        """ϑ̂(0): the nominal model on the coupled base set, biases 0."""
        full = self.full_parameters(scenario.nominal_parameters, scenario.object_nominal,
                                    [np.zeros(5)] * self.m)
        return self.base.matrix() @ full

    def theta_true(self, scenario: Scenario, t: float = 0.0) -> np.ndarray:
        """The plant's ϑ on the coupled base set (exact for identical robots with constant
        bias disturbances)."""
        full = self.full_parameters(scenario.robots[0].true_parameters,
                                    scenario.object_true.at(t),
                                    [r.disturbance.bias for r in scenario.robots])
        return self.base.matrix() @ full

    def initial_state(self, scenario: Scenario) -> np.ndarray:
        return self.state.pack({
            "x_o": scenario.x_o0, "xdot_o": scenario.xdot_o0,
            "q": np.column_stack([r.q0 for r in scenario.robots]),
            "theta_hat": self.theta_hat0(scenario), "x_od": scenario.desired.x0, "dissipation": 0.0})

    # ---- symbolic right-hand side --------------------------------------------------
    def _kinematics(self, x_o, xdot_o, q) -> CoupledKinematics:
        return CoupledKinematics(self.rob, self.grasps, x_o, xdot_o,
                                 tuple(q[:, i] for i in range(self.m)))

    def _rhs(self, full: bool) -> ca.Function:
        t = ca.SX.sym("t")
        s_vec, s = self.state.symbols()
        P_vec, P = self.params.symbols()
        u_vec, u = self.schedule.symbols()
        kin = self._kinematics(s["x_o"], s["xdot_o"], s["q"])
        d = P["disturbance"]
        disturbances = [d[0:5, i] + d[5:10, i] * ca.sin(d[10, i] * t + d[11, i]) for i in range(self.m)]
        plant = CoupledDynamics(kin, [P["robot_true"][:, i] for i in range(self.m)],
                                u["object_true"], disturbances)
        xdot_od, xddot_od = self.desired.symbolic(t, P["desired"])
        trk = tracking(s["x_o"], s["xdot_o"], s["x_od"], xdot_od, xddot_od, P["K_o"])
        motion = self.law.motion(kin, trk, s["theta_hat"], P["K_p"], P["gamma"])
        xddot_o = plant.object_acceleration(motion.LT_U_a)
        s_dot = self.state.join({
            "x_o": s["xdot_o"], "xdot_o": xddot_o,
            "q": ca.horzcat(*(ca.mtimes(H, zd) for H, zd in zip(kin.H_bar, kin.zeta_dot))),
            "theta_hat": motion.theta_hat_dot, "x_od": xdot_od,
            "dissipation": ca.mtimes([trk.r.T, P["K_p"], trk.r])})
        inputs, names = [t, s_vec, u_vec, P_vec], ["t", "s", "u", "P"]
        if not full:
            return ca.Function("rhs_state", inputs, [s_dot], names, ["s_dot"], {"cse": True})
        # Recorded outputs: the internal-force loop, κ, torques and monitors. U_b cannot move
        # the object, so none of this feeds back into the state.
        F, kappa = self.law.feedforward(kin, P["robot_nominal"], P["object_nominal"], motion, xddot_od)
        lambda_0 = plant.internal_force_of_motion(xddot_o)
        e_I = ca.solve(ca.SX.eye(self.n_lambda) + P["K_f"], lambda_0 + F)
        U_b = self.law.internal_force_input(P["lambda_Id"], P["K_f"], e_I, F)
        U = self.law.generalized_input(kin, motion.U_a, U_b)
        k = self.rob.symbolic
        closure = []
        for q, g in zip(kin.qs, self.grasps):
            gripper, grasp = k["fk"](q), k["grasp_pose"](s["x_o"], g)
            closure.append(ca.vertcat(gripper[:3] - grasp[:3], _angle_difference(gripper[3], grasp[3])))
        y = self.outputs.join({
            "xdot_od": xdot_od, "xddot_od": xddot_od, "xddot_o": xddot_o,
            "zeta_dot": ca.horzcat(*kin.zeta_dot), "lambda_I": P["lambda_Id"] + e_I,
            "lambda_Id": P["lambda_Id"], "tau": ca.horzcat(*self.law.torques(kin, U)),
            "e_o": trk.e_o, "r": trk.r,
            "closure_residual": ca.mmax(ca.fabs(ca.vertcat(*closure))),
            "cond_J_e": ca.vertcat(*(condition_number(J) for J in kin.J_ie)),
            "kappa": kappa, "rMr": ca.mtimes([trk.r.T, plant.inertia, trk.r])})
        return ca.Function("outputs", inputs, [y], names, ["y"], {"cse": True})

    @cached_property
    def outputs_function(self) -> ca.Function:
        """(t, s, u, P) → y, the recorded outputs at one state."""
        return self._rhs(full=True)

    @cached_property
    def rhs_state(self) -> ca.Function:
        """(t, s, u, P) → ṡ."""
        return self._rhs(full=False)

    def step_function(self) -> ca.Function:
        """One RK4 step: (s, t, u, P) → s_next."""
        s = ca.MX.sym("s", self.state.size)
        t = ca.MX.sym("t")
        u = ca.MX.sym("u", self.schedule.size)
        P = ca.MX.sym("P", self.params.size)
        dt = P[self.params.slice("dt")]
        k1 = self.rhs_state(t, s, u, P)
        k2 = self.rhs_state(t + dt / 2, s + dt / 2 * k1, u, P)
        k3 = self.rhs_state(t + dt / 2, s + dt / 2 * k2, u, P)
        k4 = self.rhs_state(t + dt, s + dt * k3, u, P)
        s_next = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("rk4_step", [s, t, u, P], [s_next], ["s", "t", "u", "P"], ["s_next"])

    @cached_property
    def compiled(self) -> CompiledFunctions:
        """rollout (CHUNK steps), rk4_step, rhs_state and outputs, compiled (cached by source
        hash)."""
        step = self.step_function()
        rollout = repeated(step, CHUNK_LEVELS, "rollout")
        stem = f"closed_loop_{self.rob.name}_m{self.m}"
        return compile_functions(stem, [rollout, step, self.rhs_state, self.outputs_function])

    def outputs_over_steps(self, records: int = CHUNK, runs: int = 1) -> Kernel:
        """The recorded outputs of consecutive records (t 1×records, s and u stacked over the
        records, P shared); with ``runs`` > 1, of that many runs at once (every input stacked
        over the runs, P one column per run)."""
        return Kernel(self._outputs_map(records, runs))

    @lru_cache(maxsize=None)
    def _outputs_map(self, records: int, runs: int) -> ca.Function:
        per_run = self.compiled["outputs"].map("outputs_chunk", "serial", records, [3], [])
        return per_run if runs == 1 else per_run.map(runs, "serial")

    @lru_cache(maxsize=None)
    def rollout_over_runs(self, runs: int) -> ca.Function:
        """The chunk rollout of ``runs`` runs at once (inputs and outputs stacked over runs)."""
        return self.compiled["rollout"].map(runs, "serial")

    # ---- the controller on its own ---------------------------------------------------
    def controller_function(self) -> ca.Function:
        """(x_o, ẋ_o, q, ϑ̂, λ_I measured, [x_od; ẋ_od; ẍ_od], P) → τ, ϑ̂̇, U_a, U_b, e_o, r, κ."""
        x_o, xdot_o = ca.SX.sym("x_o", 4), ca.SX.sym("xdot_o", 4)
        q = ca.SX.sym("q", 5, self.m)
        theta_hat = ca.SX.sym("theta_hat", len(self.base.kept))
        lambda_I = ca.SX.sym("lambda_I", self.n_lambda)
        desired = ca.SX.sym("desired", 12)
        P_vec, P = self.params.symbols()
        kin = self._kinematics(x_o, xdot_o, q)
        trk = tracking(x_o, xdot_o, desired[0:4], desired[4:8], desired[8:12], P["K_o"])
        motion = self.law.motion(kin, trk, theta_hat, P["K_p"], P["gamma"])
        F, kappa = self.law.feedforward(kin, P["robot_nominal"], P["object_nominal"], motion,
                                        desired[8:12])
        U_b = self.law.internal_force_input(P["lambda_Id"], P["K_f"], lambda_I - P["lambda_Id"], F)
        U = self.law.generalized_input(kin, motion.U_a, U_b)
        return ca.Function(
            "controller_step", [x_o, xdot_o, ca.vec(q), theta_hat, lambda_I, desired, P_vec],
            [ca.vertcat(*self.law.torques(kin, U)), motion.theta_hat_dot, motion.U_a, U_b,
             trk.e_o, trk.r, kappa],
            ["x_o", "xdot_o", "q", "theta_hat", "lambda_I", "desired", "P"],
            ["tau", "theta_hat_dot", "U_a", "U_b", "e_o", "r", "kappa"], {"cse": True})

    def controller_kernel(self) -> Kernel:
        f = self.controller_function()
        stem = f"controller_{self.rob.name}_m{self.m}"
        return Kernel(compile_functions(stem, [f])["controller_step"])


_STRUCTURES: dict[tuple, ClosedLoopStructure] = {}


def closed_loop_structure(scenario: Scenario) -> ClosedLoopStructure:
    """The (cached) structure of a scenario's closed loop."""
    key = (scenario.robot.directory, tuple(tuple(r.grasp) for r in scenario.robots),
           scenario.kappa, scenario.desired.family)
    if key not in _STRUCTURES:
        _STRUCTURES[key] = ClosedLoopStructure(scenario)
    return _STRUCTURES[key]


@dataclass
class RunResult:
    """Records of a run, one per step from t = 0 to the last good step."""

    scenario: Scenario
    structure: ClosedLoopStructure
    t: np.ndarray
    states: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    schedule: np.ndarray
    completed: bool
    message: str
    wall_time_s: float


class Monitor:
    """The checks that stop a run, on blocks of records (SPEC §1, §3, §6a)."""

    def __init__(self, scenario: Scenario, structure: ClosedLoopStructure):
        self.limits = scenario.monitor
        self.paper_quasi = scenario.robot.quasi_velocities == "paper"
        self.cond = structure.outputs.slice("cond_J_e")
        self.closure = structure.outputs.slice("closure_residual").start
        q = structure.state.slice("q")
        self.heading = np.arange(q.start + 2, q.stop, 5)       # θ_i in the column-major q block
        self.pitch = np.arange(q.start + 4, q.stop, 5)         # θ_i2

    def _checks(self, states: np.ndarray, outputs: np.ndarray) -> list[tuple[np.ndarray, str]]:
        """(mask over records, cause) per check; records along the second-to-last axis."""
        mon = self.limits
        with np.errstate(invalid="ignore"):
            checks = [
                (~(np.isfinite(states).all(axis=-1) & np.isfinite(outputs).all(axis=-1)),
                 "non-finite values (the simulation diverged)"),
                (np.abs(states).max(axis=-1) > mon.max_state, f"state beyond {mon.max_state:g} (diverging)"),
                (outputs[..., self.cond].max(axis=-1) > mon.max_cond_J_e,
                 f"cond(J_e) above {mon.max_cond_J_e:g}: a robot reached a singular configuration "
                 "(arm stretched or folded vertically, sin θ_2 ≈ 0)"),
                (outputs[..., self.closure] > mon.max_closure_residual,
                 f"closure residual above {mon.max_closure_residual:g}: the grippers left their "
                 "grasp points"),
            ]
            if self.paper_quasi:
                checks.append((np.abs(np.sin(states[..., self.heading])).min(axis=-1) < mon.min_abs_sin_heading,
                               f"|sin θ_i| below {mon.min_abs_sin_heading:g}: the paper's quasi-velocities "
                               "[ẏ, θ̇] are singular where a platform heads along X"))
        return checks

    def first_problem(self, states: np.ndarray, outputs: np.ndarray) -> tuple[int, str] | None:
        """Index and cause of the first record (row) that must stop the run, or None."""
        first = None
        for mask, cause in self._checks(states, outputs):
            hits = np.flatnonzero(mask)
            if hits.size and (first is None or hits[0] < first[0]):
                first = (int(hits[0]), cause)
        return first

    def first_problems(self, states: np.ndarray, outputs: np.ndarray) -> list[tuple[int, str] | None]:
        """:meth:`first_problem` of many runs at once (runs × records × entries)."""
        found: list[tuple[int, str] | None] = [None] * states.shape[0]
        for mask, cause in self._checks(states, outputs):
            for run in np.flatnonzero(mask.any(axis=1)):
                index = int(np.argmax(mask[run]))
                if found[run] is None or index < found[run][0]:
                    found[run] = (index, cause)
        return found

    def diagnosis(self, state: np.ndarray, output: np.ndarray) -> str:
        """The singularity indicators at a record: what a stopped run's message adds."""
        return (f"at the last good step cond(J_e) = {np.nanmax(output[self.cond]):.3g} and "
                f"min |sin θ_2| = {np.abs(np.sin(state[self.pitch])).min():.3g} "
                "(J_e is singular at sin θ_2 = 0)")


def simulate(scenario: Scenario, progress: Callable[[float, float], None] | None = None,
             threads: int = 2) -> RunResult:
    """Run the scenario's closed loop with the compiled rollout, chunk by chunk.

    Record k holds the state at t_k = k dt and the outputs evaluated there. A chunk is the
    compiled rollout of CHUNK steps (states only), and the recorded outputs of its records;
    these do not feed back, so with two threads most of a chunk's outputs are computed on
    the second thread while the main thread advances the next chunk (the compiled calls
    release Python's lock) and then takes the rest (see WORKER_RECORDS)."""
    structure = closed_loop_structure(scenario)
    rollout = Kernel(structure.compiled["rollout"])
    split = WORKER_RECORDS if threads > 1 else 0
    worker_outputs = structure.outputs_over_steps(split) if split else None
    main_outputs = structure.outputs_over_steps(CHUNK - split)
    monitor = Monitor(scenario, structure)
    n, dt = scenario.steps, scenario.dt
    P = structure.parameters(scenario)
    padded = (n // CHUNK + 1) * CHUNK            # records 0..n, in whole chunks
    t_all = np.arange(padded + CHUNK + 1) * dt
    u_all = scenario.object_true.at(t_all)
    states = np.empty((padded + CHUNK + 1, structure.state.size))
    outputs = np.empty((padded, structure.outputs.size))
    states[0] = structure.initial_state(scenario)

    def advance(first: int) -> None:
        """States of records first+1 … first+CHUNK; past the end, valid copies (so that the
        padding of the last chunk stays finite)."""
        block = slice(first, first + CHUNK)
        if first < n:
            states[first + 1:first + CHUNK + 1] = rollout(states[first], t_all[block], u_all[block].T, P).T
        else:
            states[first + 1:first + CHUNK + 1] = states[first]

    def record(kernel: Kernel, block: slice) -> None:
        outputs[block] = kernel(t_all[block], states[block].T, u_all[block].T, P).T

    stop, checked = None, 0
    if progress is not None:
        progress(0.0, scenario.duration)
    start = time.perf_counter()
    advance(0)
    with ThreadPoolExecutor(max_workers=1) if split else nullcontext() as pool:
        for first in range(0, padded, CHUNK):
            pending = pool.submit(record, worker_outputs, slice(first, first + split)) if split else None
            advance(first + CHUNK)
            record(main_outputs, slice(first + split, first + CHUNK))
            if pending is not None:
                pending.result()
            taken = min(CHUNK, n + 1 - first)
            problem = monitor.first_problem(states[first:first + taken], outputs[first:first + taken])
            if problem is not None:
                index = first + problem[0]
                last = max(index - 1, 0)
                stop = (float(t_all[index]), f"{problem[1]}; {monitor.diagnosis(states[last], outputs[last])}")
                checked = index
                break
            checked = first + taken
            if progress is not None:
                progress(min(checked, n) * dt, scenario.duration)
    wall = time.perf_counter() - start
    message = "completed" if stop is None else f"stopped at t = {stop[0]:.4f} s: {stop[1]}"
    return RunResult(scenario=scenario, structure=structure, t=t_all[:checked],
                     states=structure.state.unpack(states[:checked]),
                     outputs=structure.outputs.unpack(outputs[:checked]),
                     schedule=u_all[:checked], completed=stop is None, message=message,
                     wall_time_s=wall)
