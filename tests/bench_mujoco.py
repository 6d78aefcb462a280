"""``make bench``, the MuJoCo plant: the bare ``mj_step`` loop of the exported paper scene,
the plant's step and sensor read-out, the controller's step, and the closed loop per control
step (λ_I from the model, and measured with the integral force law), each the median (and
min) of repeats. Writes results/bench_mujoco.json. Nothing here asserts."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import mujoco
import numpy as np

PROJECT = Path(__file__).resolve().parent.parent

from bench import python_call_time as per_call, stats  # noqa: E402  (tests/ is on the path)
from coopctl.controller import Controller, ControlOutput  # noqa: E402
from coopctl.mujoco.closed_loop import run_mujoco, sensor_map  # noqa: E402
from coopctl.mujoco.force_estimator import EstimatorSettings, InternalForceParameterEstimator  # noqa: E402
from coopctl.mujoco.force_law import IntegralForceSettings  # noqa: E402
from coopctl.mujoco.from_scenario import scenario_plant  # noqa: E402
from coopctl.scenario import load_scenario  # noqa: E402


class Replay:
    """A stand-in for the controller that costs (almost) nothing: the outputs of a run, step
    by step, so that the loop's own cost can be timed."""

    def __init__(self, run, theta_hat0):
        self.theta_hat0 = theta_hat0
        r = run.records
        self.outputs = [ControlOutput(tau=r["tau"][k], theta_hat_dot=np.zeros_like(theta_hat0),
                                      U_a=None, U_b=r["U_b"][k], e_o=r["e_o"][k], r=None, kappa=0.0)
                        for k in range(len(run.t))]
        self.k = 0

    def step(self, t, x_o, xdot_o, q, theta_hat, lambda_I):
        out = self.outputs[self.k]
        self.k += 1
        return out


