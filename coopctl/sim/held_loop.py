"""The model plant driven by torques, closed by the controller's own step as a digital
controller closes it on a robot: sampled at dt, torques saturated at the actuators' limits and
held over the period (MODEL §11).

Per control step k (t_k = k·dt): the plant's state x_k = [x_o, ẋ_o, q, ν] and what its
sensors give — ζ̇ and the internal force λ_I under the torques still applied, τ_{k−1} — go into
the controller's compiled step (:class:`coopctl.control.controller.Controller`, the same step
the exported C package runs); its torques are clipped at ± the efforts, ϑ̂ advances by
explicit Euler, and the plant's RK4 step under the held τ_k gives x_{k+1} and the sensors
there. At t = 0 the sensors see the torques the controller asks for with λ_I = λ_Id.

The loop is the continuous loop's limit as dt → 0 only while no actuator saturates, and the
internal-force loop is then a sampled one: with the paper's law e_I,k+1 = λ_I⁰ + F − K_f e_I,k,
stable only for |eig K_f| < 1 (:func:`check_held_law`); the integral law has its own dynamics.

Records are in the model plant's layouts: the state [x, ϑ̂, x_od (the controller's),
∫rᵀK_p r (trapezoidal), the integral law's state], and the model plant's outputs at the state
with what this loop measured or applied in place of the model's (ζ̇, λ_I and ẍ_o as sensed at
t_k, τ applied), then :data:`HELD_RECORDS`. The outputs of a chunk are one mapped call on a
second thread while the main thread runs the next chunk's control steps.
"""
from __future__ import annotations

import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import cached_property

import casadi as ca
import numpy as np

