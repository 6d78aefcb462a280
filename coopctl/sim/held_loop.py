"""The model plant driven by torques, closed by the controller's own step as a digital
controller closes it on a robot: sampled at dt, torques saturated at the actuators' limits and
held over the period (MODEL §11).

One control period (t_k = k·dt): the plant's state x_k = [x_o, ẋ_o, q, ν] and what its sensors
give — ζ̇ and the internal force λ_I under the torques still applied, τ_{k−1} — go into the
controller's step (:func:`coopctl.control.controller.controller_step_functions`, the step the
Python :class:`~coopctl.control.controller.Controller` and the exported C package run); its
torques are clipped at ± the efforts, ϑ̂ advances by explicit Euler, and the plant's RK4 step
under the held τ_k gives x_{k+1} and the sensors there. At t = 0 the sensors see the torques
the controller asks for with λ_I = λ_Id. A chunk of periods is one compiled call (the
closed loop's tower of unrolled calls, :func:`~coopctl.sim.closed_loop.repeated`).

The loop is the continuous loop's limit as dt → 0 only while no actuator saturates, and its
internal-force loop is a sampled one: with the paper's law e_I,k+1 = λ_I⁰ + F − K_f e_I,k,
stable only for |eig K_f| < 1 (:func:`check_held_law`); the integral law has its own dynamics.
Likewise the motion's gain: K_p dt must stay below about twice the smallest object-space
inertia ℳ (light wrists make that small in rotation).

Records are in the model plant's layouts: the state [x, ϑ̂, x_od (the controller's), ∫rᵀK_p r
(trapezoidal), the integral law's state], and the model plant's outputs at the state with what
this loop sensed or applied in place of the model's (ζ̇, λ_I and ẍ_o as sensed at t_k, τ
applied), then :data:`HELD_RECORDS`. The outputs of a chunk are one mapped call on a second
thread while the next chunk rolls out.
"""
from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import cached_property, lru_cache

import casadi as ca
import numpy as np

from coopctl.control.controller import controller_state_layout, controller_step_functions
from coopctl.control.force_law import SHARED_STATE
from coopctl.dynamics.coupled import ObjectSpaceModel, RobotTerms
from coopctl.dynamics.grasps import ObjectGrasps
from coopctl.dynamics.traction import grasped_traction
from coopctl.model_format.errors import InputError
from coopctl.sim.closed_loop import (CHUNK, CHUNK_LEVELS, ClosedLoopStructure, PipelinedSource, plant_state_layout,
                                     repeated, rk4, robot_columns)
from coopctl.sim.description import Scenario
from coopctl.sim.robot_functions import disturbance
from coopctl.symbolic.compiled import CompiledFunctions
from coopctl.symbolic.kernel import Kernel
from coopctl.symbolic.layout import Layout

HELD_RECORDS = {
    "tau_command": "the torques the controller asked for, before saturation",
    "saturated": "1 where an actuator's command exceeded its effort limit, else 0",
}
"""The output records of the held loop beyond the model plant's."""


def efforts(scenario: Scenario, robots: Sequence) -> list[np.ndarray]:
    """Each robot's torque limits, wheels first: the scenario's override, else its robot
    file's URDF efforts (∞ where it states none)."""
    return [np.asarray(r.effort if r.effort is not None else rob.limits.effort, dtype=float)
            for r, rob in zip(scenario.plant.robots, robots)]


def check_held_law(scenario: Scenario) -> None:
    """Refuse the paper's force law with a gain the sampled force loop cannot follow."""
    law = scenario.controller.force_law
    if law.law != "paper":
        return
    K_f = np.atleast_2d(scenario.controller.force_gains()[1])
    radius = float(np.abs(np.linalg.eigvals(K_f)).max()) if K_f.size else 0.0
    if radius >= 1.0:
        raise InputError(scenario.source, "controller.K_f",
                         f"the robots' torques are limited, so the model plant samples the controller at dt "
                         f"and its internal-force loop e_I ← λ_I⁰ + F − K_f e_I diverges unless every "
                         f"eigenvalue of K_f is below 1 in magnitude (largest: {radius:.3g}); use a smaller "
                         f'K_f, or force_law = "integral"')


