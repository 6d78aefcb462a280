"""The closed loop of the model plant as compiled CasADi code: right-hand side, RK4 step,
chunk rollout, recorded outputs, and the chunk source the rollout driver consumes.

The plant is the coupled model, paper (10), with the scenario's true parameters, disturbances
and object schedule; the controller is :mod:`coopctl.control.law`'s law with the nominal
model; the internal-force loop is resolved exactly at every evaluation (MODEL §5):
``e_I = (I + K_f)⁻¹ (λ_I⁰ + F)``, ``λ_I⁰ = Z (U_a − C* ẋ_o − G* − D)`` (computed through the
robots' equations, equal to that and cheaper: see
:meth:`coopctl.dynamics.coupled.ObjectSpaceModel.internal_force_of_motion`).

Each robot's share is a function of its own, one per robot model, called once per robot
(:mod:`coopctl.sim.robot_functions`); the state derivative and the outputs add the shares up
and take the few steps on the object (ℳ ẍ_o = Lᵀ U_a − 𝒞 ẋ_o − 𝒢 − 𝒟 by Cholesky, the
internal force's coordinates, the distribution of the object force to the grippers) with
4×4 systems, so that the cost and the generated code grow linearly with the team. The
force loop's products with the n_λ × n_λ matrices (I + K_f)⁻¹ (computed once, in P) and
K_f cost their nonzeros: the structure knows the blocks of K_f (a scalar or diagonal gain:
n_λ blocks of one), and P holds only their entries.

State ``s = [x_o, ẋ_o, q_1 … q_m, ϑ̂, x_od, ∫ rᵀK_p r]``. Because U_b cannot move the
object (Lᵀ J_eᵀ W = J_oᵀ W = 0), the state derivative needs neither the force loop nor κ,
so the RK4 step evaluates the state derivative alone, four times, and the recorded
outputs (λ_I, τ, closure residual, cond J_e, κ, …) are a separate function of a record's
state. The integral force law for measured forces (``force_law = "integral"``,
:mod:`coopctl.control.force_law`) is the exception: its state z (and its estimator's π̂, P, Φ_f,
y_f) follows the internal force, so its structure's state derivative also computes
λ_I⁰ and F(π̂) (each robot's share then carries its internal-force terms, and the
estimator's regressor blocks are a second per-robot call, once ẍ_o is known) and closes
the loop e_I = (I + K_fp)⁻¹(λ_I⁰ + F − K_fi z); the paper law's structures are unchanged. A chunk of steps is one generated function, a tower of unrolled loops of the
compiled step (10 × 10 × 5, like CasADi's ``mapaccum`` but with the parameter vector passed
once rather than once per step); the outputs of a chunk's records follow, mostly on a
second thread while the next chunk rolls out. Batches of runs map the chunk over runs.
"""
from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import casadi as ca
import numpy as np

from coopctl.control.description import ControllerDescription
from coopctl.control.law import Tracking, tracking
from coopctl.control.structure import ControllerStructure
from coopctl.dynamics.coupled import ObjectSpaceModel, RobotTerms
from coopctl.dynamics.grasps import ObjectGrasps
from coopctl.dynamics.task import TaskSpace
from coopctl.dynamics.traction import grasped_traction
from coopctl.model.robot import RobotModel
from coopctl.control.controller import desired_now, posture_gains
from coopctl.dynamics.regressor import RegressorTerms, regressor_products, split_parameters
from coopctl.symbolic.kernel import Kernel
from coopctl.symbolic.layout import Layout
from coopctl.sim.robot_functions import DISTURBANCE_SIZE, NOMINAL_OUTPUTS, RobotFunctions, disturbance
from coopctl.sim.description import PlantDescription

ROBOTS_PER_CALL = 2
"""Robots per call of a per-robot function (see :class:`coopctl.sim.robot_functions.RobotFunctions`)."""
CHUNK_LEVELS = (10, 10, 5)
CHUNK = int(np.prod(CHUNK_LEVELS))
"""Steps per compiled rollout call: the granularity of monitoring and of progress."""
WORKER_RECORDS = 440
"""With two threads, the records of a chunk whose outputs the second thread computes; the
main thread, which also runs the rollout, takes the rest. Measured on the paper scenario:
an RK4 step (four state derivatives) costs 2.3 µs, the outputs of a record 2.9 µs, so
about 88 % of the outputs on the second thread balances the two."""

