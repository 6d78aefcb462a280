"""``make bench``, the controller step API: ``Controller.step`` per call from Python with t
advancing 1 ms a call (measurements of a model-plant run's records), the allocation-free
path (measurements written into the bound arrays, ``Controller.evaluate``), the compiled
step inside C, and the ratio of a step to one call of a robot kernel (``rob.Y``) from
Python, timed in turn with it. Median and min of repeats; nothing is asserted.
"""
from __future__ import annotations

import time

import numpy as np

from c_timing import time_in_c
from coopctl.symbolic.compiled import compile_functions
from coopctl.control.controller import Controller, controller_step_functions
from coopctl.model.robot import load_robot
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate

TARGET_RATIO = 4.0
"""A step may cost at most this many calls of one compiled robot kernel from Python."""


def per_call(calls_of: dict, calls: int = 2000, repeats: int = 7) -> dict:
    """Seconds per ``call(k)``, k = 0 … calls − 1, of each named call: the calls timed in
    turn within each repeat (so that a load on the machine hits them alike), median and min
    over the repeats, and each call's median ratio to the first's."""
    times = {name: [] for name in calls_of}
    for _ in range(repeats):
        for name, call in calls_of.items():
            start = time.perf_counter()
            for k in range(calls):
                call(k)
            times[name].append((time.perf_counter() - start) / calls)
    first = np.array(next(iter(times.values())))
    return {name: {"median_us": float(np.median(t)) * 1e6, "min_us": float(min(t)) * 1e6,
                   "ratio": float(np.median(np.array(t) / first))} for name, t in times.items()}


def _recorded(name: str, records: int) -> tuple:
    """A set-up of scenario ``name`` and the measurements of its first records (with ζ̇)."""
    prepared = setup(load_scenario(name, {"duration": 1.0, "metrics": {"window": [0.5, 1.0]}}))
    run = simulate(prepared)
    s = run.states
    measured = [(s["x_o"][k], s["xdot_o"][k], np.ascontiguousarray(s["q"][k]), s["theta_hat"][k],
                 run.outputs["lambda_I"][k], np.ascontiguousarray(run.outputs["zeta_dot"][k]))
                for k in range(records)]
    return prepared, measured


def bench_controller(dt: float = 1e-3, records: int = 100) -> dict:
    prepared, measured = _recorded("paper", records)
    scenario = prepared.scenario
    controller = Controller(prepared.scenario)
    rob = load_robot("paper")
    q, zeta = measured[0][2][0], np.array([0.3, -0.2, 0.1, 0.4])
    clock = iter(range(1, 1 << 40))

    def step(k: int) -> None:
        controller.step(next(clock) * dt, *measured[k % records][:5])

    inputs = controller.input

    def evaluate(k: int) -> None:
        inputs.x_o[:], inputs.xdot_o[:], inputs.q[:], inputs.theta_hat[:], inputs.lambda_I[:] = \
            measured[k % records][:5]
        controller.evaluate(next(clock) * dt)

    laws = {}
    for label, overrides in (("integral", {"force_estimator": False}), ("integral_estimator", {})):
        laws_setup = setup(load_scenario("paper_measured_forces", {
            "duration": 1.0, "metrics": {"window": [0.5, 1.0]}, "controller": overrides}))
        integral = Controller(laws_setup.scenario)
        given = integral.input

        def law_step(k: int, integral=integral, given=given) -> None:
            x_o, xdot_o, q_k, theta_hat, lambda_I, zeta_dot = measured[k % records]
            given.x_o[:], given.xdot_o[:], given.q[:], given.theta_hat[:], given.lambda_I[:] = \
                x_o, xdot_o, q_k, theta_hat, lambda_I
            if given.zeta_dot is not None:
                given.zeta_dot[:] = zeta_dot
            integral.evaluate(next(clock) * dt)
        laws[f"evaluate_{label}"] = law_step

    timed = per_call({"rob_Y": lambda k: rob.Y(q, zeta, zeta, zeta), "step": step, "evaluate": evaluate, **laws})

    functions = controller_step_functions(controller.structure)
    library = compile_functions(controller.structure.stem("controller"), functions).library
    state = controller.state_layout.pack({"t": 0.5, "x_od": scenario.controller.desired.x0})
    in_c = time_in_c(library, "controller_step", [state, np.array([0.501]), *measured[0][:2],
                                                  measured[0][2].ravel(), *measured[0][3:5],
                                                  controller.parameters])
    return {**timed, "ratio": timed["step"]["ratio"], "compiled_step_c_ns": in_c["median_ns"],
            "n_instructions": functions[0].n_instructions(),
            "n_instructions_integral_estimator": controller_step_functions(
                integral.structure)[0].n_instructions()}


def print_controller(c: dict) -> None:
    ok = c["ratio"] <= TARGET_RATIO
    print("\n== 8. controller step API (median / min of 7 × 2000 calls, t advancing 1 ms a call) ==")
    print(f"  Controller.step     {c['step']['median_us']:6.2f} / {c['step']['min_us']:6.2f} µs = "
          f"{c['ratio']:.2f} × one rob.Y call from Python ({c['rob_Y']['median_us']:.2f} / "
          f"{c['rob_Y']['min_us']:.2f} µs)   "
          f"[{'ok ' if ok else 'MISS'}] target ≤ {TARGET_RATIO:g}×")
    print(f"  Controller.evaluate {c['evaluate']['median_us']:6.2f} / {c['evaluate']['min_us']:6.2f} µs = "
          f"{c['evaluate']['ratio']:.2f} × rob.Y (measurements written into the bound arrays)")
    print(f"  compiled step in C  {c['compiled_step_c_ns'] / 1e3:6.2f} µs ({c['n_instructions']} instructions: "
          f"desired motion and law)")
    for label, what in (("integral", "nominal robots"), ("integral_estimator", "estimated robots")):
        e = c[f"evaluate_{label}"]
        print(f"  Controller.evaluate, integral force law with the {what}: {e['median_us']:6.2f} / "
              f"{e['min_us']:6.2f} µs = {e['ratio']:.2f} × rob.Y")
    print(f"  (the step with the estimator: {c['n_instructions_integral_estimator']} instructions)")
