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

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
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
from coopctl.errors import InputError, notice
from coopctl.linalg import condition_number
from coopctl.metrics import RunMetrics, Windows
from coopctl.monitor import Monitor
from coopctl.rollout import drive, kept_records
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
        n_theta = len(self.base.kept)
        if np.ndim(g.Gamma) and len(g.Gamma) != n_theta:
            raise InputError(scenario.source, "controller.Gamma",
                             f"expected a number or a list of {n_theta} gains (one per parameter "
                             f"of the coupled base set: {', '.join(self.base.names)}), "
                             f"got {len(g.Gamma)}")
        gamma = np.broadcast_to(np.asarray(g.Gamma, dtype=float) if scenario.adaptive else 0.0,
                                (n_theta,))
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
_STRUCTURES_LOCK = threading.Lock()


def closed_loop_structure(scenario: Scenario) -> ClosedLoopStructure:
    """The (cached) structure of a scenario's closed loop, compiled. Built once under a
    lock, so threads that ask for it together share one structure and one compilation."""
    key = (scenario.robot.directory, tuple(tuple(r.grasp) for r in scenario.robots),
           scenario.kappa, scenario.desired.family)
    with _STRUCTURES_LOCK:
        if key not in _STRUCTURES:
            structure = ClosedLoopStructure(scenario)
            structure.compiled                         # compile now, inside the lock
            _STRUCTURES[key] = structure
        return _STRUCTURES[key]