from coopctl.control.controller import Controller
from coopctl.control.force_law import SHARED_STATE
from coopctl.dynamics.coupled import ObjectSpaceModel, RobotTerms
from coopctl.dynamics.grasps import ObjectGrasps
from coopctl.model_format.errors import InputError
from coopctl.sim.closed_loop import CHUNK, ClosedLoopStructure, plant_state_layout, rk4
from coopctl.sim.description import Scenario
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
    """The torque-driven model plant of a closed-loop structure, compiled: ``held_step`` (x,
    t, τ, u, P) → x_next, the sensors there; ``held_sensors`` (x, t, τ, u, P) → the sensors at
    x; ``outputs``, the model plant's recorded outputs. P is the closed loop's parameter vector."""

    def __init__(self, structure: ClosedLoopStructure):
        self.structure = st = structure
        robots = st.team.robots
        self.state_layout = plant_state_layout("x", st.task, robots, st.redundant)
        rates = [rob.dims.quasi_velocities for rob in robots]
        self.torque_layout = Layout("tau").add_per_robot("tau", rates)
        self.sensor_layout = (Layout("z").add("lambda_I", st.n_lambda).add_per_robot("zeta_dot", rates)
                              .add("xddot_o", st.task.size))
        self.output_layout = st.output_layout.copy("y_held")
        self.output_layout.add_per_robot("tau_command", rates).add_per_robot("saturated", rates)
        if st.state_layout.slice("x_o").start != 0 or st.state_layout.slice("theta_hat").start != self.state_layout.size:
            raise AssertionError("the plant's state is not the closed loop's leading blocks")

    def rate(self, t: ca.SX, x: ca.SX, tau: ca.SX, u: ca.SX, P: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(ẋ, sensors) at (t, x) under the applied torques τ (MODEL §11): each robot's terms
        with B¹_i τ_i applied, ℳ ẍ_o = −(𝒞 ẋ_o + 𝒢 + 𝒟 − Σ L_iᵀ B¹_i τ_i), a redundant
        robot's ζ̈_i, and λ_I from the grippers' wrenches."""
        st = self.structure
        s, torques = self.state_layout.split(x), self.torque_layout.split(tau)["tau"]
        Pb, ub = st.parameter_layout.split(P), st.schedule_layout.split(u)

        def arguments(group: int, robots: tuple[int, ...]) -> dict[str, ca.SX]:
            def columns(block: list[ca.SX]) -> ca.SX:
                return ca.horzcat(*(block[i] for i in robots))
            values = {"p": columns(Pb["robot_true"]), "disturbance": columns(Pb["disturbance"]), "t": t,
                      "tau": columns(torques)}
            if st.robot_functions[group].redundant:
                values["nu"] = columns(s["zeta_dot"])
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
        if "zeta_dot" in self.state_layout.blocks:
            rates["zeta_dot"] = [ca.mtimes(y["accel_map"], xddot_o) + y["accel_offset"] if "accel_map" in y
                                 else ca.SX(0, 1) for y in shares]
        sensors = {"lambda_I": model.internal_force_of_motion(xddot_o), "zeta_dot": [y["zeta_dot"] for y in shares],
                   "xddot_o": xddot_o}
        return self.state_layout.join(rates), self.sensor_layout.join(sensors)

    def _functions(self) -> list[ca.Function]:
        st = self.structure
        sizes = {"x": self.state_layout.size, "t": 1, "tau": self.torque_layout.size,
                 "u": st.schedule_layout.size, "P": st.parameter_layout.size}
        sx = {name: ca.SX.sym(name, size) for name, size in sizes.items()}
        rate = ca.Function("held_rate", list(sx.values()),
                           list(self.rate(sx["t"], sx["x"], sx["tau"], sx["u"], sx["P"])), list(sx),
                           ["x_dot", "sensors"], {"cse": True})
        sensors = ca.Function("held_sensors", list(sx.values()), [rate(*sx.values())[1]], list(sx), ["sensors"])
        x, t, tau, u, P = (ca.MX.sym(name, size) for name, size in sizes.items())
        dt = P[st.parameter_layout.slice("dt")]
        x_next = rk4(lambda t_k, x_k: rate(x_k, t_k, tau, u, P)[0], t, x, dt, st.task)
        step = ca.Function("held_step", [x, t, tau, u, P], [x_next, rate(x_next, t + dt, tau, u, P)[1]],
                           list(sizes), ["x_next", "sensors"])
        return [step, sensors, st.outputs_function]

    @cached_property
    def compiled(self) -> CompiledFunctions:
        """held_step, held_sensors and outputs, compiled (cached like the closed loop)."""
        return self.structure.controller.compiled_once("held_plant", ["held_step", "held_sensors", "outputs"],
                                                       self._functions)

    @cached_property
    def outputs_chunk(self) -> Kernel:
        """The model plant's outputs of a chunk's records (t 1×CHUNK, s and u stacked, P shared)."""
        return Kernel(self.compiled["outputs"].map("outputs_chunk", "serial", CHUNK, [3], []))


_HELD: dict[ClosedLoopStructure, HeldPlant] = {}
_HELD_LOCK = threading.Lock()


def held_plant(structure: ClosedLoopStructure) -> HeldPlant:
    """The (cached) torque-driven plant of a closed-loop structure, built once under a lock."""
    with _HELD_LOCK:
        if structure not in _HELD:
            _HELD[structure] = HeldPlant(structure)
        return _HELD[structure]


class HeldLoop:
    """The chunk source of the held loop (see the module docstring): one run, CHUNK control
    steps a chunk; with ``pipeline`` the outputs of a chunk are computed on a second thread
    while the next chunk's steps run."""

    def __init__(self, setup, held: HeldPlant, pipeline: bool = True):
        sc, st = setup.scenario, setup.structure
        self.setup, self.held, self.structure = setup, held, st
        self.steps, self.dt = sc.steps, sc.dt
        self.runs, self.chunk = 1, CHUNK
        self.widths = (st.state_layout.size, held.output_layout.size)
        self.controller = Controller(sc.controller, st.controller)
        self.effort = np.concatenate(efforts(sc, setup.team.robots))
        self._P = setup.parameters
        self._step = Kernel(held.compiled["held_step"])
        self._step.inputs[4][:] = self._P
        self._outputs = held.outputs_chunk
        s = st.state_layout
        self._n_x = held.state_layout.size
        self._x = np.array(setup.initial_state[:self._n_x], dtype=float)
        self._theta_hat = np.array(setup.initial_state[s.slice("theta_hat")], dtype=float)
        self._dissipated, self._last_power = 0.0, None
        law = [b for b in SHARED_STATE if b in s.blocks]
        c = self.controller.state_layout
        self._law = slice(s.slice(law[0]).start, s.slice(law[-1]).stop) if law else None
        self._controller_law = slice(c.slice(law[0]).start, c.slice(law[-1]).stop) if law else None
        self._controller_x_od = c.slice("x_od")
        self._K_p = sc.controller.gains.K_p
        self._tau = np.zeros(held.torque_layout.size)
        self._sensors = self._initial_sensors()
        self._pool = ThreadPoolExecutor(max_workers=1) if pipeline else None
        self._next = self._run(0)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()

    def __enter__(self) -> HeldLoop:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- the control step -------------------------------------------------------------
    def _object_at(self, t: np.ndarray) -> np.ndarray:
        return np.atleast_2d(self.setup.scenario.plant.object_true.at(t))

    def _give(self, sensors: np.ndarray) -> None:
        """The controller's inputs from the plant's state and its sensors."""
        held, c = self.held, self.controller
        x, given = self._x, c.input
        layout, z = held.state_layout, held.sensor_layout
        given.x_o[:] = x[layout.slice("x_o")]
        given.xdot_o[:] = x[layout.slice("xdot_o")]
        _flat_copy(given.q, x[layout.slice("q")])
        given.theta_hat[:] = self._theta_hat
        given.lambda_I[:] = sensors[z.slice("lambda_I")]
        if given.zeta_dot is not None:
            _flat_copy(given.zeta_dot, sensors[z.slice("zeta_dot")])

    def _commanded(self) -> np.ndarray:
        tau = self.controller.output.tau
        return np.concatenate(tau) if isinstance(tau, tuple) else tau.reshape(-1)

    def _initial_sensors(self) -> np.ndarray:
        """The sensors at t = 0 under the torques the controller asks for with λ_I = λ_Id
        (the controller is put back to its initial state after that call)."""
        sensors = Kernel(self.held.compiled["held_sensors"])
        z = self.held.sensor_layout
        guess = np.zeros(z.size)
        guess[z.slice("lambda_I")] = self.setup.scenario.controller.gains.lambda_Id
        _, u = self._inputs_at(0)
        # ζ̇ of the sensors at rest of the torques: they do not depend on τ
        reading, = sensors.views(self._x, 0.0, self._tau, u, self._P)
        guess[z.slice("zeta_dot")] = reading[z.slice("zeta_dot")]
        self._give(guess)
        self.controller.evaluate(0.0)
        tau = np.clip(self._commanded(), -self.effort, self.effort)
        self.controller.state[:] = self.controller.initial_state
        reading, = sensors.views(self._x, 0.0, tau, u, self._P)
        return reading.copy()

    def _inputs_at(self, step: int) -> tuple[float, np.ndarray]:
        t = step * self.dt
        return t, self._object_at(np.array([t]))[0]

    def _run(self, begin: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The control steps of records begin … begin+CHUNK−1: states, sensors, commanded and
        applied torques (CHUNK rows each); past the run's end, the last record again."""
        st, c = self.structure, self.controller
        n_s = st.state_layout.size
        s = st.state_layout
        states = np.empty((CHUNK, n_s))
        sensors = np.empty((CHUNK, self._sensors.size))
        commanded = np.empty((CHUNK, self._tau.size))
        applied = np.empty((CHUNK, self._tau.size))
        powers = np.empty(CHUNK)
        count = max(0, min(CHUNK, self.steps + 1 - begin))
        times = (begin + np.arange(CHUNK)) * self.dt
        objects = self._object_at(times)
        step = self._step
        x_in, t_in, tau_in, u_in = step.inputs[:4]
        x_next, sensed = step.outputs
        theta, x_od, dissipation = s.slice("theta_hat"), s.slice("x_od"), s.slice("dissipation")
        for k in range(count):
            t = times[k]
            self._give(self._sensors)
            c.evaluate(t)
            command = self._commanded()
            np.clip(command, -self.effort, self.effort, out=self._tau)
            r = c.output.r
            power = float(r @ self._K_p @ r)
            if self._last_power is not None:
                self._dissipated += self.dt / 2 * (self._last_power + power)
            self._last_power = power
            row = states[k]
            row[:self._n_x] = self._x
            row[theta] = self._theta_hat
            row[x_od] = c.state[self._controller_x_od]
            row[dissipation] = self._dissipated
            if self._law is not None:
                row[self._law] = c.state[self._controller_law]
            sensors[k], commanded[k], applied[k], powers[k] = self._sensors, command, self._tau, power
            self._theta_hat += self.dt * c.output.theta_hat_dot
            x_in[:], t_in[0], tau_in[:], u_in[:] = self._x, t, self._tau, objects[k]
            step.evaluate()
            self._x[:], self._sensors[:] = x_next, sensed
        for block in (states, sensors, commanded, applied):
            block[count:] = block[count - 1] if count else 0.0
        return states, sensors, commanded, applied

    def _assemble(self, begin: int, chunk: tuple) -> np.ndarray:
        """The output records of a chunk's states (see the module docstring)."""
        states, sensors, commanded, applied = chunk
        held, z = self.held, self.held.sensor_layout
        y = held.output_layout
        objects = self._object_at((begin + np.arange(CHUNK)) * self.dt)
        model, = self._outputs.views((begin + np.arange(CHUNK)) * self.dt, states.T, objects.T, self._P)
        outputs = np.empty((CHUNK, y.size))
        width = self.structure.output_layout.size
        outputs[:, :width] = model.reshape(width, CHUNK).T
        outputs[:, y.slice("lambda_I")] = sensors[:, z.slice("lambda_I")]
        outputs[:, y.slice("zeta_dot")] = sensors[:, z.slice("zeta_dot")]
        outputs[:, y.slice("xddot_o")] = sensors[:, z.slice("xddot_o")]
        outputs[:, y.slice("tau")] = applied
        outputs[:, y.slice("tau_command")] = commanded
        outputs[:, y.slice("saturated")] = np.abs(commanded) > self.effort
        return outputs

    def records(self, begin: int) -> tuple[np.ndarray, np.ndarray]:
        chunk = self._next
        if self._pool is not None:
            future = self._pool.submit(self._assemble, begin, chunk)
            self._next = self._run(begin + CHUNK)
            outputs = future.result()
        else:
            outputs = self._assemble(begin, chunk)
            self._next = self._run(begin + CHUNK)
        return chunk[0][None], outputs[None]


def _flat_copy(target: np.ndarray | tuple[np.ndarray, ...], values: np.ndarray) -> None:
    """Write stacked per-robot values into a controller's bound rows (one array, or rows of
    their sizes)."""
    if isinstance(target, tuple):
        start = 0
        for row in target:
            row[:] = values[start:start + row.size]
            start += row.size
    else:
        target.reshape(-1)[:] = values