MEASURED_OUTPUTS = ("zeta_dot", "xddot_o", "lambda_I", "tau", "required_friction")
"""Output blocks a plant other than the continuous model measures or applies itself (the
robots' rates, the object's acceleration, the internal force, the torques, the wheels'
friction) — MuJoCo, and the held loop's sensors: its records take them from the plant
(:attr:`ClosedLoopStructure.measured_outputs_function`)."""


def plant_state_layout(name: str, task: TaskSpace, robots: Sequence[RobotModel],
                       redundant: Sequence[bool]) -> Layout:
    """The plant's state [x_o, ẋ_o, q_1 … q_m] and, when a robot is redundant, the robots' own
    velocities ν_i (empty for a square robot, whose ζ̇_i = L_i ẋ_o): its null space moves freely."""
    layout = (Layout(name).add("x_o", task.pose_size).add("xdot_o", task.size)
              .add_per_robot("q", [rob.dims.coordinates for rob in robots]))
    if any(redundant):
        layout.add_per_robot("zeta_dot", [rob.dims.quasi_velocities if r else 0 for rob, r in zip(robots, redundant)])
    return layout


def robot_columns(block: Sequence[ca.SX], robots: Sequence[int]) -> ca.SX:
    """The per-robot vectors of ``robots`` side by side: the columns of one per-robot call."""
    return ca.horzcat(*(block[i] for i in robots))


def rk4(rate: Callable[[ca.MX, ca.MX], ca.MX], t: ca.MX, s: ca.MX, dt: ca.MX, task: TaskSpace) -> ca.MX:
    """One classical Runge–Kutta step of ṡ = rate(t, s) whose state leads with the task's pose;
    a ``spatial6`` pose's quaternion put back onto the unit sphere (RK4 keeps its norm only to
    O(dt⁵))."""
    k1 = rate(t, s)
    k2 = rate(t + dt / 2, s + dt / 2 * k1)
    k3 = rate(t + dt / 2, s + dt / 2 * k2)
    k4 = rate(t + dt, s + dt * k3)
    s_next = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if task.spatial:
        quaternion = s_next[3:7]
        s_next = ca.vertcat(s_next[:3], quaternion / ca.norm_2(quaternion), s_next[7:])
    return s_next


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


@dataclass(frozen=True)
class LoopMotion:
    """What the state derivative and the recorded outputs share: the robots' shares (each
    robot's function outputs, by name), the plant in object space, the tracking errors, the
    motion law (16) and the object's acceleration (10)."""

    shares: list[dict[str, ca.SX]]
    plant: ObjectSpaceModel
    theta_o: ca.SX
    Y_o: ca.SX
    x_od: ca.SX
    xdot_od: ca.SX
    xddot_od: ca.SX
    x_od_rate: ca.SX                   # of the integrated x_od = [p; φ]
    tracking: Tracking
    LT_U_a: ca.SX
    xddot_o: ca.SX
    zeta_ddot: list[ca.SX | None]      # the robots' accelerations (the state derivative's: the redundant ones')


