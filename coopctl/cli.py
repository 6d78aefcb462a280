"""``coopctl``: run, compare and plot scenarios, describe models (see the README)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from coopctl.errors import CoopctlError
from coopctl.manifest import PROJECT_DIR

RESULTS_DIR = PROJECT_DIR / "results"
EXIT_INPUT, EXIT_STOPPED = 2, 3


class ProgressBar:
    """A bar on stderr for runs that take longer than a second (shown from the first
    chunk whose projected total exceeds one second)."""

    def __init__(self, label: str, width: int = 30):
        self.label, self.width = label, width
        self.start = time.perf_counter()
        self.shown = False

    def __call__(self, done: float, total: float) -> None:
        if done == 0:                       # the rollout starts: time it alone
            self.start = time.perf_counter()
            return
        elapsed = time.perf_counter() - self.start
        if not self.shown and (done <= 0 or elapsed / done * total < 1.0):
            return
        self.shown = True
        fraction = min(1.0, done / total)
        bar = "#" * int(round(fraction * self.width))
        sys.stderr.write(f"\r{self.label} [{bar:<{self.width}}] {done:6.2f}/{total:g} s sim, "
                         f"{elapsed:5.1f} s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


def _overrides(args: argparse.Namespace, adaptive: bool | None = None) -> dict:
    out: dict = {}
    if getattr(args, "duration", None) is not None:
        out["duration"] = args.duration
    if getattr(args, "dt", None) is not None:
        out["dt"] = args.dt
    controller: dict = {}
    if adaptive is not None:
        controller["adaptive"] = adaptive
    elif getattr(args, "no_adapt", False):
        controller["adaptive"] = False
    if getattr(args, "gamma", None) is not None:
        controller["Gamma"] = args.gamma
    if getattr(args, "kappa", None) is not None:
        controller["kappa"] = args.kappa
    if controller:
        out["controller"] = controller
    return out


def _default_out(scenario, suffix: str = "") -> Path:
    return RESULTS_DIR / f"{scenario.name}{suffix}"


def _run_one(scenario, out: Path, started: float) -> tuple[dict, object]:
    from coopctl.plots import run_figures
    from coopctl.results import write_results
    from coopctl.simulate import simulate

    bar = ProgressBar(f"{scenario.name}{'' if scenario.adaptive else ' (non-adaptive)'}")
    result = simulate(scenario, progress=bar)
    bar.close()
    return write_results(result, out, started, figures=run_figures), result


def _print_summary(data: dict, out: Path) -> None:
    def fmt(v):
        return "—" if v is None else f"{v:.4g}"
    print(f"{data['scenario']} ({'adaptive, Γ = ' + str(data['Gamma']) if data['adaptive'] else 'non-adaptive'}"
          f", κ {data['kappa']}): {data['message']}")
    w0, w1 = data["window_s"]
    rows = [("max ‖e_o‖, last half", data["max_e_o_last_half"]),
            ("RMS ‖e_o‖, last half", data["rms_e_o_last_half"]),
            (f"max ‖e_o‖ over [{w0:g}, {w1:g}] s", data["max_e_o_window"]),
            (f"RMS ‖e_o‖ over [{w0:g}, {w1:g}] s", data["rms_e_o_window"]),
            ("max ‖e_I‖ after 1 s [N]", data["max_e_I_after_1s"]),
            ("max closure residual", data["max_closure_residual"]),
            ("max cond(J_e)", data["max_cond_J_e"]),
            ("rollout wall time [s]", data["wall_time_s"]),
            ("simulated s per wall s", data["sim_seconds_per_wall_second"]),
            ("whole command [s]", data["total_time_s"])]
    for label, value in rows:
        print(f"  {label:<34} {fmt(value)}")
    tau = np.array(data["max_abs_tau_after_1s"] or data["max_abs_tau"] or [])
    for i, row in enumerate(tau):
        print(f"  max |τ| robot {i + 1} after 1 s [N m]      " + "  ".join(f"{v:8.3g}" for v in row))
    print(f"  results in {out}")


def _run(args: argparse.Namespace) -> int:
    from coopctl.scenario import load_scenario

    started = time.perf_counter()
    scenario = load_scenario(args.scenario, _overrides(args))
    out = Path(args.out) if args.out else _default_out(scenario, "" if scenario.adaptive else "-noadapt")
    data, _ = _run_one(scenario, out, started)
    _print_summary(data, out)
    if not data["completed"]:
        print(f"error: {data['message']}; partial results in {out}", file=sys.stderr)
        return EXIT_STOPPED
    return 0


def _compare(args: argparse.Namespace) -> int:
    from coopctl.plots import comparison_figures
    from coopctl.results import read_results, write_directory
    from coopctl.scenario import load_scenario

    started = time.perf_counter()
    runs = {}
    for adaptive in (True, False):
        scenario = load_scenario(args.scenario, _overrides(args, adaptive))
        root = Path(args.out) if args.out else RESULTS_DIR
        out = root / f"{scenario.name}{'' if adaptive else '-noadapt'}"
        data, _ = _run_one(scenario, out, started)
        _print_summary(data, out)
        runs[adaptive] = (data, out)
    (a, a_dir), (b, b_dir) = runs[True], runs[False]
    ratio = {key: (a[key] / b[key] if a[key] is not None and b[key] else None)
             for key in ("max_e_o_last_half", "rms_e_o_last_half", "max_e_o_window", "rms_e_o_window",
                         "max_e_I_after_1s")}
    comparison = {"scenario": a["scenario"], "adaptive": str(a_dir), "non_adaptive": str(b_dir),
                  "ratio_adaptive_to_non_adaptive": ratio,
                  "adaptive_summary": a, "non_adaptive_summary": b}
    compare_dir = (Path(args.out) if args.out else RESULTS_DIR) / f"{a['scenario']}-compare"

    def write(folder: Path) -> None:
        (folder / "comparison.json").write_text(json.dumps(comparison, indent=1) + "\n")
        comparison_figures(read_results(a_dir)[0], read_results(b_dir)[0], a["scenario"], folder)

    write_directory(compare_dir, write)
    w0, w1 = a["window_s"]
    print(f"{a['scenario']}: adaptive / non-adaptive over [{w0:g}, {w1:g}] s: "
          f"RMS ‖e_o‖ {a['rms_e_o_window']:.4g} / {b['rms_e_o_window']:.4g} = "
          f"{ratio['rms_e_o_window']:.3f}, max ‖e_o‖ {a['max_e_o_window']:.4g} / "
          f"{b['max_e_o_window']:.4g} = {ratio['max_e_o_window']:.3f}; figures in {compare_dir}")
    stopped = [d for d, _ in runs.values() if not d["completed"]]
    return EXIT_STOPPED if stopped else 0


def _sweep(args: argparse.Namespace) -> int:
    from coopctl.errors import InputError
    from coopctl.plots import sweep_histograms
    from coopctl.results import write_directory
    from coopctl.scenario import load_scenario
    from coopctl.sweep import METRICS, perturbed_scenarios, run_batch, sweep_summary, sweep_table

    if args.n < 1:
        raise InputError(None, "--n", f"needs at least one run, got {args.n}")
    if not 0 <= args.spread < 1:
        raise InputError(None, "--spread", f"expected 0 ≤ spread < 1, got {args.spread}")
    scenario = load_scenario(args.scenario, _overrides(args))
    plants = perturbed_scenarios(scenario, args.n, args.spread, args.seed)
    result = run_batch(plants, args.threads)
    summary = sweep_summary(result, scenario, args.seed, args.spread)
    out = Path(args.out) if args.out else RESULTS_DIR / f"{scenario.name}-sweep"

    def write(folder: Path) -> None:
        (folder / "sweep.csv").write_text(sweep_table(result))
        (folder / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        sweep_histograms(result.metrics, summary, folder)

    write_directory(out, write)
    print(f"{scenario.name}: {summary['completed']}/{summary['runs']} runs completed, true parameters "
          f"±{100 * args.spread:.0f} %, {result.runs_per_second:.1f} runs/s on {args.threads} threads")
    print(f"  {'metric':<24} {'min':>9} {'median':>9} {'p95':>9} {'max':>9}")
    for key in METRICS:
        st = summary["metrics"][key]
        if st:
            print(f"  {key:<24} {st['min']:9.4g} {st['median']:9.4g} {st['p95']:9.4g} {st['max']:9.4g}")
    print(f"  results in {out}")
    return 0 if summary["completed"] == summary["runs"] else EXIT_STOPPED


def _plot(args: argparse.Namespace) -> int:
    from coopctl.errors import InputError
    from coopctl.plots import comparison_figures, run_figures
    from coopctl.results import SUMMARY, TRAJECTORY, read_results

    folder = Path(args.results)
    if (folder / "comparison.json").exists():
        comparison = json.loads((folder / "comparison.json").read_text())
        written = comparison_figures(read_results(Path(comparison["adaptive"]))[0],
                                     read_results(Path(comparison["non_adaptive"]))[0],
                                     comparison["scenario"], folder)
    else:
        for name in (TRAJECTORY, SUMMARY):
            if not (folder / name).exists():
                raise InputError(folder, None, f"not a results directory: no {name}")
        arrays, data = read_results(folder)
        written = run_figures(arrays, data, folder)
    for path in written:
        print(path)
    return 0


def _info(args: argparse.Namespace) -> int:
    from coopctl.kernels import load_robot

    rob = load_robot(args.robot)
    print(f"{rob.name}: {rob.manifest['description']}")
    print(f"  model {rob.directory}, library {rob.library.name}")
    print(f"  quasi-velocities {rob.quasi_velocities}: zeta_dot = "
          f"[{', '.join(rob.manifest['quasi_velocities']['zeta_dot'])}]")
    print("  geometry: " + ", ".join(f"{k} = {v:g}" for k, v in rob.geometry.items()))
    print(f"  {len(rob.physical_names)} standard parameters -> {len(rob.base_names)} base parameters "
          "(value for the robot file's inertials):")
    base = rob.to_base(rob.physical_defaults())
    for (name, definition), value in zip(rob.base_definitions.items(), base):
        print(f"    {name:<20} = {value:10.4g}   {definition}")
    rng = np.random.default_rng(0)
    q, zd, p = rng.normal(size=5), rng.normal(size=4), rob.physical_defaults()
    print("  per-call time from Python (median of 5 x 2000 calls):")
    for name, call in (("M1", lambda: rob.M1(q, p)), ("C1", lambda: rob.C1(q, zd, p)),
                       ("Y", lambda: rob.Y(q, zd, zd, zd)), ("J_e", lambda: rob.J_e(q))):
        times = []
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(2000):
                call()
            times.append((time.perf_counter() - start) / 2000)
        count = rob.manifest["functions"][f"{rob.name}_{name}"]["n_instructions"]
        print(f"    {name:<4} {np.median(times) * 1e6:6.2f} us   ({count} instructions)")
    return 0


def _scenario_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="a name under coopctl/scenarios/ or a path to a TOML file")
    parser.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    parser.add_argument("--dt", type=float, help="RK4 step [s] (default: the scenario's)")
    parser.add_argument("--gamma", type=float, help="adaptation gain Γ (× I on the coupled base set)")
    parser.add_argument("--kappa", choices=("paper", "off", "model"), help="internal-force feed-forward")
    parser.add_argument("--out", help="output directory")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="coopctl", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="simulate a scenario, write results and figures")
    _scenario_options(run)
    run.add_argument("--no-adapt", action="store_true", help="non-adaptive baseline (Γ = 0)")
    run.set_defaults(run=_run)
    compare = commands.add_parser("compare", help="adaptive vs non-adaptive on the same plant")
    _scenario_options(compare)
    compare.set_defaults(run=_compare)
    sweep = commands.add_parser("sweep", help="many runs with randomly perturbed true parameters")
    _scenario_options(sweep)
    sweep.add_argument("--n", type=int, default=256, help="number of runs (default 256)")
    sweep.add_argument("--spread", type=float, default=0.3, help="relative perturbation (default 0.3)")
    sweep.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sweep.add_argument("--threads", type=int, default=2, help="threads (default 2)")
    sweep.add_argument("--no-adapt", action="store_true", help="non-adaptive baseline (Γ = 0)")
    sweep.set_defaults(run=_sweep)
    plot = commands.add_parser("plot", help="redraw the figures of a results directory")
    plot.add_argument("results", help="a results directory (of run or of compare)")
    plot.set_defaults(run=_plot)
    info = commands.add_parser("info", help="describe a generated robot model")
    info.add_argument("robot", nargs="?", default="paper",
                      help="a model name under generated/ or a model directory (default paper)")
    info.set_defaults(run=_info)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except CoopctlError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