class HeldPlant:
    """The held loop of a closed-loop structure, compiled (:attr:`compiled`): the torque-driven
    plant (:meth:`rate`; ``held_sensors`` (x, t, τ, u, P) → the sensors at x), one control
    period ``held_control_step`` (s, t, u, P_held) → s_next and a chunk of them
    ``held_rollout``, and the model plant's ``outputs``. P is the closed loop's parameter
    vector, P_held (:attr:`parameter_layout`) adds the efforts."""

    def __init__(self, structure: ClosedLoopStructure):
        self.structure = st = structure
        robots = st.team.robots
        self.state_layout = plant_state_layout("x", st.task, robots, st.redundant)
        rates = [rob.dims.quasi_velocities for rob in robots]
        self.torque_layout = Layout("tau").add_per_robot("tau", rates)
        self.sensor_layout = (Layout("z").add("lambda_I", st.n_lambda).add_per_robot("zeta_dot", rates)
                              .add("xddot_o", st.task.size).add_per_robot("zeta_ddot", rates)
                              .add_per_robot("grasp_wrench", [st.task.size] * st.m))
        n_tau = self.torque_layout.size
        self.loop_layout = (Layout("h").add("x", self.state_layout.size).add("theta_hat", len(st.base.kept))
                            .add("controller", controller_state_layout(st.controller).size)
                            .add("sensors", self.sensor_layout.size).add("tau_command", n_tau).add("tau", n_tau)
                            .add("r", st.task.size))
        self.parameter_layout = st.parameter_layout.copy("P_held").add("effort", n_tau)
        self.output_layout = st.output_layout.copy("y_held")
        self.output_layout.add_per_robot("tau_command", rates).add_per_robot("saturated", rates)
        if st.state_layout.slice("x_o").start != 0 or st.state_layout.slice("theta_hat").start != self.state_layout.size:
            raise AssertionError("the plant's state is not the closed loop's leading blocks")

    def rate(self, t: ca.SX, x: ca.SX, tau: ca.SX, u: ca.SX, P: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(ẋ, sensors) at (t, x) under the applied torques τ (MODEL §11): each robot's terms
        with B¹_i τ_i applied, ℳ ẍ_o = −(𝒞 ẋ_o + 𝒢 + 𝒟 − Σ L_iᵀ B¹_i τ_i), the robots' ζ̈_i
        (a redundant robot's a state rate), the object's wrench on each gripper and λ_I from them."""
        st = self.structure
        s, torques = self.state_layout.split(x), self.torque_layout.split(tau)["tau"]
        Pb, ub = st.parameter_layout.split(P), st.schedule_layout.split(u)

        def arguments(group: int, robots: tuple[int, ...]) -> dict[str, ca.SX]:
            values = {"p": robot_columns(Pb["robot_true"], robots), "t": t,
                      "disturbance": robot_columns(Pb["disturbance"], robots), "tau": robot_columns(torques, robots)}
            if st.robot_functions[group].redundant:
                values["nu"] = robot_columns(s["zeta_dot"], robots)
            return values

        shares = st._per_robot(s, lambda functions: functions.plant, arguments)
        symbolic = st.team.robots[0].symbolic
        model = ObjectSpaceModel(ObjectGrasps(st.task, symbolic, s["x_o"], st.grasps),
                                 [RobotTerms(inertia=y["inertia"], force=y["force"], wrench_map=y["wrench_map"],
                                             wrench_offset=y["wrench_offset"]) for y in shares],
                                 symbolic, s["xdot_o"], ub["object_true"])
        xddot_o = model.object_acceleration(ca.SX.zeros(st.task.size))
        rates = {"x_o": st.task.pose_rate(s["x_o"], s["xdot_o"]), "xdot_o": xddot_o,
                 "q": [y["q_dot"] for y in shares]}
        zeta_ddot = [ca.mtimes(y["accel_map"], xddot_o) + y["accel_offset"] for y in shares]
        if "zeta_dot" in self.state_layout.blocks:
            rates["zeta_dot"] = [a if redundant else ca.SX(0, 1) for a, redundant in zip(zeta_ddot, st.redundant)]
        sensors = {"lambda_I": model.internal_force_of_motion(xddot_o), "zeta_dot": [y["zeta_dot"] for y in shares],
                   "xddot_o": xddot_o, "zeta_ddot": zeta_ddot,
                   "grasp_wrench": [ca.mtimes(y["wrench_map"], xddot_o) + y["wrench_offset"] for y in shares]}
        return self.state_layout.join(rates), self.sensor_layout.join(sensors)

    def traction(self, t: ca.SX, x: ca.SX, sensors: ca.SX, tau: ca.SX, P: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Each robot's larger required μ of its wheels and its traction residual (MODEL §10) at
        (t, x) under τ, from what the sensors there hold (ζ̇_i, ζ̈_i, the object's wrench on the
        gripper): (m, 2m)."""
        st = self.structure
        q, z = self.state_layout.split(x)["q"], self.sensor_layout.split(sensors)
        torques, Pb = self.torque_layout.split(tau)["tau"], st.parameter_layout.split(P)
        results = [grasped_traction(rob, st.task, q[i], z["zeta_dot"][i], z["zeta_ddot"][i], torques[i],
                                    z["grasp_wrench"][i], disturbance(Pb["disturbance"][i], t, rob.dims.coordinates),
                                    Pb["robot_true"][i]) for i, rob in enumerate(st.team.robots)]
        return ca.vertcat(*(mu for mu, _ in results)), ca.vertcat(*(residual for _, residual in results))

    def _functions(self) -> list[ca.Function]:
        st = self.structure
        sizes = {"x": self.state_layout.size, "t": 1, "tau": self.torque_layout.size,
                 "u": st.schedule_layout.size, "P": st.parameter_layout.size}
        sx = {name: ca.SX.sym(name, size) for name, size in sizes.items()}
        rate = ca.Function("held_rate", list(sx.values()),
                           list(self.rate(sx["t"], sx["x"], sx["tau"], sx["u"], sx["P"])), list(sx),
                           ["x_dot", "sensors"], {"cse": True})
        sensors = ca.Function("held_sensors", list(sx.values()), [rate(*sx.values())[1]], list(sx), ["sensors"])
        z = ca.SX.sym("z", self.sensor_layout.size)
        traction = ca.Function("held_traction", [sx["t"], sx["x"], z, sx["tau"], sx["P"]],
                               list(self.traction(sx["t"], sx["x"], z, sx["tau"], sx["P"])),
                               ["t", "x", "sensors", "tau", "P"], ["required_friction", "residual"], {"cse": True})
        control = self._control_step(rate)
        # the records take λ_I, ζ̇, ẍ_o from the sensors, τ and the wheels' friction from the loop
        return [repeated(control, CHUNK_LEVELS, "held_rollout"), control, sensors, traction,
                st.measured_outputs_function]

    def _control_step(self, rate: ca.Function) -> ca.Function:
        """One control period (s, t, u, P_held) → s_next, s = :attr:`loop_layout`: the
        controller's step on the sensed state, its torques clipped at ± the efforts, ϑ̂ by
        explicit Euler, the plant's RK4 step under the held torques and the sensors after it."""
        st, h = self.structure, self.loop_layout
        s, t = ca.MX.sym("s", h.size), ca.MX.sym("t")
        u, P = ca.MX.sym("u", st.schedule_layout.size), ca.MX.sym("P", self.parameter_layout.size)
        b, Pb = {name: s[h.slice(name)] for name in h.blocks}, {name: P[self.parameter_layout.slice(name)]
                                                                    for name in ("dt", "effort")}
        x = self.state_layout.split(b["x"])
        z = self.sensor_layout.split(b["sensors"])
        measured = {"x_o": x["x_o"], "xdot_o": x["xdot_o"], "q": ca.vertcat(*x["q"]), "theta_hat": b["theta_hat"],
                    "lambda_I": z["lambda_I"], "zeta_dot": ca.vertcat(*z["zeta_dot"])}
        step = self.controller_step
        n_controller = st.controller.parameter_layout.size
        arguments = {"state": b["controller"], "t": t, "P": P[:n_controller],
                     **{name: measured[name] for name in step.name_in() if name in measured}}
        out = step.call(arguments)
        tau = ca.fmin(ca.fmax(out["tau"], -Pb["effort"]), Pb["effort"])
        dt = Pb["dt"]
        x_next = rk4(lambda t_k, x_k: rate(x_k, t_k, tau, u, P[:st.parameter_layout.size])[0], t, b["x"], dt, st.task)
        sensed = rate(x_next, t + dt, tau, u, P[:st.parameter_layout.size])[1]
        following = {"x": x_next, "theta_hat": b["theta_hat"] + dt * out["theta_hat_dot"],
                     "controller": out["state_next"], "sensors": sensed, "tau_command": out["tau"],
                     "tau": tau, "r": out["r"]}
        s_next = ca.vertcat(*(following[name] for name in h.blocks))
        return ca.Function("held_control_step", [s, t, u, P], [s_next], ["s", "t", "u", "P"], ["s_next"])

    @cached_property
    def controller_step(self) -> ca.Function:
        """The controller's step (:func:`coopctl.control.controller.controller_step_functions`)."""
        return controller_step_functions(self.structure.controller)[0]

    @cached_property
    def compiled(self) -> CompiledFunctions:
        """held_rollout (CHUNK periods), held_control_step, held_sensors, held_traction and the
        model plant's outputs without what the held loop gives itself
        (:attr:`~coopctl.sim.closed_loop.ClosedLoopStructure.measured_outputs_function`), compiled
        (cached like the closed loop)."""
        return self.structure.controller.compiled_once(
            "held_loop", ["held_rollout", "held_control_step", "held_sensors", "held_traction", "outputs"],
            self._functions,
            {"chunk": list(CHUNK_LEVELS)})

    @cached_property
    def outputs_chunk(self) -> ca.Function:
        """The compiled ``outputs`` of a chunk's records (t 1×CHUNK, s and u stacked, P shared);
        each chunk source binds its own buffers to it (:class:`Kernel`)."""
        return self.compiled["outputs"].map("outputs_chunk", "serial", CHUNK, [3], [])

    @cached_property
    def traction_chunk(self) -> ca.Function:
        """``held_traction`` of a chunk's records (t 1×CHUNK, x, sensors and τ stacked, P shared)."""
        return self.compiled["held_traction"].map("traction_chunk", "serial", CHUNK, [4], [])

    def parameters(self, setup) -> np.ndarray:
        """P_held of a set-up: the closed loop's P and the actuators' efforts (an unlimited one
        as the largest float, which clips nothing)."""
        effort = np.concatenate(efforts(setup.scenario, setup.team.robots))
        return np.concatenate([setup.parameters, np.minimum(effort, np.finfo(float).max)])

    def initial_loop_state(self, setup) -> np.ndarray:
        """s(0): the plant's and the controller's initial states, and the sensors at t = 0
        under the torques the controller asks for with λ_I = λ_Id (module docstring)."""
        st, h, z = self.structure, self.loop_layout, self.sensor_layout
        P = self.parameters(setup)
        u = np.atleast_2d(setup.scenario.plant.object_true.at(np.array([0.0])))[0]
        x0 = setup.initial_state[:self.state_layout.size]
        sensors = Kernel(self.compiled["held_sensors"])
        guess = sensors(x0, 0.0, np.zeros(self.torque_layout.size), u, setup.parameters)
        guess[z.slice("lambda_I")] = setup.scenario.controller.gains.lambda_Id
        controller = controller_state_layout(st.controller)
        law = ({} if st.integral is None else
               st.integral.initial_state([r.nominal_parameters for r in setup.scenario.controller.robots],
                                         setup.scenario.controller.force_law.estimator_prior, step=True))
        c0 = controller.pack({"t": 0.0, "x_od": setup.scenario.controller.desired.x0, **law})
        n = self.torque_layout.size
        s0 = h.pack({"x": x0, "theta_hat": setup.initial_state[st.state_layout.slice("theta_hat")],
                     "controller": c0, "sensors": guess, "tau_command": np.zeros(n), "tau": np.zeros(n),
                     "r": np.zeros(st.task.size)})
        first = Kernel(self.compiled["held_control_step"])(s0, 0.0, u, P)
        s0[h.slice("sensors")] = sensors(x0, 0.0, first[h.slice("tau")], u, setup.parameters)
        s0[h.slice("tau")] = first[h.slice("tau")]       # what the sensors are under, as at every s_k
        return s0


@lru_cache(maxsize=None)
def held_plant(structure: ClosedLoopStructure) -> HeldPlant:
    """The (cached) held loop of a closed-loop structure; its compiled code is the controller
    structure's, compiled once under that structure's lock whichever instance asks."""
    return HeldPlant(structure)


class HeldLoop(PipelinedSource):
    """The chunk source of the held loop (see the module docstring): one run, CHUNK control
    periods a chunk, one compiled call; with ``pipeline`` the outputs of a chunk are computed
    on a second thread while the next chunk rolls out."""

    def __init__(self, setup, held: HeldPlant, pipeline: bool = True):
        sc, st = setup.scenario, setup.structure
        self.setup, self.held, self.structure = setup, held, st
        self.steps, self.dt = sc.steps, sc.dt
        self.runs, self.chunk = 1, CHUNK
        self.widths = (st.state_layout.size, held.output_layout.size)
        self.effort = np.concatenate(efforts(sc, setup.team.robots))
        self._P, self._P_held = setup.parameters, held.parameters(setup)
        self._rollout = Kernel(held.compiled["held_rollout"])
        self._outputs, self._traction = Kernel(held.outputs_chunk), Kernel(held.traction_chunk)
        self._K_p = sc.controller.gains.K_p
        h, s, c = held.loop_layout, st.state_layout, controller_state_layout(st.controller)
        law = [b for b in SHARED_STATE if b in s.blocks]
        controller = h.slice("controller").start
        # where the records' blocks come from in the loop's state: (record slice, loop slice, of s_k+1)
        self._copies = [(slice(0, held.state_layout.size), h.slice("x"), False),
                        (s.slice("theta_hat"), h.slice("theta_hat"), False),
                        (s.slice("x_od"), _shifted(c.slice("x_od"), controller), True)]
        if law:
            self._copies.append((slice(s.slice(law[0]).start, s.slice(law[-1]).stop),
                                 _shifted(slice(c.slice(law[0]).start, c.slice(law[-1]).stop), controller), True))
        self._dissipation = s.slice("dissipation")
        self._dissipated, self._last_power = 0.0, None
        self._pool = ThreadPoolExecutor(max_workers=1) if pipeline else None
        start = held.initial_loop_state(setup)
        self._next = self._advance(start, 0)

    def _objects(self, begin: int, count: int) -> np.ndarray:
        return np.atleast_2d(self.setup.scenario.plant.object_true.at((begin + np.arange(count)) * self.dt))

    def _advance(self, start: np.ndarray, begin: int) -> np.ndarray:
        """The loop's states s_begin … s_begin+CHUNK (CHUNK+1 rows); past the run's end, copies."""
        out = np.empty((CHUNK + 1, start.size))
        out[0] = start
        if begin >= self.steps:
            out[1:] = start
            return out
        X, = self._rollout.views(start, (begin + np.arange(CHUNK)) * self.dt, self._objects(begin, CHUNK).T,
                                 self._P_held)
        out[1:] = X.reshape(start.size, CHUNK, order="F").T
        return out

    def _states(self, loop: np.ndarray) -> np.ndarray:
        """The chunk's records in the model plant's state layout from the loop's states: the
        plant and ϑ̂ of s_k, what the controller's step at t_k left of s_k+1."""
        states = np.empty((CHUNK, self.widths[0]))
        for target, source, after in self._copies:
            states[:, target] = loop[1:, source] if after else loop[:-1, source]
        r = loop[1:, self.held.loop_layout.slice("r")]
        power = np.einsum("ki,ij,kj->k", r, self._K_p, r)
        previous = power[0] if self._last_power is None else self._last_power
        increments = self.dt / 2 * (np.r_[previous, power[:-1]] + power)
        if self._last_power is None:
            increments[0] = 0.0
        states[:, self._dissipation] = (self._dissipated + np.cumsum(increments))[:, None]
        self._dissipated, self._last_power = states[-1, self._dissipation][0], power[-1]
        return states

    def _assemble(self, begin: int, loop: np.ndarray, states: np.ndarray) -> np.ndarray:
        """The output records of a chunk (see the module docstring)."""
        held, z, h = self.held, self.held.sensor_layout, self.held.loop_layout
        y = held.output_layout
        t = (begin + np.arange(CHUNK)) * self.dt
        model, = self._outputs.views(t, states.T, self._objects(begin, CHUNK).T, self._P)
        outputs = np.empty((CHUNK, y.size))
        width = self.structure.output_layout.size
        outputs[:, :width] = model.reshape(width, CHUNK, order="F").T
        sensors = loop[:-1, h.slice("sensors")]
        for block in ("lambda_I", "zeta_dot", "xddot_o"):
            outputs[:, y.slice(block)] = sensors[:, z.slice(block)]
        commanded = loop[1:, h.slice("tau_command")]
        outputs[:, y.slice("tau")] = loop[1:, h.slice("tau")]
        outputs[:, y.slice("tau_command")] = commanded
        outputs[:, y.slice("saturated")] = np.abs(commanded) > self.effort
        # the plant's traction at x_k under the torques held up to t_k, which its sensors there saw
        friction, _ = self._traction.views(t, loop[:-1, h.slice("x")].T, sensors.T, loop[:-1, h.slice("tau")].T,
                                           self._P)
        outputs[:, y.slice("required_friction")] = friction.T
        return outputs

    def records(self, begin: int) -> tuple[np.ndarray, np.ndarray]:
        loop = self._next
        states = self._states(loop)
        if self._pool is not None:
            future = self._pool.submit(self._assemble, begin, loop, states)
            self._next = self._advance(loop[-1], begin + CHUNK)
            outputs = future.result()
        else:
            outputs = self._assemble(begin, loop, states)
            self._next = self._advance(loop[-1], begin + CHUNK)
        return states[None], outputs[None]


def _shifted(block: slice, offset: int) -> slice:
    return slice(block.start + offset, block.stop + offset)