class ClosedLoopStructure:
    """The model plant around a controller's structure (:class:`ControllerStructure`):
    everything baked into the compiled closed loop. Values (the controller's P, the plant's
    true parameters and disturbances) are inputs, so one compiled loop serves every scenario
    of the same structure (sweeps, Γ studies, --no-adapt)."""

    def __init__(self, controller: ControllerStructure):
        self.controller = c = controller
        # the controller's structure, under the names the plant's equations use
        self.team, self.m, self.grasps, self.kappa, self.desired = c.team, c.m, c.grasps, c.kappa, c.desired
        self.base, self.law, self.integral, self.n_lambda = c.base, c.law, c.integral, c.n_lambda
        self.task, self.redundant = c.task, c.redundant
        robots, task, m, n_theta = self.team.robots, c.task, self.m, len(self.base.kept)
        n_o = task.size
        coordinates = [rob.dims.coordinates for rob in robots]
        rates = [rob.dims.quasi_velocities for rob in robots]
        self.state_layout = plant_state_layout("s", task, robots, self.redundant)
        (self.state_layout.add("theta_hat", n_theta).add("x_od", len(self.desired.x0)).add("dissipation", 1))
        if self.integral is not None:
            self.integral.add_state(self.state_layout, step=False)
        # P: the controller's blocks first (so its P is a prefix), then the plant's truth
        self.parameter_layout = c.parameter_layout.copy("P")
        self.parameter_layout.add_per_robot("robot_true", [rob.dims.standard for rob in robots])
        self.parameter_layout.add_per_robot("disturbance", [DISTURBANCE_SIZE * n + 2 for n in coordinates])
        self.schedule_layout = Layout("u").add("object_true", len(task.object_parameters))
        self.output_layout = (Layout("y").add("xdot_od", n_o).add("xddot_od", n_o).add("xddot_o", n_o)
                              .add_per_robot("zeta_dot", rates).add("lambda_I", self.n_lambda)
                              .add("lambda_Id", self.n_lambda).add_per_robot("tau", rates).add("e_o", n_o)
                              .add("r", n_o).add("orientation_error", 1).add("closure_residual", 1)
                              .add("cond_J_e", m).add("required_friction", m).add("kappa", 1).add("rMr", 1))

    @property
    def theta_names(self) -> list[str]:
        return self.base.names

    # ---- numeric values of the inputs ----------------------------------------------
    def parameters(self, controller: ControllerDescription, plant: PlantDescription) -> np.ndarray:
        """P: the controller's values (:meth:`ControllerStructure.parameter_values`) and the
        plant's true parameters and disturbances."""
        return self.parameter_layout.pack({
            **self.controller.parameter_values(controller),
            "robot_true": [r.true_parameters for r in plant.robots],
            "disturbance": [r.disturbance.vector() for r in plant.robots]})

    def theta_true(self, plant: PlantDescription, t: float = 0.0) -> np.ndarray:
        """The plant's ϑ on the coupled base set (exact when the robots of each model are
        identical and the disturbances constant biases)."""
        full = self.team.full_parameters([r.true_parameters for r in plant.robots], plant.object_true.at(t),
                                         [r.disturbance.bias for r in plant.robots])
        return self.base.matrix() @ full

    def initial_state(self, controller: ControllerDescription, plant: PlantDescription,
                      q0: Sequence[np.ndarray]) -> np.ndarray:
        """s(0) from the plant's initial state, the robots' initial configurations (which close
        the chain) and the controller's initial estimate."""
        law = ({} if self.integral is None else
               self.integral.initial_state([r.nominal_parameters for r in controller.robots],
                                           controller.force_law.estimator_prior, step=False))
        values = {"x_o": plant.x_o0, "xdot_o": plant.xdot_o0, "q": list(q0),
                  "theta_hat": self.controller.theta_hat0(controller), "x_od": controller.desired.x0,
                  "dissipation": 0.0, **law}
        if "zeta_dot" in self.state_layout.blocks:
            values["zeta_dot"] = self.initial_rates(plant.x_o0, plant.xdot_o0, q0)
        return self.state_layout.pack(values)

    def initial_rates(self, x_o: np.ndarray, xdot_o: np.ndarray, q0: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The redundant robots' ζ̇_i = L_i ẋ_o at the start (no null-space motion), and
        nothing for the square ones."""
        pose, velocity = ca.SX.sym("x_o", len(x_o)), ca.SX.sym("xdot_o", len(xdot_o))
        qs = [ca.SX.sym(f"q{i}", len(q)) for i, q in enumerate(q0)]
        kin = self.controller.kinematics(pose, velocity, qs)
        rates = ca.Function("rates", [pose, velocity, *qs], [r.zeta_dot for r in kin.robots])
        values = rates(x_o, xdot_o, *q0)
        values = values if isinstance(values, (list, tuple)) else [values]
        return [np.array(v).ravel() if redundant else np.zeros(0) for v, redundant in zip(values, self.redundant)]

    # ---- symbolic right-hand side --------------------------------------------------
    @cached_property
    def robot_functions(self) -> list[RobotFunctions]:
        """The per-robot functions of each distinct model (:attr:`Team.models` order)."""
        integral = self.integral is not None
        return [RobotFunctions(rob, self.task, rob.dims.base, self.kappa != "off", integral,
                               integral and self.integral.estimator) for rob in self.team.models]

    @cached_property
    def robot_calls(self) -> list[tuple[int, tuple[int, ...]]]:
        """(model, robots) of each call of a per-robot function: each model's robots in
        order, :data:`ROBOTS_PER_CALL` at a time."""
        calls = []
        for group in range(len(self.team.models)):
            robots = [i for i, g in enumerate(self.team.group) if g == group]
            calls += [(group, tuple(robots[a:a + ROBOTS_PER_CALL])) for a in range(0, len(robots), ROBOTS_PER_CALL)]
        return calls

    def motion(self, t: ca.SX, s: dict, u: dict, P: dict, kind: str) -> LoopMotion:
        """The robots' shares (``kind``: ``"state"`` or ``"outputs"``, the per-robot function
        called) at (t, s, u, P), added up: ℳ, 𝒞ẋ_o + 𝒢 + 𝒟, 𝒴ϑ̂, and the object's acceleration."""
        task, n_pose = self.task, self.task.pose_size
        desired = desired_now(self.controller, t, s["x_od"], P)
        x_od, xdot_od, xddot_od = desired[:n_pose], desired[n_pose:n_pose + task.size], desired[n_pose + task.size:]
        trk = tracking(task, s["x_o"], s["xdot_o"], x_od, xdot_od, xddot_od, P["K_o"])
        theta_models, theta_o, theta_d = split_parameters(self.team, self.law.theta_full(s["theta_hat"]),
                                                          len(task.object_parameters))

        def arguments(group: int, robots: tuple[int, ...]) -> dict[str, ca.SX]:
            functions = self.robot_functions[group]

            def columns(block: list[ca.SX]) -> ca.SX:
                return robot_columns(block, robots)
            values = {"p": columns(P["robot_true"]), "disturbance": columns(P["disturbance"]),
                      "t": t, "xdot_or": trk.xdot_or, "xddot_or": trk.xddot_or, "r": trk.r,
                      "theta": theta_models[group], "theta_d": robot_columns(theta_d, robots)}
            if functions.nominal and (kind == "outputs" or functions.internal_force or functions.redundant):
                values["p_nominal"] = columns(P["robot_nominal"])
            if functions.estimate:
                values["p_estimate"] = self.integral.estimated_parameters(s["robot_base_estimate"], robots[0])
            if functions.redundant:
                gain, gain_rate = posture_gains(self.controller, t, P)
                values.update(nu=columns(s["zeta_dot"]), posture=columns(P["posture"]), null_gain=P["null_gain"],
                              posture_gain=gain, posture_gain_rate=gain_rate, limit_weight=P["limit_weight"])
            return values

        shares = self._per_robot(s, lambda functions: getattr(functions, kind), arguments)
        symbolic = self.team.robots[0].symbolic
        plant = ObjectSpaceModel(
            ObjectGrasps(task, symbolic, s["x_o"], self.grasps),
            [RobotTerms(inertia=y["inertia"], force=y["force"], wrench_map=y.get("wrench_map"),
                        wrench_offset=y.get("wrench_offset")) for y in shares],
            symbolic, s["xdot_o"], u["object_true"])
        Y_o = task.object_regressor(symbolic, s["x_o"], s["xdot_o"], trk.xdot_or, trk.xddot_or)
        Y_theta = sum((y["Y_theta"] for y in shares), ca.mtimes(Y_o, theta_o))          # 𝒴ϑ̂
        LT_U_a = self.law.object_force(trk, P["K_p"], Y_theta)
        xddot_o = plant.object_acceleration(LT_U_a)
        return LoopMotion(shares=shares, plant=plant, theta_o=theta_o, Y_o=Y_o, x_od=x_od, xdot_od=xdot_od,
                          xddot_od=xddot_od, x_od_rate=self.desired.symbolic(t, P["desired"])[0], tracking=trk,
                          LT_U_a=LT_U_a, xddot_o=xddot_o,
                          zeta_ddot=[ca.mtimes(y["accel_map"], xddot_o) + y["accel_offset"] if "accel_map" in y
                                     else None for y in shares])

    def _per_robot(self, s: dict, function_of: Callable[[RobotFunctions], Callable[[int], Any]],
                   arguments_of: Callable[[int, tuple[int, ...]], dict[str, ca.SX]]) -> list[dict[str, ca.SX]]:
        """Each robot's outputs of a per-robot function (``function_of(RobotFunctions)`` for
        a number of robots), called once per entry of :attr:`robot_calls` with the chain's
        (q, x_o, ẋ_o, grasps) and ``arguments_of(model, robots)``, its outputs split by robot."""
        shares: list[dict[str, ca.SX]] = [{} for _ in range(self.m)]
        calls = Counter((group, len(robots)) for group, robots in self.robot_calls)
        for group, robots in self.robot_calls:
            arguments = {"q": robot_columns(s["q"], robots), "x_o": s["x_o"], "xdot_o": s["xdot_o"],
                         "grasp": ca.SX(ca.DM(np.column_stack([self.grasps[i] for i in robots]))),
                         **arguments_of(group, robots)}
            # a function called once is inlined: nothing to share, and a call costs copies
            called_once = calls[group, len(robots)] == 1
            results = function_of(self.robot_functions[group])(len(robots)).call(arguments, called_once,
                                                                                 not called_once)
            for name, value in results.items():
                width = value.shape[1] // len(robots)
                for j, i in enumerate(robots):
                    shares[i][name] = value[:, j * width:(j + 1) * width]
        return shares

    def symbols(self) -> tuple[list[ca.SX], tuple[dict, dict, dict]]:
        """The inputs [t, s, u, P] of the state derivative and the outputs as SX, and
        (s, u, P) split into their blocks."""
        t = ca.SX.sym("t")
        s_vec, s = self.state_layout.symbols()
        P_vec, P = self.parameter_layout.symbols()
        u_vec, u = self.schedule_layout.symbols()
        return [t, s_vec, u_vec, P_vec], (s, u, P)

    @cached_property
    def rhs_state(self) -> ca.Function:
        """(t, s, u, P) → ṡ: the object's motion, the robots' coordinates through
        q̇_i = H̄_i ζ̇_i, the adaptation law (18), x_od and the dissipation ∫rᵀK_p r."""
        inputs, (s, u, P) = self.symbols()
        mo = self.motion(inputs[0], s, u, P, "state")
        trk = mo.tracking
        _, YT_r = regressor_products(
            self.team, [RegressorTerms(Y_theta=y["Y_theta"], YT_s=y["YT_s"], H_s=y["H_s"]) for y in mo.shares],
            mo.Y_o, mo.theta_o, trk.r)
        dissipation = sum((y["dissipation"] for y in mo.shares if "dissipation" in y),
                          ca.mtimes([trk.r.T, P["K_p"], trk.r]))
        rates = {"x_o": self.task.pose_rate(s["x_o"], s["xdot_o"]), "xdot_o": mo.xddot_o,
                 "q": [y["q_dot"] for y in mo.shares], "theta_hat": self.law.adaptation(P["gamma"], YT_r),
                 "x_od": mo.x_od_rate, "dissipation": dissipation}
        if "zeta_dot" in self.state_layout.blocks:
            rates["zeta_dot"] = [a if a is not None else ca.SX(0, 1) for a in mo.zeta_ddot]
        if self.integral is not None:
            rates.update(self._integral_rates(mo, s, P))
        s_dot = self.state_layout.join(rates)
        return ca.Function("rhs_state", inputs, [s_dot], ["t", "s", "u", "P"], ["s_dot"], {"cse": True})

    def _feedforward(self, mo: LoopMotion, s: dict, P: dict) -> tuple[ca.SX, ca.SX]:
        """(F, κ) of the κ setting from the nominal model's terms in the robots' shares."""
        nominal = None
        if self.kappa != "off":
            nominal = ObjectSpaceModel(mo.plant.grasps, [RobotTerms(*(y[name] for name in NOMINAL_OUTPUTS))
                                                         for y in mo.shares],
                                       self.team.robots[0].symbolic, s["xdot_o"], P["object_nominal"])
        return self.law.internal_force_feedforward(nominal, mo.LT_U_a, mo.xddot_od, self.n_lambda)

    def _integral_rates(self, mo: LoopMotion, s: dict, P: dict) -> dict[str, ca.SX]:
        """ż = e_I = (I + K_P)⁻¹(λ_I⁰ + F(π̂) − K_I z) and the estimator's rates fed with the
        plant's ζ̈ and y = λ_I − U_b = λ_I⁰ (:mod:`coopctl.control.force_law`)."""
        integral = self.integral
        F, _ = self._feedforward(mo, s, P)
        lambda_0 = mo.plant.internal_force_of_motion(mo.xddot_o)
        rates = {"force_integral": integral.loop_error(P, lambda_0 + F, s["force_integral"])}
        if integral.estimator:
            def arguments(group: int, robots: tuple[int, ...]) -> dict[str, ca.SX]:
                if not self.robot_functions[group].redundant:
                    return {"xddot_o": mo.xddot_o}
                return {"nu": robot_columns(s["zeta_dot"], robots), "zeta_ddot": robot_columns(mo.zeta_ddot, robots)}
            shares = self._per_robot(s, lambda functions: functions.force_regressor, arguments)
            Phi = integral.regressor(mo.plant.grasps, [y["force_regressor"] for y in shares])
            rates.update(integral.estimator_rates(s, Phi, lambda_0, P))
        return rates

    @cached_property
    def outputs_function(self) -> ca.Function:
        """(t, s, u, P) → y, the recorded outputs at one state: the internal-force loop
        closed exactly (MODEL §5), κ, torques, monitors and the wheels' required friction
        (MODEL §10). U_b cannot move the object, so none of this feeds back into the state."""
        inputs, (s, u, P) = self.symbols()
        mo = self.motion(inputs[0], s, u, P, "outputs")
        trk, grasps = mo.tracking, mo.plant.grasps
        F, kappa = self._feedforward(mo, s, P)
        lambda_0 = mo.plant.internal_force_of_motion(mo.xddot_o)
        # the loop closed exactly (MODEL §5); (I + K_f)⁻¹ and K_f are sparse symbols with the
        # blocks of K_f, so the products cost their nonzeros
        if self.integral is None:
            e_I = ca.mtimes(P["force_loop"], lambda_0 + F)
            U_b = self.law.internal_force_input(P["lambda_Id"], P["K_f"], e_I, F)
        else:
            e_I = self.integral.loop_error(P, lambda_0 + F, s["force_integral"])
            U_b = self.integral.force_input(P, F, e_I, s["force_integral"])
        # U = U_a + J_eᵀ W U_b, robot by robot: u_i = J_ieᵀ f_i with the gripper wrench
        # f_i = ((J_oᵀ)⁺ Lᵀ U_a)_i + (W U_b)_i, and τ_i = (B¹_i)⁻¹ u_i (13)
        wrenches = [a + b for a, b in zip(grasps.distribution(mo.LT_U_a), grasps.internal_wrenches(U_b))]
        tau = [ca.mtimes(y["torque_map"], f) + y.get("torque_null", 0) for y, f in zip(mo.shares, wrenches)]
        # the object's wrench on gripper i: what its motion needs less what its torques apply
        loads = [ca.mtimes(y["wrench_map"], mo.xddot_o) + y["wrench_offset"] - f for y, f in zip(mo.shares, wrenches)]
        friction = [grasped_traction(rob, self.task, s["q"][i], y["zeta_dot"], mo.zeta_ddot[i], tau[i], loads[i],
                                     disturbance(P["disturbance"][i], inputs[0], rob.dims.coordinates),
                                     P["robot_true"][i])[0]
                    for i, (rob, y) in enumerate(zip(self.team.robots, mo.shares))]
        # rᵀℳr = Σ s_iᵀ M¹_i s_i + rᵀ M_o r: a square robot's share is (L_i r)ᵀ M¹_i (L_i r)
        kinetic = sum((y["sMs"] if "sMs" in y else ca.mtimes([trk.r.T, y["inertia"], trk.r]) for y in mo.shares),
                      ca.mtimes([trk.r.T, mo.plant.M_o, trk.r]))
        y = self.output_layout.join({
            "xdot_od": mo.xdot_od, "xddot_od": mo.xddot_od, "xddot_o": mo.xddot_o,
            "zeta_dot": [y["zeta_dot"] for y in mo.shares], "lambda_I": P["lambda_Id"] + e_I,
            "lambda_Id": P["lambda_Id"],
            "tau": tau,
            "e_o": trk.e_o, "r": trk.r, "orientation_error": self.task.orientation_angle(s["x_o"], mo.x_od),
            "closure_residual": ca.mmax(ca.vertcat(*(y["closure"] for y in mo.shares))),
            "cond_J_e": ca.vertcat(*(y["cond_J_e"] for y in mo.shares)), "required_friction": ca.vertcat(*friction),
            "kappa": kappa, "rMr": kinetic})
        return ca.Function("outputs", inputs, [y], ["t", "s", "u", "P"], ["y"], {"cse": True})

    def step_function(self) -> ca.Function:
        """One RK4 step: (s, t, u, P) → s_next."""
        s = ca.MX.sym("s", self.state_layout.size)
        t = ca.MX.sym("t")
        u = ca.MX.sym("u", self.schedule_layout.size)
        P = ca.MX.sym("P", self.parameter_layout.size)
        dt = P[self.parameter_layout.slice("dt")]
        s_next = rk4(lambda t_k, s_k: self.rhs_state(t_k, s_k, u, P), t, s, dt, self.task)
        return ca.Function("rk4_step", [s, t, u, P], [s_next], ["s", "t", "u", "P"], ["s_next"])

    @property
    def compiled(self) -> CompiledFunctions:
        """rollout (CHUNK steps), rk4_step, rhs_state and outputs, compiled (see
        :meth:`ControllerStructure.compiled_once`)."""
        return self.controller.compiled_once("closed_loop", ["rollout", "rk4_step", "rhs_state", "outputs"],
                                             self._functions, {"chunk": list(CHUNK_LEVELS)})

    def _functions(self) -> list[ca.Function]:
        step = self.step_function()
        return [repeated(step, CHUNK_LEVELS, "rollout"), step, self.rhs_state, self.outputs_function]

    def outputs_over_steps(self, records: int = CHUNK, runs: int = 1) -> Kernel:
        """The recorded outputs of consecutive records (t 1×records, s and u stacked over the
        records, P shared); with ``runs`` > 1, of that many runs at once (every input stacked
        over the runs, P one column per run)."""
        return Kernel(self._outputs_map(records, runs))

    @lru_cache(maxsize=None)
    def _outputs_map(self, records: int, runs: int) -> ca.Function:
        per_run = self.compiled["outputs"].map("outputs_chunk", "serial", records, [3], [])
        return per_run if runs == 1 else per_run.map(runs, "serial")

    def measured_outputs_over_steps(self, records: int = CHUNK) -> Kernel:
        """:attr:`measured_outputs_function` of consecutive records of one run (as
        :meth:`outputs_over_steps`), compiled on its own, only for a plant that needs it."""
        compiled = self.controller.compiled_once("measured_outputs", ["outputs"],
                                                 lambda: [self.measured_outputs_function],
                                                 {"measured": list(MEASURED_OUTPUTS)})
        return Kernel(compiled["outputs"].map("outputs_chunk", "serial", records, [3], []))

    @cached_property
    def measured_outputs_function(self) -> ca.Function:
        """:attr:`outputs_function` with the :data:`MEASURED_OUTPUTS` blocks zero and not
        computed: for a plant that gives them the model's dynamics would be solved for nothing
        (two thirds of the outputs' work for two TIAGos)."""
        f = self.outputs_function
        inputs = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        kept = np.ones(self.output_layout.size, dtype=bool)
        for block in MEASURED_OUTPUTS:
            kept[self.output_layout.slice(block)] = False
        rows = np.flatnonzero(kept).tolist()
        y = ca.SX.zeros(self.output_layout.size)
        y[rows] = f(*inputs)[rows]               # what the zero rows needed drops out of the graph
        return ca.Function("outputs", inputs, [y], f.name_in(), f.name_out(), {"cse": True})

    @lru_cache(maxsize=None)
    def rollout_over_runs(self, runs: int) -> ca.Function:
        """The chunk rollout of ``runs`` runs at once (inputs and outputs stacked over runs)."""
        return self.compiled["rollout"].map(runs, "serial")


