"""``make bench``: the performance figures, each the median (and min) of repeated runs.

1. generation of the paper model, cold (fresh output folder, no library) and warm, by stage;
2. every robot kernel and the closed-loop right-hand sides: per call from Python (the way
   the runtime calls them) and inside C, n_instructions, ns per instruction;
3. the paper scenario (10 s, dt = 1 ms, RK4), adaptive and non-adaptive: rollout wall time;
4. the reference path (sympy.lambdify + numpy, Python RK4) against the compiled rollout;
5. a batch of 256 perturbed plants (±30 %) on 1 and 2 threads;
6. the MuJoCo plant's closed loop against the bare ``mj_step`` loop (tests/bench_mujoco.py);
7. teams of 2, 4, 8, 16 robots: cost per robot-step, set-up and the first command
   (:mod:`bench_scaling`, which also writes results/bench_scaling.json and .png);
8. the controller's step API.
9. the same sweep on a local Dask cluster of 1 and 2 worker processes (tests/bench_dask.py);
10. URDF robots: cold generation, kernels against Pinocchio, growth with the joints
    (tests/bench_urdf.py);
11. the controller exported as C: ns and instructions per step (tests/bench_deploy.py);
12. teams of real robots: tiago_pair's rollout, its controller step, the first command with an
    empty cache, rings of 2, 4, 8 TIAGos (tests/bench_teams.py);
13. identification from 60 s of 1 kHz TIAGo logs, least squares and the LMI (tests/bench_identify.py).

Prints a table with each target and writes results/bench.json. Not a test: nothing here
asserts; the test suite checks correctness, this measures speed.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
sys.path.insert(0, str(HERE))

from bench_controller import bench_controller, print_controller  # noqa: E402
from bench_deploy import bench_deploy, print_deploy  # noqa: E402
from bench_scaling import bench_and_report  # noqa: E402
from bench_dask import bench_dask, print_dask  # noqa: E402
from c_timing import time_in_c  # noqa: E402
from reference_loop import time_reference  # noqa: E402

from coopctl.model_format.build import compiler_version  # noqa: E402
from coopctl.model.robot import ROBOT_KERNELS, load_robot  # noqa: E402
from coopctl.symbolic.kernel import Kernel
from coopctl.scenario.scenario_file import load_scenario  # noqa: E402
from coopctl.sim.setup import setup  # noqa: E402
from coopctl.sim.simulate import simulate  # noqa: E402
from coopctl.studies.sweep import perturbed_scenarios, run_batch  # noqa: E402

ROBOT_FILE = PROJECT / "modelgen" / "robots" / "paper.toml"
REPEATS = 7


def stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {"median": float(np.median(values)), "min": float(values.min()), "n": int(values.size)}


def python_call_time(call, calls: int = 2000, repeats: int = REPEATS) -> dict:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        times.append((time.perf_counter() - start) / calls)
    return stats(times)


def bench_generation(repeats: int = 5) -> dict:
    def run(out: Path) -> tuple[float, dict[str, float]]:
        start = time.perf_counter()
        result = subprocess.run([sys.executable, "-m", "modelgen", "generate", str(ROBOT_FILE),
                                 "--out", str(out)], capture_output=True, text=True, cwd=PROJECT, check=True)
        wall = time.perf_counter() - start
        stages = {}
        match = re.search(r"stages: (.*)", result.stdout)
        if match:
            for part in match.group(1).split(", "):
                name, seconds, _ = part.rsplit(" ", 2)
                stages[name] = float(seconds)
        return wall, stages

    cold, warm, stage_runs = [], [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            wall, stages = run(Path(tmp) / "paper")
            cold.append(wall)
            stage_runs.append(stages)
            warm.append(run(Path(tmp) / "paper")[0])
    return {"cold_s": stats(cold), "warm_s": stats(warm),
            "stages_s": {k: stats([s[k] for s in stage_runs]) for k in stage_runs[0]}}


def robot_inputs(rob, rng) -> dict[str, np.ndarray]:
    q = np.array([-1.1, -0.3, np.pi / 2, -np.pi / 2, 1.5 * np.pi]) + rng.normal(scale=0.1, size=5)
    return {"q": q, "p": rob.standard_defaults(), "qdot": rng.normal(size=5),
            **{name: rng.normal(size=4) for name in ("zeta_dot", "zeta_dot_r", "zeta_ddot_r")}}


def bench_kernels() -> dict:
    rob = load_robot("paper")
    rng = np.random.default_rng(0)
    values = robot_inputs(rob, rng)
    out = {}
    for name in ROBOT_KERNELS:
        if name == "fk_jacobian" or name not in rob.functions:   # built at run time; URDF robots'
            continue
        full = f"{rob.name}_{name}"
        f = rob.functions[name]
        args = [values[n] for n in f.name_in()]
        kernel = getattr(rob, name)
        py = python_call_time(lambda: kernel(*args))
        c = time_in_c(rob.library, full, args)
        n = rob.manifest["functions"][full]["n_instructions"]
        out[name] = {"python_us": py["median"] * 1e6, "python_us_min": py["min"] * 1e6,
                     "c_ns": c["median_ns"], "c_ns_min": c["min_ns"], "n_instructions": n,
                     "ns_per_instruction": c["median_ns"] / n}
    return out


def bench_closed_loop(scenario) -> dict:
    prepared = setup(scenario)
    structure = prepared.structure
    compiled = structure.compiled
    run = simulate(setup(scenario.with_changes(duration=5.0)))
    s = np.concatenate([run.states[b][-1].ravel(order="F") for b in structure.state_layout.blocks])
    t, u, P = 5.0, scenario.plant.object_true.at(np.array([5.0]))[0], prepared.parameters
    args = {"rhs_state": [np.array([t]), s, u, P], "outputs": [np.array([t]), s, u, P],
            "rk4_step": [s, np.array([t]), u, P]}
    counts = {"rhs_state": structure.rhs_state.n_instructions(),
              "outputs": structure.outputs_function.n_instructions()}
    counts["rk4_step"] = 4 * counts["rhs_state"]
    out = {"n_instructions_state_derivative": counts["rhs_state"],
           "n_instructions_recorded_outputs": counts["outputs"]}
    for name, a in args.items():
        kernel = Kernel(compiled[name])
        py = python_call_time(lambda: kernel(*a), calls=500)
        c = time_in_c(compiled.library, name, a)
        budget = counts[name] * 0.35
        out[name] = {"python_us": py["median"] * 1e6, "c_ns": c["median_ns"], "c_ns_min": c["min_ns"],
                     "n_instructions": counts[name], "ns_per_instruction": c["median_ns"] / counts[name],
                     "target_ns": 1.5 * budget, "within_target": c["median_ns"] <= 1.5 * budget}
    return out


def bench_scenario(scenario, repeats: int = REPEATS) -> dict:
    out = {}
    for label, sc in (("adaptive", scenario), ("non_adaptive", scenario.with_changes(controller=scenario.controller.with_changes(adaptive=False)))):
        prepared = setup(sc)                            # compile and warm up
        simulate(prepared)
        walls = [simulate(prepared).wall_time_s for _ in range(repeats)]
        out[label] = {"wall_s": stats(walls), "sim_seconds_per_wall_second": sc.duration / np.median(walls)}
    return out


def bench_reference(scenario, compiled_wall_s: float, steps: int = 200) -> dict:
    per_step = time_reference(scenario, steps)
    compiled_per_step = compiled_wall_s / scenario.steps
    return {"reference_s_per_step": per_step, "compiled_s_per_step": compiled_per_step,
            "reference_10s_run_s": per_step * scenario.steps,
            "speedup": per_step / compiled_per_step}


def bench_batch(scenario, n: int = 256, repeats: int = 3) -> dict:
    prepared = setup(scenario)
    plants = perturbed_scenarios(prepared, n, 0.3, seed=1)
    out = {}
    for threads in (1, 2):
        run_batch(prepared, plants[:4], threads)        # build and warm up the map
        rates = [run_batch(prepared, plants, threads).ran.runs_per_second for _ in range(repeats)]
        out[f"threads_{threads}"] = {"runs_per_second": stats(rates)}
    out["speedup_2_vs_1"] = out["threads_2"]["runs_per_second"]["median"] / out["threads_1"]["runs_per_second"]["median"]
    return out


def main() -> int:
    started = time.perf_counter()
    scenario = load_scenario("paper")
    report = {"machine": {"compiler": compiler_version(), "python": sys.version.split()[0]}}
    sections = (("generation", "generation", bench_generation), ("kernels", "kernels", bench_kernels),
                ("closed_loop", "closed loop", lambda: bench_closed_loop(scenario)),
                ("paper_scenario", "paper scenario", lambda: bench_scenario(scenario)),
                ("reference", "reference path", lambda: bench_reference(
                    scenario, report["paper_scenario"]["adaptive"]["wall_s"]["median"])),
                ("batch", "batch", lambda: bench_batch(scenario)),
                ("controller", "controller step", bench_controller),
                ("deploy", "controller as C", bench_deploy), ("dask", "dask", lambda: bench_dask(scenario)))
    for key, title, bench in sections:
        print(f"{title} ...", flush=True)
        report[key] = bench()
    report["bench_time_s"] = time.perf_counter() - started
    print_report(report)
    from bench_mujoco import bench_mujoco, print_mujoco  # the MuJoCo plant (the mujoco extra)
    report["mujoco"] = bench_mujoco()
    print_mujoco(report["mujoco"])
    print("\nURDF robots ...", flush=True)
    from bench_urdf import bench_urdf, print_urdf  # it times with python_call_time, from here
    report["urdf"] = bench_urdf()
    print_urdf(report["urdf"])
    print("\nteams of real robots ...", flush=True)
    from bench_teams import bench_teams, print_teams
    report["real_teams"] = bench_teams()
    print_teams(report["real_teams"])
    print("\nidentification ...", flush=True)
    from bench_identify import bench_identify, print_identify  # TIAGo's logs, LS and the LMI
    report["identify"] = bench_identify()
    print_identify(report["identify"])
    out = PROJECT / "results" / "bench.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"\nwritten {out}")
    print("\nteams ...", flush=True)
    bench_and_report()
    return 0


def print_report(r: dict) -> None:
    def mark(ok: bool) -> str:
        return "ok " if ok else "MISS"

    g = r["generation"]
    print("\n== 1. generation of the paper model (median / min of %d) ==" % g["cold_s"]["n"])
    print(f"  cold {g['cold_s']['median']:.2f} / {g['cold_s']['min']:.2f} s   "
          f"[{mark(g['cold_s']['median'] <= 5.0)}] target ≤ 5 s")
    print(f"  warm {g['warm_s']['median']:.2f} / {g['warm_s']['min']:.2f} s   "
          f"[{mark(g['warm_s']['median'] <= 0.5)}] target ≤ 0.5 s")
    for stage, s in g["stages_s"].items():
        note = f"   [{mark(s['median'] <= 2.0)}] target gcc ≤ 2 s" if stage == "compilation" else ""
        print(f"    {stage:<24} {s['median']:.3f} / {s['min']:.3f} s{note}")

    print("\n== 2. kernels: per call from Python and inside C ==")
    print(f"  {'kernel':<18} {'Python µs':>10} {'C ns':>9} {'instr':>7} {'ns/instr':>9}")
    for name, k in r["kernels"].items():
        print(f"  {name:<18} {k['python_us']:10.2f} {k['c_ns']:9.1f} {k['n_instructions']:7d} "
              f"{k['ns_per_instruction']:9.3f}")
    c = r["closed_loop"]
    print(f"  closed loop: state derivative {c['n_instructions_state_derivative']} instructions "
          f"(× 4 per RK4 step), recorded outputs {c['n_instructions_recorded_outputs']} (× 1 per step)")
    for name in ("rhs_state", "outputs", "rk4_step"):
        k = c[name]
        print(f"  {name:<18} {k['python_us']:10.2f} {k['c_ns']:9.1f} {k['n_instructions']:7d} "
              f"{k['ns_per_instruction']:9.3f}   [{mark(k['within_target'])}] ≤ 1.5 × 0.35 ns × n = "
              f"{k['target_ns']:.0f} ns")

    p = r["paper_scenario"]
    print("\n== 3. paper scenario, 10 s at 1 ms, compiled rollout (median / min of %d) ==" %
          p["adaptive"]["wall_s"]["n"])
    for label, target in (("adaptive", 0.08), ("non_adaptive", None)):
        w = p[label]["wall_s"]
        note = f"   [{mark(w['median'] <= target)}] target ≤ {target} s" if target else ""
        print(f"  {label:<13} {w['median'] * 1e3:6.1f} / {w['min'] * 1e3:6.1f} ms, "
              f"{p[label]['sim_seconds_per_wall_second']:6.0f}× real time{note}")

    ref = r["reference"]
    print("\n== 4. reference path (sympy.lambdify + numpy, Python RK4) ==")
    print(f"  reference {ref['reference_s_per_step'] * 1e3:.2f} ms/step (a 10 s run ≈ "
          f"{ref['reference_10s_run_s']:.0f} s), compiled {ref['compiled_s_per_step'] * 1e6:.2f} µs/step: "
          f"compiled is {ref['speedup']:.0f}× faster   [{mark(ref['speedup'] >= 300)}] target ≥ 300×")

    b = r["batch"]
    print("\n== 5. batch: 256 runs of the paper scenario, true parameters ±30 % ==")
    for threads in (1, 2):
        s = b[f"threads_{threads}"]["runs_per_second"]
        print(f"  {threads} thread{'s' if threads > 1 else ' '} {s['median']:6.1f} runs/s (min {s['min']:.1f})")
    print(f"  2 threads / 1 thread = {b['speedup_2_vs_1']:.2f}   [{mark(b['speedup_2_vs_1'] >= 1.8)}] target ≥ 1.8")
    print_dask(r["dask"])

    print_controller(r["controller"])
    print_deploy(r["deploy"])


if __name__ == "__main__":
    sys.exit(main())
