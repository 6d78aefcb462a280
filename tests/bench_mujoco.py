"""``make bench``, the MuJoCo plant (called from tests/bench.py; also runs on its own): the
bare ``mj_step`` loop of the exported paper scene along a run's torques, the plant's step
and read-out, the controller's step, and the closed loop through the rollout driver per
control step — with the controller, and around a controller that costs nothing (a run's
outputs replayed), for λ_I from the model and measured. Medians (and minima) of repeats,
interleaved so that a loaded machine slows every figure alike. Nothing here asserts."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench import python_call_time, stats  # noqa: E402
from coopctl.controller import Controller, ControlOutput  # noqa: E402
from coopctl.mujoco.from_scenario import scenario_plant  # noqa: E402
from coopctl.mujoco.simulate import simulate_mujoco  # noqa: E402
from coopctl.scenario import load_scenario  # noqa: E402
from coopctl.setup import setup  # noqa: E402

DURATION = 2.0
REPEATS = 5
TARGET = 3.0
"""The closed loop may cost at most this many times the bare mj_step loop."""
STEP_API_TARGET_S = 15e-6
"""Controller.step's cost once the step API's desired motion is compiled (being done)."""


class Replay:
    """A stand-in controller that costs (almost) nothing: a run's outputs, step by step."""

    def __init__(self, run, theta_hat0: np.ndarray):
        self.theta_hat0 = theta_hat0
        y = run.outputs
        rate = np.zeros_like(theta_hat0)
        self.outputs = [ControlOutput(tau=y["tau"][k].T.copy(), theta_hat_dot=rate, U_a=None,
                                      U_b=y["U_b"][k], e_o=None, r=None, kappa=0.0)
                        for k in range(len(run.t))]
        self.k = 0

    def step(self, t, x_o, xdot_o, q, theta_hat, lambda_I) -> ControlOutput:
        self.k += 1
        return self.outputs[self.k - 1]


def _prepared(name: str, **controller):
    over = {"duration": DURATION, "metrics": {"window": [0.0, DURATION]}}
    if controller:
        over["controller"] = controller
    return setup(load_scenario(name, over))


def bench_mujoco() -> dict:
    paper = _prepared("paper")
    measured = _prepared("paper_measured_forces")
    nominal = _prepared("paper_measured_forces", force_estimator=False)
    reference = simulate_mujoco(paper, force="model")
    steps = paper.scenario.steps
    taus = reference.outputs["tau"].transpose(0, 2, 1).reshape(len(reference.t), -1)[:-1].copy()
    plant = scenario_plant(paper)
    model, data = plant.model, plant.data

    def bare() -> float:
        plant.reset(np.array(paper.q0), paper.scenario.x_o0, paper.scenario.xdot_o0)
        start = time.perf_counter()
        for tau in taus:
            data.ctrl[:] = tau
            mujoco.mj_step(model, data, plant.substeps)
        return (time.perf_counter() - start) / len(taus)

    loops = {
        "force model": lambda: simulate_mujoco(paper, force="model"),
        "measured, integral law, estimated robots": lambda: simulate_mujoco(measured, force="measured"),
        "measured, integral law, nominal robots": lambda: simulate_mujoco(nominal, force="measured"),
        "force model, replayed controller": lambda: simulate_mujoco(
            paper, force="model", controller=Replay(reference, paper.theta_hat0)),
        "measured, replayed controller": lambda: simulate_mujoco(
            paper, force="measured", controller=Replay(reference, paper.theta_hat0)),
    }
    times: dict[str, list[float]] = {"bare mj_step": [], **{label: [] for label in loops}}
    for _ in range(REPEATS):
        times["bare mj_step"].append(bare())
        for label, run in loops.items():
            result = run()
            if not result.completed:
                raise RuntimeError(f"{label}: {result.message}")
            times[label].append(result.wall_time_s / steps)
    per_step = {label: stats(values) for label, values in times.items()}

    plant.reset(np.array(reference.states["q"][-1].T), reference.states["x_o"][-1],
                reference.states["xdot_o"][-1], reference.outputs["zeta_dot"][-1].T)
    controller = Controller(paper)
    meas = plant.read()
    lam = paper.scenario.gains.lambda_Id
    clock = iter(np.arange(10 ** 6) * paper.scenario.dt)
    parts = {"plant.step (torques, disturbances, substeps)": python_call_time(lambda: plant.step(taus[-1]), 300),
             "plant.read (every sensor, λ_I)": python_call_time(plant.read, 5000),
             "Controller.step": python_call_time(lambda: controller.step(next(clock), meas.x_o, meas.xdot_o,
                                                                         meas.q, controller.theta_hat0, lam), 300)}
    bare_s = per_step["bare mj_step"]["median"]
    ratios = {label: s["median"] / bare_s for label, s in per_step.items() if label != "bare mj_step"}
    step_api = parts["Controller.step"]["median"]
    projected = {label: (per_step[label]["median"] + STEP_API_TARGET_S) / bare_s
                 for label in ("force model, replayed controller", "measured, replayed controller")}
    return {"mujoco_version": mujoco.__version__, "timestep_s": float(model.opt.timestep),
            "substeps_per_control_step": plant.substeps, "control_period_s": paper.scenario.dt,
            "steps": steps, "per_control_step_s": per_step, "parts_s": parts,
            "ratio_to_bare": ratios, "ratio_with_a_15us_controller": projected,
            "controller_step_s": step_api}


def print_mujoco(r: dict) -> None:
    us = 1e6
    print(f"\n== 6. MuJoCo plant ({r['mujoco_version']}, {r['substeps_per_control_step']} substeps of "
          f"{r['timestep_s'] * 1e3:g} ms per {r['control_period_s'] * 1e3:g} ms control step; "
          f"{r['steps']} steps; median / min) ==")
    for label, s in r["per_control_step_s"].items():
        ratio = r["ratio_to_bare"].get(label)
        note = "" if ratio is None else f" = {ratio:.2f}× bare"
        print(f"  {label:<42} {s['median'] * us:8.1f} / {s['min'] * us:7.1f} µs per step{note}")
    for label, s in r["parts_s"].items():
        print(f"  {label:<42} {s['median'] * us:8.1f} / {s['min'] * us:7.1f} µs per call")
    for label, ratio in r["ratio_with_a_15us_controller"].items():
        mark = "ok " if ratio <= TARGET else "MISS"
        print(f"  {label} + a {STEP_API_TARGET_S * us:.0f} µs Controller.step: {ratio:.2f}× bare   "
              f"[{mark}] target ≤ {TARGET:g}×")
    worst = max(r["ratio_to_bare"][k] for k in ("force model", "measured, integral law, estimated robots"))
    print(f"  with today's Controller.step ({r['controller_step_s'] * us:.0f} µs): up to {worst:.1f}× bare   "
          f"[{'ok ' if worst <= TARGET else 'MISS'}] target ≤ {TARGET:g}×")


def main() -> int:
    report = bench_mujoco()
    out = HERE.parent / "results" / "bench_mujoco.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print_mujoco(report)
    print(f"\nwritten {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
