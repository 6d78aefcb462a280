"""Teams of real robots, part of ``make bench`` (or ``python tests/bench_teams.py``):

1. ``tiago_pair`` (10 s at 1 kHz, the held loop): the warm rollout's wall time, target ≤ 1 s,
   beside the paper scenario's in the same run;
2. ``Controller.step`` for ``tiago_pair`` from Python on a run's recorded measurements, target
   ≤ 50 µs, beside the paper's;
3. the first command with an empty cache (``coopctl run tiago_pair --duration 1 --no-figures``,
   the models generated, nothing compiled), target ≤ 60 s;
4. the cost per robot-step as the team grows: rings of m = 2, 4, 8 TIAGos carrying one disc
   (1 s runs, warm).

Median and min of repeats; nothing is asserted.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
sys.path.insert(0, str(HERE))

from bench_controller import per_call  # noqa: E402
from coopctl.control.controller import Controller  # noqa: E402
from coopctl.scenario.scenario_file import load_scenario  # noqa: E402
from coopctl.sim.setup import setup  # noqa: E402
from coopctl.sim.simulate import simulate  # noqa: E402

SHIPPED = PROJECT / "coopctl" / "scenario" / "shipped"
TIAGO = PROJECT / "modelgen" / "robots" / "tiago.toml"
POSTURE = "[0.152, 0.628, 0.633, -0.986, 2.029, 1.108, 1.102, -1.685]"
RING_RADIUS = 0.6


def stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {"median": float(np.median(values)), "min": float(values.min()), "n": int(values.size)}


def ring_text(m: int, duration: float = 1.0) -> str:
    """m TIAGos around a disc, robot k at the rim's angle α_k = π + 2πk/m, heading and gripping
    along the rim (α_k − π/2: tiago_pair's arrangement for m = 2), the paper's path."""
    robots = []
    for k in range(m):
        alpha = float(np.pi + 2 * np.pi * k / m)
        x, y = float(RING_RADIUS * np.cos(alpha)), float(RING_RADIUS * np.sin(alpha))
        robots.append(f"[[robot]]\ngrasp = [{x!r}, {y!r}, 0.0, 0.0, 0.0, {alpha - np.pi / 2!r}]\n"
                      f"heading = {alpha - np.pi / 2!r}\nposture = {POSTURE}\n")
    n_lambda = 6 * (m - 1)
    return f'''name = "tiago_ring_{m}"
robot_file = "{TIAGO}"
duration = {duration!r}
dt = 0.001
[desired]
type = "paper"
x0 = [0.0, 0.0, 0.85, 0.0]
speed = 0.25
heading_amplitude = 0.3
yaw_amplitude = 0.1
frequency = 0.5
[object]
task = "spatial6"
mass = {1.0 * m!r}
inertia = [{0.1 * m!r}, {0.1 * m!r}, {0.2 * m!r}]
nominal_mass = {1.3 * m!r}
nominal_inertia = [{0.13 * m!r}, {0.13 * m!r}, {0.26 * m!r}]
{"".join(robots)}
[controller]
K_p = [120.0, 120.0, 120.0, 5.0, 5.0, 5.0]
K_o = 4.0
K_f = 0.5
lambda_Id = {[0.0] * n_lambda}
force_law = "integral"
K_fi = 40.0
force_estimator = false
kappa = "model"
'''


def rollout_walls(scenario, repeats: int) -> dict:
    prepared = setup(scenario)
    simulate(prepared)                      # warm: compiled, loaded
    return stats([simulate(prepared).wall_time_s for _ in range(repeats)])


def bench_tiago_pair(repeats: int = 5) -> dict:
    return {name: rollout_walls(load_scenario(SHIPPED / f"{name}.toml"), repeats)
            for name in ("tiago_pair", "paper")}


def step_calls(name: str, seconds: float = 1.0):
    """``Controller.step`` on the recorded measurements of a model-plant run of ``name``."""
    scenario = load_scenario(SHIPPED / f"{name}.toml")
    scenario = scenario.with_changes(duration=seconds, window=(seconds / 2, seconds))
    run = simulate(scenario)
    controller = Controller(scenario)
    s, y = run.states, run.outputs
    n = len(run.t)
    q, zeta = np.nan_to_num(s["q"]), np.nan_to_num(y["zeta_dot"])
    needs_rates = controller.input.zeta_dot is not None

    def call(k: int):
        i = k % n
        controller.step(run.t[i], s["x_o"][i], s["xdot_o"][i], q[i], s["theta_hat"][i], y["lambda_I"][i],
                        zeta[i] if needs_rates else None)
    return call


def bench_steps() -> dict:
    return per_call({name: step_calls(name) for name in ("paper", "tiago_pair")}, calls=1000)


def bench_first_command() -> dict:
    """The first command on an empty cache (the models' libraries and the loop compiled)."""
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "coopctl", "run", str(SHIPPED / "tiago_pair.toml"),
                               "--duration", "1", "--no-figures", "--out", str(Path(tmp) / "out")],
                              capture_output=True, text=True, cwd=PROJECT,
                              env={**os.environ, "COOPCTL_CACHE": str(Path(tmp) / "cache")})
        return {"wall_s": time.perf_counter() - start, "returncode": done.returncode}


def bench_ring(sizes=(2, 4, 8), repeats: int = 3) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for m in sizes:
            path = Path(tmp) / f"ring_{m}.toml"
            path.write_text(ring_text(m))
            scenario = load_scenario(path)
            start = time.perf_counter()
            prepared = setup(scenario)
            first = simulate(prepared)
            wall = rollout_walls(scenario, repeats)
            out[m] = {"set_up_and_first_s": time.perf_counter() - start, "completed": first.completed,
                      "message": first.message, "rollout_s": wall,
                      "us_per_robot_step": wall["median"] / (scenario.steps * m) * 1e6}
    return out


def print_teams(r: dict) -> None:
    def mark(ok: bool) -> str:
        return "met" if ok else "NOT met"
    print("\n== 12. teams of real robots: redundant arms, a tilting object, limits ==")
    t = r["rollout"]
    print(f"  tiago_pair 10 s rollout {t['tiago_pair']['median']:.3f} / {t['tiago_pair']['min']:.3f} s "
          f"[{mark(t['tiago_pair']['median'] <= 1.0)}] target ≤ 1 s; paper {t['paper']['median']:.3f} s")
    s = r["step"]
    print(f"  Controller.step tiago_pair {s['tiago_pair']['median_us']:.1f} µs "
          f"[{mark(s['tiago_pair']['median_us'] <= 50)}] target ≤ 50 µs; paper {s['paper']['median_us']:.1f} µs")
    f = r["first_command"]
    print(f"  first command, empty cache {f['wall_s']:.1f} s (exit {f['returncode']}) "
          f"[{mark(f['wall_s'] <= 60 and f['returncode'] == 0)}] target ≤ 60 s")
    for m, ring in r["ring"].items():
        print(f"  {m} TIAGos: {ring['us_per_robot_step']:.1f} µs per robot-step (rollout "
              f"{ring['rollout_s']['median']:.3f} s per simulated s), set-up and first run "
              f"{ring['set_up_and_first_s']:.0f} s, {ring['message']}")


def bench_teams() -> dict:
    return {"first_command": bench_first_command(), "rollout": bench_tiago_pair(), "step": bench_steps(),
            "ring": bench_ring()}


if __name__ == "__main__":
    print_teams(bench_teams())