_STRUCTURES: dict[ControllerStructure, ClosedLoopStructure] = {}
_STRUCTURES_LOCK = threading.Lock()


def closed_loop_structure(controller: ControllerStructure) -> ClosedLoopStructure:
    """The (cached) closed loop of a controller structure, built once under a lock."""
    with _STRUCTURES_LOCK:
        if controller not in _STRUCTURES:
            _STRUCTURES[controller] = ClosedLoopStructure(controller)
        return _STRUCTURES[controller]


class PipelinedSource:
    """A chunk source that may own a worker thread (``_pool``) for the outputs of its chunks,
    shut down when the source is closed or its ``with`` block ends."""

    _pool: ThreadPoolExecutor | None = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class CompiledClosedLoop(PipelinedSource):
    """The chunk source of the model plant (see :mod:`coopctl.sim.rollout`): ``runs`` runs of one
    structure advance together through the compiled rollout (mapped over the runs), then
    the outputs of the chunk's records are computed from their states. With ``pipeline``
    (one run, two threads) most of a chunk's outputs are computed on a second thread while
    the main thread advances the next chunk (compiled calls release Python's lock)."""

    def __init__(self, structure: ClosedLoopStructure, P: np.ndarray, s0: np.ndarray,
                 schedule: np.ndarray, steps: int, dt: float, pipeline: bool = False):
        self.structure = structure
        self.runs = P.shape[1]
        self.chunk = CHUNK
        self.widths = (structure.state_layout.size, structure.output_layout.size)
        self.P, self.steps = P, steps
        self.t = np.arange(schedule.shape[2]) * dt
        self.schedule = schedule                       # runs × object parameters × times
        self._rollout = Kernel(structure.rollout_over_runs(self.runs))
        self.pipeline = pipeline and self.runs == 1
        split = WORKER_RECORDS if self.pipeline else 0
        self._split = split
        self._worker_outputs = structure.outputs_over_steps(split) if split else None
        self._outputs = structure.outputs_over_steps(CHUNK - split, self.runs)
        self._pool = ThreadPoolExecutor(max_workers=1) if self.pipeline else None
        self._states = self._advance(s0.T, 0)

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
        u = self.schedule[:, :, block].transpose(1, 0, 2).reshape(self.schedule.shape[1], runs * CHUNK)
        X, = self._rollout.views(start.T, np.tile(self.t[block], runs), u, self.P)
        out[:, 1:] = X.reshape((n, CHUNK, runs), order="F").transpose(2, 1, 0)
        return out

    def _outputs_of(self, kernel: Kernel, states: np.ndarray, begin: int) -> np.ndarray:
        """Outputs (runs × records × entries) of the records ``states`` starting at ``begin``."""
        runs, count, n = states.shape
        block = slice(begin, begin + count)
        u = self.schedule[:, :, block].transpose(1, 0, 2).reshape(self.schedule.shape[1], runs * count)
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


