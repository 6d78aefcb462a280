"""``make bench``, scaling section: the cost of a team of m robots, m = 2, 4, 8, 16.

Each team is :mod:`teams`' (m paper robots spread around the paper's object, κ off; m = 2
is the paper scenario with κ off), 10 s at dt = 1 ms. For each m, in a fresh process and
a fresh cache (the robot model's library copied in, so only the team's closed loop is
built):

- set-up (``setup``) by stage: inverse kinematics, coupled base set, building the CasADi
  functions, generating C (its size), gcc; the operations of an RK4 step and its record
  (:func:`coopctl.symbolic.compiled.executed_instructions`: 4 state derivatives + the outputs);
- the rollout (``simulate``, records and metrics included), median of repeats: wall time
  on two threads in ms per simulated second, and CPU time on one thread in µs per
  robot-step (the figure a shared, loaded machine disturbs least); the process's peak memory;
- the whole first command, ``coopctl run`` on a fresh cache in a subprocess (figures
  included): wall and CPU time, peak memory of it and of its gcc.

Each figure is also given as a ratio to m = 2, against the targets: a team of 8 costs at
most 4.5× a team of 2, a team of 16 at most 9.5× (linear would be 4× and 8×). Not a test:
nothing is asserted.
"""
from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
sys.path.insert(0, str(HERE))

from teams import write_team_scenario  # noqa: E402

TEAM_SIZES = (2, 4, 8, 16)
TARGETS = {8: 4.5, 16: 9.5}
ROLLOUT_REPEATS = 5
COMMAND_REPEATS = 3


def _fresh_cache(folder: Path) -> Path:
    """A cache holding only the robot models' libraries (so that the closed loop is built)."""
    from coopctl.model_format.build import cache_dir

    cache = folder / "cache"
    (cache / "kernels").mkdir(parents=True)
    for library in (cache_dir() / "kernels").glob("*"):
        shutil.copy2(library, cache / "kernels" / library.name)
    return cache


def _peak_mb() -> float:
    """This process's peak resident memory (VmHWM: reset by exec, unlike ru_maxrss, which a
    child inherits from the process it was forked from)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


LAUNCHER = """import json, os, sys
pid = os.posix_spawn(sys.executable, [sys.executable, "-m", "coopctl", *sys.argv[1:]], os.environ)
_, status, usage = os.wait4(pid, 0)
print(json.dumps({"status": os.waitstatus_to_exitcode(status), "peak_mb": usage.ru_maxrss / 1024,
                  "cpu_s": usage.ru_utime + usage.ru_stime}))
"""
"""Runs ``coopctl ARGS`` and prints its exit status, CPU time and peak memory: the peak of
the command and the processes it waited for (gcc), measured from a small process so that
the figure does not inherit the benchmark's own size."""


def measure_team(m: int, repeats: int = ROLLOUT_REPEATS) -> dict:
    """The set-up stages, sizes and rollout of team ``m``, in this process (run it in a
    fresh one, with COOPCTL_CACHE set to a fresh cache)."""
    import coopctl.control.structure as structure_module
    import coopctl.symbolic.compiled as compiled
    import coopctl.model_format.build as build
    import coopctl.sim.setup as setup_module
    from coopctl.scenario.scenario_file import load_scenario
    from coopctl.sim.simulate import simulate

    stages = {"inverse_kinematics": 0.0, "coupled_base_set": 0.0, "generate_c": 0.0, "gcc": 0.0}
    sizes: dict[str, int] = {}

    def timed(stage, function):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                stages[stage] += time.perf_counter() - start
        return wrapper

    def generate_c(stem, functions):
        text = timed("generate_c", original_generate_c)(stem, functions)
        sizes["c_bytes"], sizes["c_lines"] = len(text), text.count(b"\n")
        return text

    original_generate_c = compiled.generate_c
    compiled.generate_c = generate_c
    build.compile_library = timed("gcc", build.compile_library)
    structure_module.coupled_base_parameters = timed("coupled_base_set", structure_module.coupled_base_parameters)
    setup_module.grasp_configuration = timed("inverse_kinematics", setup_module.grasp_configuration)

    with tempfile.TemporaryDirectory() as tmp:
        scenario = load_scenario(write_team_scenario(Path(tmp), m))
    start = time.perf_counter()
    prepared = setup_module.setup(scenario)
    stages["setup"] = time.perf_counter() - start
    stages["casadi_functions"] = stages["setup"] - sum(stages[k] for k in
                                                       ("inverse_kinematics", "coupled_base_set", "generate_c", "gcc"))
    structure = prepared.structure
    counts = {"rhs_state": compiled.executed_instructions(structure.rhs_state),
              "outputs": compiled.executed_instructions(structure.outputs_function)}
    simulate(prepared)                         # warm up
    walls = [simulate(prepared).wall_time_s for _ in range(repeats)]
    cpu = []
    for _ in range(repeats):                   # one thread: CPU time, robust to a loaded machine
        start = time.process_time()
        simulate(prepared, threads=1)
        cpu.append(time.process_time() - start)
    wall = float(np.median(walls))
    return {"m": m, "stages_s": stages, **sizes, "n_instructions": counts,
            "rollout_s": {"median": wall, "min": float(np.min(walls)), "n": repeats},
            "rollout_cpu_s": {"median": float(np.median(cpu)), "min": float(np.min(cpu)), "n": repeats},
            "rollout_ms_per_simulated_s": 1e3 * wall / scenario.duration,
            "rollout_us_per_robot_step": 1e6 * wall / (scenario.steps * m),
            "rollout_cpu_us_per_robot_step": 1e6 * float(np.median(cpu)) / (scenario.steps * m),
            "peak_mb": _peak_mb()}