class CompiledClosedLoop:
    """The chunk source of the model plant (see :mod:`coopctl.rollout`): ``runs`` runs of one
    structure advance together through the compiled rollout (mapped over the runs), then
    the outputs of the chunk's records are computed from their states. With ``pipeline``
    (one run, two threads) most of a chunk's outputs are computed on a second thread while
    the main thread advances the next chunk (compiled calls release Python's lock)."""

    def __init__(self, structure: ClosedLoopStructure, P: np.ndarray, s0: np.ndarray,
                 schedule: np.ndarray, steps: int, dt: float, pipeline: bool = False):
        self.structure = structure
        self.runs = P.shape[1]
        self.chunk = CHUNK
        self.widths = (structure.state.size, structure.outputs.size)
        self.P, self.steps = P, steps
        self.t = np.arange(schedule.shape[2]) * dt
        self.schedule = schedule                       # runs × 2 × times
        self._rollout = Kernel(structure.rollout_over_runs(self.runs))
        self.pipeline = pipeline and self.runs == 1
        split = WORKER_RECORDS if self.pipeline else 0
        self._split = split
        self._worker_outputs = structure.outputs_over_steps(split) if split else None
        self._outputs = structure.outputs_over_steps(CHUNK - split, self.runs)
        self._pool = ThreadPoolExecutor(max_workers=1) if self.pipeline else None
        self._states = self._advance(s0.T, 0)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()

    def __enter__(self) -> CompiledClosedLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @staticmethod
    def time_grid(steps: int, dt: float) -> np.ndarray:
        """t_k = k·dt for every record the chunks touch (whole chunks, and the step after)."""
        return np.arange((steps // CHUNK + 2) * CHUNK + 1) * dt

    def _advance(self, start: np.ndarray, begin: int) -> np.ndarray:
        """States of records begin … begin+CHUNK (runs × CHUNK+1 × entries) from ``start``
        (runs × entries); past the end of the run, copies of the start (finite padding)."""
        runs, n = start.shape
        out = np.empty((runs, CHUNK + 1, n))
        out[:, 0] = start
        if begin >= self.steps:
            out[:, 1:] = start[:, None, :]
            return out
        block = slice(begin, begin + CHUNK)
        u = self.schedule[:, :, block].transpose(1, 0, 2).reshape(2, runs * CHUNK)
        X, = self._rollout.views(start.T, np.tile(self.t[block], runs), u, self.P)
        out[:, 1:] = X.reshape((n, CHUNK, runs), order="F").transpose(2, 1, 0)
        return out

    def _outputs_of(self, kernel: Kernel, states: np.ndarray, begin: int) -> np.ndarray:
        """Outputs (runs × records × entries) of the records ``states`` starting at ``begin``."""
        runs, count, n = states.shape
        block = slice(begin, begin + count)
        u = self.schedule[:, :, block].transpose(1, 0, 2).reshape(2, runs * count)
        Y, = kernel.views(np.tile(self.t[block], runs),
                          states.transpose(2, 0, 1).reshape(n, runs * count), u, self.P)
        return Y.reshape(Y.shape[0], runs, count).transpose(1, 2, 0).copy()

    def records(self, begin: int) -> tuple[np.ndarray, np.ndarray]:
        states = self._states
        if self._pool is not None:
            head = self._pool.submit(self._outputs_of, self._worker_outputs,
                                     states[:, :self._split], begin)
            self._states = self._advance(states[:, -1], begin + CHUNK)
            tail = self._outputs_of(self._outputs, states[:, self._split:CHUNK], begin + self._split)
            outputs = np.concatenate([head.result(), tail], axis=1)
        else:
            outputs = self._outputs_of(self._outputs, states[:, :CHUNK], begin)
            self._states = self._advance(states[:, -1], begin + CHUNK)
        return states[:, :CHUNK], outputs


def closed_loop_monitor(scenario: Scenario, structure: ClosedLoopStructure) -> Monitor:
    return Monitor(scenario.monitor, structure.state, structure.outputs,
                   scenario.robot.quasi_velocities == "paper")


def closed_loop_metrics(scenario: Scenario, structure: ClosedLoopStructure, runs: int) -> RunMetrics:
    return RunMetrics(runs, Windows(scenario.duration, scenario.window), structure.state,
                      structure.outputs, scenario.m, scenario.robot.quasi_velocities == "paper")


@dataclass
class RunResult:
    """A run's kept records (every ``record_every``-th step from t = 0, and the last good
    one) and its metrics over every step."""

    scenario: Scenario
    structure: ClosedLoopStructure
    t: np.ndarray
    states: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    schedule: np.ndarray
    metrics: dict[str, object]
    completed: bool
    interrupted: bool
    message: str
    wall_time_s: float
    record_every: int = 1


def available_memory() -> int:
    """Bytes of memory available to a new allocation (Linux: MemAvailable)."""
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return 8 << 30


def check_record_memory(scenario: Scenario, structure: ClosedLoopStructure, record_every: int,
                        option: str | None = None) -> None:
    """Refuse a run whose kept records would not fit in half the available memory, and
    say when they take more than a gigabyte."""
    records = kept_records(scenario.steps, record_every)
    size = records * 8 * (structure.state.size + structure.outputs.size + 3)
    budget = available_memory() // 2
    suggestion = max(2, int(np.ceil(size / max(budget // 4, 1))) * record_every)
    if size > budget:
        raise InputError(scenario.source, "duration",
                         f"the records of this run ({records:,} records of "
                         f"{structure.state.size + structure.outputs.size} numbers) would take "
                         f"{size / 2**30:.3g} GiB, more than half the memory available "
                         f"({2 * budget / 2**30:.3g} GiB); keep fewer with --record-every N "
                         f"(e.g. --record-every {suggestion}) or shorten the run")
    if size > 1 << 30:
        notice(f"the records of this run take {size / 2**30:.3g} GiB of memory; "
               f"--record-every {max(2, 10 * record_every)} keeps a tenth of them")


def simulate(scenario: Scenario, progress: Callable[[float, float], None] | None = None,
             threads: int = 2, record_every: int = 1,
             stop: threading.Event | None = None) -> RunResult:
    """Run the scenario's closed loop with the compiled rollout, chunk by chunk (see
    :mod:`coopctl.rollout`): record k holds the state at t_k = k·dt and the outputs there;
    every ``record_every``-th record is kept (and the last good one), the metrics count
    every step. With two threads the outputs of a chunk overlap the next chunk's rollout."""
    structure = closed_loop_structure(scenario)
    check_record_memory(scenario, structure, record_every)
    n, dt = scenario.steps, scenario.dt
    t = CompiledClosedLoop.time_grid(n, dt)
    schedule = scenario.object_true.at(t).T[None]
    P = structure.parameters(scenario)[:, None]
    s0 = structure.initial_state(scenario)[:, None]
    with CompiledClosedLoop(structure, P, s0, schedule, n, dt, pipeline=threads > 1) as source:
        rollout = drive(source, n, dt, closed_loop_monitor(scenario, structure),
                        closed_loop_metrics(scenario, structure, 1), record_every, progress, stop)
    index = rollout.index
    return RunResult(scenario=scenario, structure=structure, t=index * dt,
                     states=structure.state.unpack(rollout.states),
                     outputs=structure.outputs.unpack(rollout.outputs),
                     schedule=schedule[0][:, index].T,
                     metrics=rollout.metrics.summary(0), completed=bool(rollout.completed[0]),
                     interrupted=rollout.interrupted, message=rollout.messages[0],
                     wall_time_s=rollout.wall_time_s, record_every=record_every)
