"""The MuJoCo plant as a chunk source of the one rollout driver (:mod:`coopctl.sim.rollout`): the
step-API controller closes the loop on MuJoCo at the scenario's dt, and each chunk of control
steps comes back as records in the model plant's layouts, followed by what only MuJoCo
measures.

Per control step k (t_k = k·dt): read the plant (object and robots, grasp wrenches, the wrist
sensors' λ_I, slip, tilt, what the wheel contacts did), form the λ_I the controller is given,
run the controller's compiled step (:class:`coopctl.control.controller.Controller`, its allocation-free path: the
measurements — with redundant robots or the estimator also every robot's measured ζ̇ — written
into its bound :attr:`~coopctl.control.controller.Controller.input`,
:meth:`~coopctl.control.controller.Controller.evaluate`, its :attr:`~coopctl.control.controller.Controller.output`
read), hold its torques over the period (MuJoCo's substeps; its actuators saturate them at
their effort limits) and advance ϑ̂ by explicit Euler, as a digital controller does. The
controller is given

- ``force="model"``: the model's λ_I at the measured state. Without torque limits it is the
  model plant's, λ_Id + (I + K_f)⁻¹(λ_I⁰ + F) with the true parameters and disturbances — the
  rigid force loop closed exactly, as on the model plant (MODEL §5): one call of the model
  plant's compiled outputs function per step. With torque limits the model plant is the held
  loop (:mod:`coopctl.sim.held_loop`, MODEL §11), whose sensors give λ_I from the grippers'
  wrenches under the torques applied over the last period; here the same function of the
  measured state and those torques (one call of the held plant's compiled sensors per step),
  for any force law;
- ``force="measured"``: the wrist sensors' λ_I = −(WᵀW)⁻¹WᵀF_e from MuJoCo's grasp
  forces, with the scenario's force law: the paper's, or the integral law with
  its online estimate of the robots (:mod:`coopctl.control.force_law`), which the controller's step
  runs itself from the measured λ_I.

Where the λ_I given depends on the torques applied (measured, or the held loop's sensors), the
first step sees those the controller asks for at t = 0 with λ_I = λ_Id, as the held loop's
first step does: the controller's step is evaluated once on its initial state (which is then
written back) and MuJoCo's forward dynamics under its torques gives the sensors' reading.

Records. The state record is the model plant's [x_o, ẋ_o, q (MuJoCo's), the redundant robots'
ζ̇ (MuJoCo's), ϑ̂ (the controller's), x_od, ∫rᵀK_p r] and, with the integral law, the law's
state as the controller's step left it (z, and the estimator's π̂, P, Φ_f, y_f); x_od is
integrated by Simpson's rule on ẋ_od, which is what the model plant's RK4 step does with it,
and ∫rᵀK_p r by the trapezoidal rule. The output
record is the model plant's outputs function at the measured state (ẋ_od, ẍ_od, e_o, r, the
closure residual, cond J_e, κ, rᵀℳr), with what MuJoCo measured or the controller applied in
place of the model's: ζ̇ (measured), ẍ_o (MuJoCo's acceleration at t_k under τ_k), λ_I (the
one the controller was given), τ (applied) and the wheels' required friction (MuJoCo's
|f_t|/f_n from the contact forces, as ``wheel_friction``); with torque limits the held loop's
``tau_command`` and ``saturated``; then :data:`MUJOCO_RECORDS`. Except for the model plant's
exact force loop, the outputs of a chunk are one mapped call after the chunk, of the outputs
without the blocks MuJoCo gives (:data:`~coopctl.sim.closed_loop.MEASURED_OUTPUTS`) — with two
threads on the second while the next chunk is stepped — so the per-step work is the plant,
the read-out and the controller.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np

from coopctl.control.controller import Controller
from coopctl.control.force_law import SHARED_STATE
from coopctl.model.robot import RobotModel, load_robot
from coopctl.model_format.errors import InputError
from coopctl.sim.closed_loop import CHUNK, MEASURED_OUTPUTS, PipelinedSource
from coopctl.sim.description import Scenario
from coopctl.sim.held_loop import efforts
from coopctl.sim.mujoco.from_scenario import scenario_plant
from coopctl.sim.mujoco.mjcf import SceneOptions
from coopctl.sim.setup import Setup
from coopctl.symbolic.kernel import Kernel
from coopctl.symbolic.layout import Layout

FORCE_SOURCES = ("model", "measured")
MUJOCO_RECORDS = {
    "lambda_I_measured": "the wrist sensors' internal force −(WᵀW)⁻¹WᵀF_e",
    "F_e": "grasp wrenches per robot, world axes: [f_x, f_y, f_z, τ_β] (planar4, the grasp constraints' "
           "forces) or [f; m] about the gripper frame's origin (spatial6, the wrist sensor's)",
    "lateral_slip": "each platform's sideways speed [m/s] (the model has 0)",
    "tilt": "each platform's angle from level [rad] (the model has 0)",
    "wheel_friction": "the friction coefficient each robot's wheels used, the larger |f_t|/f_n of the two",
    "wheel_load": "the smaller normal force of each robot's wheels [N] (0: a wheel off the ground)",
    "wheel_slip": "the larger ground speed of each robot's wheel contact points [m/s] (the model has 0)",
    "U_b": "the controller's internal-force input",
}
"""The output records of the MuJoCo plant beyond the model plant's."""