def first_command(m: int) -> dict:
    """``coopctl run`` of team ``m`` on a fresh cache, in a subprocess: wall time (the whole
    command, as a user sees it), its CPU time and peak memory (:data:`LAUNCHER`)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = {**os.environ, "COOPCTL_CACHE": str(_fresh_cache(folder))}
        scenario = write_team_scenario(folder, m)
        start = time.perf_counter()
        result = subprocess.run([sys.executable, "-c", LAUNCHER, "run", str(scenario), "--out", str(folder / "out")],
                                env=env, cwd=folder, capture_output=True, text=True)
        wall = time.perf_counter() - start
        command = json.loads(result.stdout.strip().splitlines()[-1])
        if command["status"] != 0:
            raise RuntimeError(f"coopctl run team_{m} failed:\n{result.stderr[-2000:]}")
        summary = json.loads((folder / "out" / "summary.json").read_text())
        return {"wall_s": wall, "cpu_s": command["cpu_s"], "peak_mb": command["peak_mb"],
                "total_time_s": summary["total_time_s"], "rollout_s": summary["wall_time_s"],
                "completed": summary["completed"]}


def _team_in_subprocess(m: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "COOPCTL_CACHE": str(_fresh_cache(Path(tmp)))}
        result = subprocess.run([sys.executable, str(Path(__file__)), "--team", str(m)], env=env,
                                cwd=PROJECT, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"team {m} failed:\n{result.stderr[-3000:]}")
        return json.loads(result.stdout.strip().splitlines()[-1])


def bench_scaling(sizes=TEAM_SIZES, command_repeats: int = COMMAND_REPEATS) -> dict:
    """Every figure for every team size (see the module docstring)."""
    out = {"load_before": os.getloadavg(), "teams": {}}
    for m in sizes:
        print(f"  team of {m} ...", flush=True)
        team = _team_in_subprocess(m)
        commands = [first_command(m) for _ in range(command_repeats)]
        team["first_command"] = {
            "wall_s": float(np.median([c["wall_s"] for c in commands])),
            "wall_s_all": [c["wall_s"] for c in commands],
            "cpu_s": float(np.median([c["cpu_s"] for c in commands])),
            "peak_mb": float(np.median([c["peak_mb"] for c in commands])),
            "completed": all(c["completed"] for c in commands)}
        out["teams"][m] = team
    out["load_after"] = os.getloadavg()
    return out


COLUMNS = {   # key: (heading, format)
    "rollout_ms_per_s": ("rollout ms/sim s", "{:.1f}"),
    "cpu_us_per_robot_step": ("CPU µs/robot-step", "{:.2f}"),
    "setup_s": ("set-up s", "{:.2f}"),
    "gcc_s": ("gcc s", "{:.2f}"),
    "c_lines": ("C lines", "{:.0f}"),
    "instructions_per_step": ("instr/step", "{:.0f}"),
    "peak_mb": ("rollout peak MB", "{:.0f}"),
    "first_command_s": ("1st command s", "{:.2f}"),
    "first_command_cpu_s": ("1st cmd CPU s", "{:.2f}"),
    "first_command_peak_mb": ("1st cmd peak MB", "{:.0f}"),
}
RATIOS = ("rollout_ms_per_s", "cpu_us_per_robot_step", "setup_s", "first_command_s", "first_command_cpu_s")
"""The figures whose ratio to m = 2 the targets bound (µs per robot-step as the cost of a team
of m, m/2 times the cost per robot-step)."""


def row_figures(team: dict) -> dict[str, float]:
    s, n = team["stages_s"], team["n_instructions"]
    return {"rollout_ms_per_s": team["rollout_ms_per_simulated_s"],
            "cpu_us_per_robot_step": team["rollout_cpu_us_per_robot_step"],
            "setup_s": s["setup"], "gcc_s": s["gcc"], "c_lines": team["c_lines"],
            "instructions_per_step": 4 * n["rhs_state"] + n["outputs"], "peak_mb": team["peak_mb"],
            "first_command_s": team["first_command"]["wall_s"],
            "first_command_cpu_s": team["first_command"]["cpu_s"],
            "first_command_peak_mb": team["first_command"]["peak_mb"]}


def ratio(key: str, m: int, rows: dict[int, dict]) -> float:
    """Cost of team m over cost of team 2 (per robot-step figures times m/2)."""
    scale = m / 2 if key == "cpu_us_per_robot_step" else 1.0
    return scale * rows[m][key] / rows[2][key]


def print_scaling(report: dict) -> None:
    teams = {int(m): t for m, t in report["teams"].items()}
    rows = {m: row_figures(t) for m, t in sorted(teams.items())}
    print("\n== 7. scaling: teams of m robots around the paper object, κ off, 10 s at 1 ms ==")
    print(f"  load average {report['load_before'][0]:.2f} before, {report['load_after'][0]:.2f} after "
          f"(2 CPUs; wall times are medians, CPU times of one thread)")
    print("  " + f"{'m':>3}" + "".join(f"{heading:>19}" for heading, _ in COLUMNS.values()))
    for m, row in rows.items():
        print("  " + f"{m:>3}" + "".join(f"{fmt.format(row[k]):>19}" for k, (_, fmt) in COLUMNS.items()))
    if 2 not in rows:
        return
    print("  cost of a team of m over a team of 2 (targets ≤ 4.5 at m = 8, ≤ 9.5 at m = 16):")
    print("  " + f"{'m':>3}" + "".join(f"{COLUMNS[k][0]:>19}" for k in RATIOS))
    for m in rows:
        marks = ""
        if m in TARGETS:
            marks = "   [" + " ".join("ok" if ratio(k, m, rows) <= TARGETS[m] else "MISS" for k in RATIOS) + "]"
        print("  " + f"{m:>3}" + "".join(f"{ratio(k, m, rows):>19.2f}" for k in RATIOS) + marks)


def plot_scaling(report: dict, path: Path) -> None:
    """Cost per robot-step and set-up / first-command time against m (matplotlib)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    teams = {int(m): t for m, t in report["teams"].items()}
    rows = {m: row_figures(t) for m, t in sorted(teams.items())}
    ms = list(rows)
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.5))
    left.plot(ms, [rows[m]["cpu_us_per_robot_step"] for m in ms], "o-", label="rollout, CPU time, 1 thread")
    left.plot(ms, [rows[m]["rollout_ms_per_s"] / m for m in ms], "s--", label="rollout, wall time, 2 threads")   # 1000 steps/s
    left.set(xlabel="robots m", ylabel="µs per robot-step", xticks=ms, ylim=(0, None))
    left.legend()
    for key, label in (("setup_s", "set-up (compile included)"), ("first_command_s", "first `coopctl run`")):
        right.plot(ms, [rows[m][key] for m in ms], "o-", label=label)
    right.set(xlabel="robots m", ylabel="s", xticks=ms, ylim=(0, None))
    right.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def bench_and_report(sizes=TEAM_SIZES, command_repeats: int = COMMAND_REPEATS) -> dict:
    """``make bench``'s scaling section: measure, print, write results/bench_scaling.json
    (and results/bench_scaling.png when matplotlib is installed)."""
    report = bench_scaling(sizes, command_repeats)
    print_scaling(report)
    out = PROJECT / "results"
    out.mkdir(exist_ok=True)
    (out / "bench_scaling.json").write_text(json.dumps(report, indent=1) + "\n")
    try:
        plot_scaling(report, out / "bench_scaling.png")
    except ModuleNotFoundError:
        pass
    return report


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--team":
        print(json.dumps(measure_team(int(sys.argv[2]))))
    else:
        arguments = sys.argv[1:]
        repeats = COMMAND_REPEATS
        if arguments[:1] == ["--repeats"]:
            repeats, arguments = int(arguments[1]), arguments[2:]
        bench_and_report([int(a) for a in arguments] or TEAM_SIZES, repeats)
