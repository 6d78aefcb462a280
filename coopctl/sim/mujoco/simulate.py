"""A set-up scenario on the MuJoCo plant: its chunk source (:mod:`coopctl.sim.mujoco.chunk_source`)
through the one rollout driver (:mod:`coopctl.sim.rollout`), with the model plant's monitor and
metrics and what MuJoCo adds to them.

The monitor also stops a run when MuJoCo found the simulation unstable (it then resets its
data), when a platform tilts beyond :data:`MAX_TILT` (it is tipping over, which the planar
model excludes) and when a wheel leaves the ground (it can no longer roll as the model's
wheels do). The metrics add ``max_lateral_slip`` (the platforms' sideways speed, m/s),
``max_tilt`` (rad), ``max_wheel_slip`` (m/s: the wheel contact points' ground speed, which
the model has 0), ``max_wheel_friction`` (the friction coefficient the wheels used,
|f_t|/f_n), ``min_wheel_load`` (N: the least normal force on a wheel) and
``max_e_I_measured_after_1s`` (the wrist sensors' internal-force error), over every step.
"""
from __future__ import annotations

import threading
from collections.abc import Callable

import mujoco
import numpy as np

from coopctl.symbolic.layout import Layout
from coopctl.sim.metrics import Peak, RunMetrics
from coopctl.sim.monitor import Monitor
from coopctl.sim.description import WHEEL_FRICTION
from coopctl.sim.mujoco.chunk_source import MujocoLoop
from coopctl.sim.mujoco.mjcf import SceneOptions
from coopctl.sim.rollout import drive
from coopctl.sim.setup import Setup
from coopctl.sim.simulate import RunResult, check_record_memory, run_metrics, run_monitor

MAX_TILT = 0.2
"""rad: a platform tilted further is tipping over."""
PAPER_LAW_ON_MEASURED_FORCES = (
    "The paper's force law U_b = λ_Id − K_f e_I + F with K_f = {K_f:g} assumes that the commanded "
    "internal force appears in the measured λ_I at once, as in the rigid model; in MuJoCo's "
    "compliant chain it builds up over milliseconds, and a gain this high around that response "
    "diverges. Use force_law = \"integral\" for measured forces (or --force model)")


def wheels_off_the_ground(load: np.ndarray) -> np.ndarray:
    """Per robot (last axis) whether one of its wheels is off the ground (``wheel_load`` 0)."""
    with np.errstate(invalid="ignore"):
        return load <= 0


class MujocoMonitor:
    """The model plant's stop checks (:func:`coopctl.sim.simulate.run_monitor`), MuJoCo's
    instability as the cause of the records it spoiled, the tilt bound, wheels off the
    ground, and a diagnosis that says why the paper's force law fails on measured forces and,
    for a wheel off the ground, what the wheels did just before."""

    def __init__(self, base: Monitor, source: MujocoLoop, layout: Layout, explain: str | None):
        self.base, self.source, self.explain = base, source, explain
        self._tilt, self._load = layout.slice("tilt"), layout.slice("wheel_load")
        self._friction = layout.slice("wheel_friction")
        self._lifted: np.ndarray | None = None        # the robots of a wheel-off stop of run 0

    def first_problems(self, states: np.ndarray, outputs: np.ndarray) -> list[tuple[int, str] | None]:
        found = self.base.first_problems(states, outputs)

        def first(flags: np.ndarray, cause) -> None:
            for run in np.flatnonzero(flags.any(axis=1)):
                index = int(np.argmax(flags[run]))
                if found[run] is None or index < found[run][0]:
                    found[run] = (index, cause(outputs[run, index]))

        with np.errstate(invalid="ignore"):
            tilted = outputs[..., self._tilt].max(axis=-1) > MAX_TILT
        off = wheels_off_the_ground(outputs[..., self._load])
        first(off.any(axis=-1), self._off_the_ground)
        if found[0] is not None and self._lifted is None and off[0, found[0][0]].any():
            self._lifted = np.flatnonzero(off[0, found[0][0]])
        first(tilted, lambda _: f"a platform tilted beyond {MAX_TILT:g} rad: it is tipping over, "
                                "which the planar model excludes")
        failure = self.source.failure
        if failure is not None and found[0] is not None and found[0][0] == failure[0]:
            found[0] = failure
        return found

    def _off_the_ground(self, output: np.ndarray) -> str:
        robots = ", ".join(f"robot {i + 1}" for i in np.flatnonzero(wheels_off_the_ground(output[self._load])))
        return f"a wheel left the ground on {robots}: it no longer rolls as the model's wheels do"

    def diagnosis(self, state: np.ndarray, output: np.ndarray, at_start: bool) -> str:
        told = self._wheels(output, at_start) if self._lifted is not None else self.base.diagnosis(state, output, at_start)
        return told if self.explain is None else f"{told}. {self.explain}"

    def _wheels(self, output: np.ndarray, at_start: bool) -> str:
        """How much of the friction the lifted robots' wheels used, and their loads, at a
        record: at the limit μ, the motion asks for more traction than the tyres give (MuJoCo
        holds a wheel that would slide on its friction cone, pressing it into the ground, and
        past that lifts it, MODEL §10); below it, the load moved off the wheel."""
        mu = self.source.plant.scene.options.friction
        mu = WHEEL_FRICTION if mu is None else mu
        used, load = output[self._friction][self._lifted], output[self._load][self._lifted]
        where = "at the initial state" if at_start else "at the last good step"
        parts = ", ".join(f"robot {i + 1}'s wheels used |f_t|/f_n = {u:.3g} with a load of {n:.3g} N"
                          for i, u, n in zip(self._lifted, used, load))
        verdict = (f"at the friction limit μ = {mu:g}: the motion asks for more traction than the wheels' "
                   f"friction gives" if used.max() >= 0.999 * mu else
                   "below the friction limit: the platform's load moved off the wheel")
        return f"{where} {parts}: {verdict}"