def mujoco_output_layout(setup: Setup) -> Layout:
    """The model plant's output layout — the held loop's, with ``tau_command`` and
    ``saturated``, when the robots' torques are limited — (same blocks, same offsets: the
    monitor and the metrics read it unchanged) followed by :data:`MUJOCO_RECORDS`."""
    structure = setup.structure
    base = setup.held.output_layout if setup.held is not None else structure.output_layout
    layout = base.copy("y_mujoco")
    m, n_lambda = structure.m, structure.n_lambda
    layout.add("lambda_I_measured", n_lambda).add_per_robot("F_e", [structure.task.size] * m)
    layout.add("lateral_slip", m).add("tilt", m).add("wheel_friction", m).add("wheel_load", m)
    layout.add("wheel_slip", m).add("U_b", n_lambda)
    return layout


def torque_limited(scenario: Scenario, robots: Sequence[RobotModel] | None = None) -> bool:
    """Whether an actuator of the scenario's robots has a torque limit (the model plant is then
    the held loop); ``robots``: their loaded models (default: loaded here)."""
    robots = robots or [load_robot(r.model, r.robot_file) for r in scenario.controller.robots]
    return any(np.isfinite(e).any() for e in efforts(scenario, robots))


def check_force(scenario: Scenario, force: str, robots: Sequence[RobotModel] | None = None) -> None:
    """Refuse a force source the scenario's force law cannot use: the integral law takes the
    model's λ_I only as the held loop's sensors give it (torque-limited robots)."""
    if force not in FORCE_SOURCES:
        raise InputError("option --force", None, f"expected one of {', '.join(FORCE_SOURCES)}, got {force!r}")
    if (scenario.controller.force_law.law == "integral" and force != "measured"
            and not torque_limited(scenario, robots)):
        raise InputError(scenario.source, "controller.force_law",
                         'force_law = "integral" is a law for measured internal forces: with robots '
                         "without torque limits the model's λ_I is the exact force loop of the paper's "
                         "law; run it with --force measured")


def _rows_copier(target: np.ndarray | tuple, source: np.ndarray | tuple) -> Callable[[], None]:
    """A call that copies per-robot rows ``source`` into ``target`` (arrays, or tuples of rows)."""
    if isinstance(target, tuple):
        pairs = list(zip(target, source))

        def copy() -> None:
            for t, s in pairs:
                t[:] = s
        return copy
    return lambda: np.copyto(target, source)


def _stacked(tau: np.ndarray | tuple) -> np.ndarray:
    """The robots' torques stacked robot by robot."""
    return np.concatenate(tau) if isinstance(tau, tuple) else tau.ravel()


