"""``make bench``, the MuJoCo plant (called from tests/bench.py; also runs on its own): the
bare ``mj_step`` loop of the exported paper scene along a run's torques, the plant's step
and read-out, the controller's step, and the closed loop through the rollout driver per
control step — with the controller, and around a controller that costs nothing (a run's
torques replayed), for λ_I from the model and measured; then the same ratio for tiago_pair's
scene (two TIAGos at μ = 1). Medians (and minima) of repeats,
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
from coopctl.control.controller import ControlInput, Controller, ControlOutput  # noqa: E402
from coopctl.sim.mujoco.from_scenario import scenario_plant  # noqa: E402
from coopctl.sim.mujoco.simulate import simulate_mujoco  # noqa: E402
from coopctl.scenario.scenario_file import load_scenario  # noqa: E402
from coopctl.sim.setup import setup  # noqa: E402

DURATION = 2.0
REPEATS = 5
TARGET = 3.0
"""The closed loop may cost at most this many times the bare mj_step loop."""


class Replay:
    """A stand-in controller that costs (almost) nothing: a run's torques, step by step,
    through the controller's allocation-free protocol (input, evaluate, output)."""

    def __init__(self, run, theta_hat0: np.ndarray):
        y = run.outputs
        self.theta_hat0 = theta_hat0
        self.taus, self.U_b = y["tau"].copy(), y["U_b"]
        m, n_lambda = self.taus.shape[1], self.U_b.shape[1]
        self.input = ControlInput(x_o=np.zeros(4), xdot_o=np.zeros(4), q=np.zeros((m, 5)),
                                  theta_hat=np.zeros_like(theta_hat0), lambda_I=np.zeros(n_lambda))
        self.output = ControlOutput(tau=np.zeros((m, 4)), theta_hat_dot=np.zeros_like(theta_hat0), U_a=None,
                                    U_b=np.zeros(n_lambda), e_o=None, r=None, kappa=0.0)
        self.state = np.zeros(1)                 # the step's index: the loop saves and restores it

    def evaluate(self, t: float) -> None:
        k = int(self.state[0])
        self.output.tau[:], self.output.U_b[:] = self.taus[k], self.U_b[k]
        self.state[0] = k + 1


def _prepared(name: str, **controller):
    over = {"duration": DURATION, "metrics": {"window": [0.0, DURATION]}}
    if controller:
        over["controller"] = controller
    return setup(load_scenario(name, over))


def _against_bare(prepared, reference, loops: dict) -> tuple[dict, dict, object]:
    """Per control step, medians of interleaved repeats: the bare mj_step loop of the scene
    along ``reference``'s torques, and each closed loop of ``loops``; their ratios to bare."""
    steps = prepared.scenario.steps
    taus = reference.outputs["tau"].reshape(len(reference.t), -1)[:-1].copy()
    plant = scenario_plant(prepared)
    model, data = plant.model, plant.data
    if data.ctrl.size != taus.shape[1]:
        raise RuntimeError(f"{prepared.scenario.name}: {data.ctrl.size} actuators, {taus.shape[1]} torques")

    def bare() -> float:
        plant.reset(np.array(prepared.q0), prepared.scenario.plant.x_o0, prepared.scenario.plant.xdot_o0)
        start = time.perf_counter()
        for tau in taus:
            data.ctrl[:] = tau
            mujoco.mj_step(model, data, plant.substeps)
        return (time.perf_counter() - start) / len(taus)

    times: dict[str, list[float]] = {"bare mj_step": [], **{label: [] for label in loops}}
    for _ in range(REPEATS):
        times["bare mj_step"].append(bare())
        for label, run in loops.items():
            result = run()
            if not result.completed:
                raise RuntimeError(f"{label}: {result.message}")
            times[label].append(result.wall_time_s / steps)
    per_step = {label: stats(values) for label, values in times.items()}
    bare_s = per_step["bare mj_step"]["median"]
    return per_step, {label: s["median"] / bare_s for label, s in per_step.items() if label != "bare mj_step"}, plant


def bench_team_mujoco(name: str = "tiago_pair") -> dict:
    """A team of real robots (torque limits: the held loop's sensors for λ_I from the model)
    on MuJoCo at the scenario's wheel friction, against its bare mj_step loop."""
    team = _prepared(name)
    reference = simulate_mujoco(team, force="measured")
    per_step, ratios, plant = _against_bare(team, reference, {
        "force model": lambda: simulate_mujoco(team, force="model"),
        "measured, integral law": lambda: simulate_mujoco(team, force="measured")})
    return {"scenario": name, "wheel_friction": team.scenario.plant.wheel_friction,
            "timestep_s": float(plant.model.opt.timestep), "substeps_per_control_step": plant.substeps,
            "steps": team.scenario.steps, "per_control_step_s": per_step, "ratio_to_bare": ratios}