class MujocoMetrics:
    """The model plant's metrics (:func:`coopctl.sim.simulate.run_metrics`) and MuJoCo's own."""

    def __init__(self, base: RunMetrics, layout: Layout):
        self.base, self.settle = base, base.windows.settle
        self._slip, self._tilt = layout.slice("lateral_slip"), layout.slice("tilt")
        self._friction, self._load = layout.slice("wheel_friction"), layout.slice("wheel_load")
        self._wheel_slip = layout.slice("wheel_slip")
        self._measured, self._desired = layout.slice("lambda_I_measured"), layout.slice("lambda_Id")
        self.peaks = {key: Peak(1) for key in ("max_lateral_slip", "max_tilt", "max_wheel_slip",
                                                "max_wheel_friction", "max_e_I_measured_after_1s",
                                                "min_wheel_load")}   # a minimum as the peak of −values

    def add(self, t: np.ndarray, states: np.ndarray, outputs: np.ndarray, valid: np.ndarray) -> None:
        self.base.add(t, states, outputs, valid)
        y, p = outputs[:1], self.peaks
        p["max_lateral_slip"].add(np.abs(y[..., self._slip]).max(axis=-1), valid[:1])
        p["max_tilt"].add(y[..., self._tilt].max(axis=-1), valid[:1])
        p["max_wheel_slip"].add(y[..., self._wheel_slip].max(axis=-1), valid[:1])
        p["max_wheel_friction"].add(y[..., self._friction].max(axis=-1), valid[:1])
        p["min_wheel_load"].add(-y[..., self._load].min(axis=-1), valid[:1])
        p["max_e_I_measured_after_1s"].add(np.linalg.norm(y[..., self._measured] - y[..., self._desired], axis=-1),
                                           valid[:1] & (t >= self.settle))

    def summary(self, run: int = 0) -> dict[str, object]:
        sign = {"min_wheel_load": -1.0}
        return {**self.base.summary(run),
                **{key: None if np.isnan(v := peak.result()[0]) else sign.get(key, 1.0) * float(v)
                   for key, peak in self.peaks.items()}}


def simulate_mujoco(setup: Setup, force: str = "model", options: SceneOptions | None = None,
                    progress: Callable[[float, float], None] | None = None, record_every: int = 1,
                    stop: threading.Event | None = None, controller=None, threads: int = 2) -> RunResult:
    """Run a set-up scenario on MuJoCo (see the module docstring); ``force`` says where the
    controller's λ_I comes from (``model`` or ``measured``, :mod:`coopctl.sim.mujoco.chunk_source`);
    ``controller``: any object with the controller's allocation-free step, default the
    set-up's; with two ``threads`` a chunk's records are assembled while the next is stepped
    (the same records). Records, metrics, interruption and partial results as
    :func:`coopctl.sim.simulate.simulate`'s."""
    sc, structure = setup.scenario, setup.structure
    check_record_memory(sc, structure, record_every)
    with MujocoLoop(setup, force, options, controller, pipeline=threads > 1) as source:
        explain = (PAPER_LAW_ON_MEASURED_FORCES.format(K_f=float(np.abs(sc.controller.gains.K_f).max()))
                   if force == "measured" and sc.controller.force_law.law == "paper" else None)
        monitor = MujocoMonitor(run_monitor(setup), source, source.layout, explain)
        metrics = MujocoMetrics(run_metrics(setup, 1, source.layout), source.layout)
        rollout = drive(source, sc.steps, sc.dt, monitor, metrics, record_every, progress, stop)
    plant = source.plant
    return RunResult.of_rollout(
        setup, rollout, source.layout, lambda index: sc.plant.object_true.at(index * sc.dt), record_every,
        plant={"plant": "mujoco", "force": force,
               "mujoco": {"version": mujoco.__version__, "timestep_s": plant.timestep,
                          "substeps": plant.substeps, "scene_changes": list(plant.scene.changes)}})