class _ChunkRecords:
    """A chunk's per-step records before they are assembled; two alternate when one chunk's
    outputs are assembled on a second thread while the next chunk is stepped."""

    def __init__(self, n: int, sensors: int, n_theta: int, n_tau: int, n_lambda: int, n_task: int,
                 n_law: int | None, n_model: int, n_s: int):
        self.rows = np.zeros((n, sensors))
        self.thetas = np.zeros((n, n_theta))
        self.taus = np.zeros((n, n_tau))
        self.fed = np.zeros((n, n_lambda))
        self.U_b = np.zeros((n, n_lambda))
        self.accelerations = np.zeros((n, n_task))
        self.law_states = None if n_law is None else np.zeros((n, n_law))
        self.model_outputs = np.zeros((n, n_model))
        self.states = np.zeros((n, n_s))
        self.begin, self.count, self.done = 0, 0, 0
        self.x_od = self.objects = None
        self.failure: tuple[int, str] | None = None


class MujocoLoop(PipelinedSource):
    """The chunk source (see the module docstring): one run, CHUNK control steps a chunk.
    ``controller``: any object with the controller's allocation-free step (``theta_hat0``,
    ``input``, ``evaluate(t)``, ``output``, ``state``; with the integral law also
    ``state_layout``), default the set-up's. After each chunk,
    :attr:`failure` is (record within the chunk, cause) when MuJoCo found the simulation
    unstable there (its records from there on are NaN). With ``pipeline``, a chunk's records
    are assembled (the outputs' compiled call) on a second thread while the next chunk is
    stepped: the same records, a chunk of MuJoCo ahead."""

    def __init__(self, setup: Setup, force: str = "model", options: SceneOptions | None = None,
                 controller=None, pipeline: bool = False):
        sc, structure = setup.scenario, setup.structure
        check_force(sc, force, setup.team.robots)
        self.setup, self.force, self.structure = setup, force, structure
        self.steps, self.dt = sc.steps, sc.dt
        self.runs, self.chunk = 1, CHUNK
        self.plant = plant = scenario_plant(setup, options)
        self.controller = controller or Controller(sc.controller, structure.controller)
        self.theta_hat = np.array(self.controller.theta_hat0, dtype=float)
        self.layout = mujoco_output_layout(setup)
        self.widths = (structure.state_layout.size, self.layout.size)
        self.failure: tuple[int, str] | None = None
        held = setup.held
        # the model plant's exact force loop, per step; else the outputs of a chunk in one call
        self._exact_loop = force == "model" and held is None
        self._held_sensors = force == "model" and held is not None

        s, y, sensors = structure.state_layout, self.layout, plant.sensor_layout
        # the sensors' x_o, ẋ_o, q lead like the state's: one copy fills them
        self._lead = s.slice("q").stop
        if sensors["q"][0].stop != self._lead or s.slice("x_o").start != 0:
            raise AssertionError("sensor and state layouts disagree")
        self._theta, self._x_od, self._dissipation = (s.slice(b) for b in ("theta_hat", "x_od", "dissipation"))
        # the redundant robots' measured ζ̇ in the state: (state columns, sensor columns)
        rates = np.cumsum([0, *plant.rates])
        zeta = sensors["zeta_dot"][0].start
        redundant = [i for i, r in enumerate(structure.redundant) if r]
        self._nu = (np.concatenate([np.arange(s.robot_slice("zeta_dot", i).start, s.robot_slice("zeta_dot", i).stop)
                                    for i in redundant]),
                    np.concatenate([zeta + np.arange(rates[i], rates[i + 1]) for i in redundant])) if redundant else None
        # the integral law's state: the same blocks, in the same order, in both layouts
        law = [b for b in SHARED_STATE if b in s.blocks]
        self._law = slice(s.slice(law[0]).start, s.slice(law[-1]).stop) if law else None
        self._controller_law = (slice(self.controller.state_layout.slice(law[0]).start,
                                      self.controller.state_layout.slice(law[-1]).stop) if law else None)
        self._sensed = {block: sensors[name][0] for block, name in (
            ("zeta_dot", "zeta_dot"), ("lambda_I_measured", "lambda_I"), ("F_e", "F_e"),
            ("lateral_slip", "lateral_slip"), ("tilt", "tilt"), ("wheel_friction", "wheel_friction"),
            ("wheel_load", "wheel_load"), ("wheel_slip", "wheel_slip"), ("required_friction", "wheel_friction"))}
        self._sensor_lambda = sensors["lambda_I"][0]
        self._y = {b: y.slice(b) for b in ("xddot_o", "lambda_I", "tau", "r", "U_b")}
        if not set(MEASURED_OUTPUTS) <= {*self._sensed, *self._y}:
            raise AssertionError("a block the measured outputs leave out is not recorded from MuJoCo")
        self._saturation = (y.slice("tau_command"), y.slice("saturated")) if held is not None else None
        self._model_width = structure.output_layout.size
        self._K_p = sc.controller.gains.K_p
        self._P = setup.parameters

        n_s, n_theta, n_tau = s.size, self._theta.stop - self._theta.start, plant.effort.size
        sizes = (CHUNK, plant.sensor_vector.size, n_theta, n_tau, structure.n_lambda, structure.task.size,
                 None if self._law is None else self._law.stop - self._law.start, self._model_width, n_s)
        pipeline = pipeline and not self._exact_loop      # its outputs come per step: nothing to overlap
        self._buffers = [_ChunkRecords(*sizes) for _ in range(2 if pipeline else 1)]
        self._ahead: _ChunkRecords | None = None      # a chunk stepped, not yet returned
        self._pool = ThreadPoolExecutor(max_workers=1) if pipeline else None
        self._applied = np.zeros(n_tau)              # the torques held over the last period

        if self._exact_loop:
            self._outputs_now = Kernel(structure.compiled["outputs"])
            self._outputs_now.inputs[3][:] = self._P
        else:
            # the held loop's library, which its sensors need, has the same function
            self._outputs_chunk = (Kernel(held.outputs_chunk) if self._held_sensors
                                   else structure.measured_outputs_over_steps(CHUNK))
        if self._held_sensors:
            self._sensors_now = Kernel(held.compiled["held_sensors"])
            self._sensors_now.inputs[4][:] = self._P
            self._held_lambda = self._sensors_now.outputs[0][held.sensor_layout.slice("lambda_I")]
        t, p = ca.SX.sym("t"), ca.DM(sc.controller.desired.vector())
        xdot_od = sc.controller.desired.velocity(t, p)
        self._n_x_od = xdot_od.numel()
        # ẋ_od at every half step of a chunk and the next chunk's start: Simpson's rule
        self._desired_velocity = Kernel(ca.Function("xdot_od", [t], [ca.densify(xdot_od)])
                                        .map(2 * CHUNK + 1))
        self._x_od_start = np.array(sc.controller.desired.x0, dtype=float)
        self._object = sc.plant.object_true.at(0.0)
        plant.set_object_inertials(*self._object)
        self._dissipated, self._last_power = 0.0, None
        self._broken: str | None = None
        meas, given = plant.measurement, self.controller.input
        self._give = [_rows_copier(given.x_o, meas.x_o), _rows_copier(given.xdot_o, meas.xdot_o),
                      _rows_copier(given.q, meas.q)]
        if given.zeta_dot is not None:
            self._give.append(_rows_copier(given.zeta_dot, meas.zeta_dot))
        if force == "measured" or self._held_sensors:
            self._start()

    def _start(self) -> None:
        """The sensors at t = 0 under the torques the controller asks for there with
        λ_I = λ_Id (module docstring); the controller's state is written back."""
        controller, plant = self.controller, self.plant
        saved = controller.state.copy()
        plant.read()
        for give in self._give:
            give()
        controller.input.theta_hat[:] = self.theta_hat
        controller.input.lambda_I[:] = self.setup.scenario.controller.gains.lambda_Id
        controller.evaluate(0.0)
        self._applied[:] = np.clip(_stacked(controller.output.tau), -plant.effort, plant.effort)
        controller.state[:] = saved
        plant.accelerate(self._applied)

    # ---- one chunk -------------------------------------------------------------------
    def _desired_positions(self, begin: int) -> np.ndarray:
        """x_od at records begin … begin+CHUNK (Simpson's rule from the previous chunk's end)."""
        t0 = begin * self.dt
        (v,) = self._desired_velocity.views(t0 + np.arange(2 * CHUNK + 1) * (self.dt / 2))
        v = v.reshape(self._n_x_od, 2 * CHUNK + 1, order="F")
        increments = self.dt / 6 * (v[:, 0:-1:2] + 4 * v[:, 1::2] + v[:, 2::2])
        x = np.empty((CHUNK + 1, self._n_x_od))
        x[0] = self._x_od_start
        np.cumsum(increments.T, axis=0, out=x[1:])
        x[1:] += self._x_od_start
        return x

    def records(self, begin: int) -> tuple[np.ndarray, np.ndarray]:
        chunk, self._ahead = self._ahead, None
        if chunk is not None and chunk.begin != begin:
            raise AssertionError(f"records of {begin} asked for, {chunk.begin} stepped ahead")
        if chunk is None:
            if self._broken is not None:       # an earlier chunk ended in MuJoCo's reset
                self.failure = (0, self._broken)
                nan = np.full((1, CHUNK, 1), np.nan)
                return nan * np.ones(self.widths[0]), nan * np.ones(self.widths[1])
            chunk = self._step_chunk(begin, self._buffers[0])
        if self._pool is not None and self._broken is None and begin + CHUNK <= self.steps:
            assembled = self._pool.submit(self._assemble, chunk)
            free = self._buffers[1] if chunk is self._buffers[0] else self._buffers[0]
            self._ahead = self._step_chunk(begin + CHUNK, free)
            states, outputs = assembled.result()
        else:
            states, outputs = self._assemble(chunk)
        self.failure = chunk.failure
        return states[None], outputs[None]

    def _step_chunk(self, begin: int, chunk: _ChunkRecords) -> _ChunkRecords:
        """Step the control steps of the chunk starting at record ``begin`` into ``chunk``."""
        sc = self.setup.scenario
        chunk.begin, chunk.failure = begin, None
        chunk.x_od = self._desired_positions(begin)
        chunk.objects = objects = np.atleast_2d(sc.plant.object_true.at((begin + np.arange(CHUNK)) * self.dt))
        switches = set(np.flatnonzero(np.any(objects != np.vstack([self._object, objects[:-1]]), axis=1)).tolist())
        chunk.count = min(CHUNK, self.steps + 1 - begin)
        chunk.done = self._steps(chunk, switches)
        self._x_od_start = chunk.x_od[CHUNK]
        return chunk

    def _steps(self, chunk: _ChunkRecords, switches: set[int]) -> int:
        """Run the control steps of the chunk's records begin … begin+count−1; returns how
        many records are good (count, or fewer when MuJoCo found the simulation unstable)."""
        begin, count, x_od, objects = chunk.begin, chunk.count, chunk.x_od, chunk.objects
        plant, controller, dt, last = self.plant, self.controller, self.dt, self.steps
        sensed = plant.sensor_vector
        given, told = controller.input, controller.output
        give = self._give
        rows, fed, thetas, taus, U_b = chunk.rows, chunk.fed, chunk.thetas, chunk.taus, chunk.U_b
        accelerations, acceleration = chunk.accelerations, plant.object_acceleration
        measured = sensed[self._sensor_lambda]
        effort, applied = plant.effort, self._applied
        low = -effort
        commanded = np.empty_like(applied)
        law_states = chunk.law_states
        if law_states is not None:
            law_state = controller.state[self._controller_law]
        lead, nu = self._lead, self._nu
        if self._exact_loop:
            now = self._outputs_now
            t_in, s_in, u_in = now.inputs[0], now.inputs[1], now.inputs[2]
            y_now = now.outputs[0]
            theta_in, x_od_in = self._theta, self._x_od
            modelled = chunk.model_outputs
            lam = y_now[self.structure.output_layout.slice("lambda_I")]
        elif self._held_sensors:
            held = self._sensors_now
            x_in, t_in, tau_in, u_in = held.inputs[:4]
            lam = self._held_lambda
        else:
            lam = measured
        theta = self.theta_hat.copy()          # advanced in place, step by step
        increment = np.empty_like(theta)
        for j in range(count):
            k = begin + j
            t = k * dt
            if j in switches:
                self._object = objects[j]
                plant.set_object_inertials(*self._object)
            plant.read()
            rows[j] = sensed
            if self._exact_loop:
                t_in[0] = t
                s_in[:lead] = sensed[:lead]
                if nu is not None:
                    s_in[nu[0]] = sensed[nu[1]]
                s_in[theta_in] = theta
                s_in[x_od_in] = x_od[j]
                u_in[:] = self._object
                now.evaluate()
                modelled[j] = y_now
            elif self._held_sensors:
                t_in[0] = t
                x_in[:lead] = sensed[:lead]
                if nu is not None:
                    x_in[nu[0]] = sensed[nu[1]]
                tau_in[:] = applied
                u_in[:] = self._object
                held.evaluate()
            fed[j] = lam
            for copy in give:
                copy()
            given.theta_hat[:], given.lambda_I[:] = theta, lam
            controller.evaluate(t)
            thetas[j] = theta
            commanded[:] = _stacked(told.tau)
            # the saturation at the effort limits (np.clip costs four times as much)
            np.minimum(np.maximum(commanded, low, out=applied), effort, out=applied)
            taus[j] = commanded
            U_b[j] = told.U_b
            if law_states is not None:
                law_states[j] = law_state
            if k == last:                      # the last record: nothing is stepped from it
                accelerations[j] = plant.accelerate(applied)
                break
            stepped = plant.step(applied)
            accelerations[j] = acceleration
            if not stepped:
                self._broken = plant.unstable or "MuJoCo found the simulation unstable and reset it"
                self.theta_hat = theta
                if j + 1 < count:
                    chunk.failure = (j + 1, self._broken)
                return j + 1
            theta += np.multiply(told.theta_hat_dot, dt, out=increment)
        self.theta_hat = theta
        return count

    def _assemble(self, chunk: _ChunkRecords) -> tuple[np.ndarray, np.ndarray]:
        """State and output records of the chunk (see the module docstring): its first
        ``done`` records, then NaN after MuJoCo's reset, or the last record again past the
        run's end."""
        done, states, rows = chunk.done, chunk.states, chunk.rows
        states[:, :self._lead] = rows[:, :self._lead]
        if self._nu is not None:
            states[:, self._nu[0]] = rows[:, self._nu[1]]
        states[:, self._theta] = chunk.thetas
        states[:, self._x_od] = chunk.x_od[:CHUNK]
        states[:, self._dissipation] = 0.0
        if self._law is not None:
            states[:, self._law] = chunk.law_states
        outputs = np.empty((CHUNK, self.layout.size))
        if self._exact_loop:
            outputs[:, :self._model_width] = chunk.model_outputs
        else:
            t = (chunk.begin + np.arange(CHUNK)) * self.dt
            (Y,) = self._outputs_chunk.views(t, states.T, chunk.objects.T, self._P)
            outputs[:, :self._model_width] = Y.T
        y = self._y
        for block, columns in self._sensed.items():
            outputs[:, self.layout.slice(block)] = rows[:, columns]
        outputs[:, y["xddot_o"]] = chunk.accelerations
        outputs[:, y["lambda_I"]] = chunk.fed
        effort = self.plant.effort
        outputs[:, y["tau"]] = np.clip(chunk.taus, -effort, effort)
        if self._saturation is not None:
            outputs[:, self._saturation[0]] = chunk.taus
            outputs[:, self._saturation[1]] = np.abs(chunk.taus) > effort
        outputs[:, y["U_b"]] = chunk.U_b
        # ∫ rᵀK_p r by the trapezoidal rule over the records
        r = outputs[:done, y["r"]]
        power = np.einsum("ki,ij,kj->k", r, self._K_p, r)
        if done:
            # the first record of the run has D = 0: its "previous" power is its own, and
            # D(0) = 0 takes back that first half-interval pair
            first = self._last_power is None
            previous = power[0] if first else self._last_power
            steps = np.concatenate([[previous], power])
            dissipated = self._dissipated + np.cumsum(self.dt / 2 * (steps[:-1] + steps[1:]))
            if first:
                dissipated -= self.dt * power[0]
            states[:done, self._dissipation] = dissipated[:, None]
        if done:
            self._dissipated, self._last_power = float(dissipated[-1]), float(power[-1])
        states = states.copy()
        if done < chunk.count:                 # MuJoCo reset its data: nothing after is the run
            states[done:], outputs[done:] = np.nan, np.nan
        elif done < CHUNK:                     # past the run's end: the last record again
            states[done:], outputs[done:] = states[done - 1], outputs[done - 1]
        return states, outputs