def main() -> int:
    sc = load_scenario("paper")
    plant = scenario_plant(sc, None, sensor_map(sc))
    model, data = plant.model, plant.data
    # a state in motion: 0.2 s of the closed loop with λ_I from the model
    warm = run_mujoco(sc.with_changes(duration=0.2), force="model")
    tau = warm.records["tau"][-1]
    plant.reset(warm.records["q"][-1], warm.records["x_o"][-1], warm.records["xdot_o"][-1],
                warm.records["zeta_dot"][-1])
    data.ctrl[:] = tau.ravel()
    substeps = plant.substeps
    bare = per_call(lambda: mujoco.mj_step(model, data, substeps), 2000)
    step = per_call(lambda: plant.step(tau), 2000)
    read = per_call(plant.read, 20000)
    controller = Controller(sc)
    meas = plant.read()
    theta = controller.theta_hat0
    lam = sc.gains.lambda_Id
    ctrl_step = per_call(lambda: controller.step(0.0, meas.x_o, meas.xdot_o, meas.q, theta, lam), 500)
    rob = sc.robot
    estimator = InternalForceParameterEstimator(rob, sensor_map(sc), rob.to_base(sc.nominal_parameters),
                                                sc.dt, EstimatorSettings())
    estimator.update(meas.x_o, meas.q, meas.zeta_dot, meas.lambda_I, lam)
    estimate = per_call(lambda: estimator.update(meas.x_o, meas.q, meas.zeta_dot, meas.lambda_I, lam), 2000)
    loops = {}
    for label, kwargs in (("force_model", {"force": "model"}),
                          ("force_measured_integral", {"force": "measured", "force_law": "integral",
                                                       "law_settings": IntegralForceSettings()}),
                          ("force_measured_integral_estimated_robots", {
                              "force": "measured", "force_law": "integral",
                              "law_settings": IntegralForceSettings(), "estimator": EstimatorSettings()})):
        walls, parts = [], []
        for _ in range(3):
            run = run_mujoco(sc.with_changes(duration=2.0), **kwargs)
            walls.append(run.wall_time_s / (len(run.t) - 1))
            parts.append(run.timing)
        loops[label] = {"per_step_s": stats(walls),
                        "parts_s": {k: float(np.median([p[k] for p in parts])) for k in parts[0]}}
    # the loop around a controller that costs nothing: the records of a run replayed; and the
    # bare mj_step loop along the same run (its torques replayed open loop)
    replay = run_mujoco(sc.with_changes(duration=2.0), force="measured", force_law="integral")
    taus = replay.records["tau"][:-1].reshape(len(replay.t) - 1, -1).copy()

    def bare_replay() -> None:
        plant.reset(np.array([r.q0 for r in sc.robots]), sc.x_o0, sc.xdot_o0)
        for tau_k in taus:
            data.ctrl[:] = tau_k
            mujoco.mj_step(model, data, substeps)
    bare_along = per_call(bare_replay, 1, 3)
    bare_along = {k: v / len(taus) if k != "n" else v for k, v in bare_along.items()}
    walls = []
    for _ in range(3):
        run = run_mujoco(sc.with_changes(duration=2.0), force="measured", force_law="integral",
                         controller=Replay(replay, controller.theta_hat0))
        walls.append(run.wall_time_s / (len(run.t) - 1))
    loops["measured_integral_replayed_controller"] = {"per_step_s": stats(walls), "parts_s": {
        k: float(v) for k, v in run.timing.items()}}
    bare_s = bare_along["median"]
    report = {
        "mujoco_version": mujoco.__version__, "timestep_s": model.opt.timestep,
        "substeps_per_control_step": substeps, "control_period_s": sc.dt,
        "bare_mj_step_per_control_step_s": bare, "bare_mj_step_along_the_run_s": bare_along,
        "plant_step_s": step, "plant_read_s": read,
        "controller_step_s": ctrl_step, "estimator_update_s": estimate, "closed_loop": loops,
    }
    for label, loop in loops.items():
        per = loop["per_step_s"]["median"]
        without_controller = per - loop["parts_s"]["controller"]
        loop["ratio_to_bare"] = per / bare_s
        loop["ratio_to_bare_without_controller"] = without_controller / bare_s
        loop["ratio_with_15us_controller"] = (without_controller + 15e-6) / bare_s
    out = PROJECT / "results" / "bench_mujoco.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    us = 1e6
    print(f"\n== MuJoCo plant ({mujoco.__version__}, timestep {model.opt.timestep * 1e3:g} ms, "
          f"{substeps} substeps per {sc.dt * 1e3:g} ms control step; median / min) ==")
    print(f"  bare mj_step × {substeps} (one control step)  {bare['median'] * us:7.1f} / {bare['min'] * us:6.1f} µs; "
          f"along the run's torques (the ratios' base) {bare_along['median'] * us:.1f} / {bare_along['min'] * us:.1f} µs")
    print(f"  plant.step (torques, disturbances)   {step['median'] * us:7.1f} / {step['min'] * us:6.1f} µs")
    print(f"  plant.read (all sensors, λ_I)        {read['median'] * us:7.1f} / {read['min'] * us:6.1f} µs")
    print(f"  Controller.step (today's)            {ctrl_step['median'] * us:7.1f} / {ctrl_step['min'] * us:6.1f} µs")
    print(f"  force estimator update (compiled)    {estimate['median'] * us:7.1f} / {estimate['min'] * us:6.1f} µs")
    for label, loop in loops.items():
        per, parts = loop["per_step_s"], loop["parts_s"]
        print(f"  closed loop, {label:<40} {per['median'] * us:7.1f} µs/step = {loop['ratio_to_bare']:.1f}× bare "
              f"(controller {parts['controller'] * us:.0f}, plant {parts['plant_step'] * us:.0f}, "
              f"read {parts['read'] * us:.0f}, force {parts['force'] * us:.0f} µs); without the controller "
              f"{loop['ratio_to_bare_without_controller']:.2f}×, with a 15 µs controller "
              f"{loop['ratio_with_15us_controller']:.2f}×   target ≤ 3×")
    return 0


if __name__ == "__main__":
    sys.exit(main())