def bench_mujoco() -> dict:
    paper = _prepared("paper")
    measured = _prepared("paper_measured_forces")
    nominal = _prepared("paper_measured_forces", force_estimator=False)
    reference = simulate_mujoco(paper, force="model")
    per_step, ratios, plant = _against_bare(paper, reference, {
        "force model": lambda: simulate_mujoco(paper, force="model"),
        "measured, integral law, estimated robots": lambda: simulate_mujoco(measured, force="measured"),
        "measured, integral law, nominal robots": lambda: simulate_mujoco(nominal, force="measured"),
        "force model, replayed controller": lambda: simulate_mujoco(
            paper, force="model", controller=Replay(reference, paper.theta_hat0)),
        "measured, replayed controller": lambda: simulate_mujoco(
            paper, force="measured", controller=Replay(reference, paper.theta_hat0)),
    })
    model = plant.model
    steps = paper.scenario.steps
    taus = reference.outputs["tau"].reshape(len(reference.t), -1)[:-1].copy()

    plant.reset(np.array(reference.states["q"][-1]), reference.states["x_o"][-1],
                reference.states["xdot_o"][-1], reference.outputs["zeta_dot"][-1])
    controller = Controller(paper.scenario)
    meas = plant.read()
    lam = paper.scenario.controller.gains.lambda_Id
    clock = iter(np.arange(10 ** 7) * paper.scenario.dt)
    given = controller.input
    given.x_o[:], given.xdot_o[:], given.q[:] = meas.x_o, meas.xdot_o, meas.q
    given.theta_hat[:], given.lambda_I[:] = controller.theta_hat0, lam
    parts = {"plant.step (torques, disturbances, substeps)": python_call_time(lambda: plant.step(taus[-1]), 300),
             "plant.read (every sensor, λ_I)": python_call_time(plant.read, 5000),
             "Controller.step": python_call_time(lambda: controller.step(next(clock), meas.x_o, meas.xdot_o,
                                                                         meas.q, controller.theta_hat0, lam), 2000),
             "Controller.evaluate (the loop's path)": python_call_time(lambda: controller.evaluate(next(clock)), 2000)}
    return {"mujoco_version": mujoco.__version__, "timestep_s": float(model.opt.timestep),
            "substeps_per_control_step": plant.substeps, "control_period_s": paper.scenario.dt,
            "steps": steps, "per_control_step_s": per_step, "parts_s": parts, "ratio_to_bare": ratios,
            "team": bench_team_mujoco()}


def _print_ratios(r: dict) -> None:
    us = 1e6
    bare = r["per_control_step_s"]["bare mj_step"]
    print(f"  {'bare mj_step loop along the run’s torques':<53} {bare['median'] * us:7.1f} / "
          f"{bare['min'] * us:6.1f} µs per step")
    for label, ratio in r["ratio_to_bare"].items():
        s = r["per_control_step_s"][label]
        target = "" if "replayed" in label else f"   [{'ok ' if ratio <= TARGET else 'MISS'}] target ≤ {TARGET:g}×"
        print(f"  closed loop, {label:<40} {s['median'] * us:7.1f} / {s['min'] * us:6.1f} µs per step "
              f"= {ratio:.2f}× bare{target}")


def print_mujoco(r: dict) -> None:
    us = 1e6
    print(f"\n== 6. MuJoCo plant ({r['mujoco_version']}, {r['substeps_per_control_step']} substeps of "
          f"{r['timestep_s'] * 1e3:g} ms per {r['control_period_s'] * 1e3:g} ms control step; "
          f"{r['steps']} steps; median / min) ==")
    _print_ratios(r)
    for label, s in r["parts_s"].items():
        print(f"  {label:<53} {s['median'] * us:7.1f} / {s['min'] * us:6.1f} µs per call")
    team = r["team"]
    print(f"  -- {team['scenario']} (μ = {team['wheel_friction']:g}, {team['substeps_per_control_step']} substeps "
          f"of {team['timestep_s'] * 1e3:g} ms, {team['steps']} steps) --")
    _print_ratios(team)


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
