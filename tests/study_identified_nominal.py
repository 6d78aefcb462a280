"""The identified model as ``tiago_pair``'s nominal model (issue 20): ``make study-identified``
(or ``python tests/study_identified_nominal.py [--plant mujoco|model] [--duration S] [--out DIR]``).

One truth — TIAGo's URDF, every body's mass, centre of mass and inertia and every joint's
armature and damping scaled by 1 ± U(0, 0.3), seed 1 (``coopctl drive --spread 0.3 --seed 1``)
— is the robot identified and both robots of ``tiago_pair``'s plant:

1. ``coopctl excite`` TIAGo's robot file (``--duration``, default 60 s);
2. ``coopctl drive`` it on ``--plant`` (default MuJoCo) with that truth: the log keeps it
   (``true_parameters``);
3. ``coopctl identify`` from the log (the last quarter held out): ``tiago_identified.toml`` and
   its URDF;
4. ``python -m modelgen generate`` the identified robot file;
5. ``tiago_pair`` (the shipped scenario, its controller's nominal robot inertials removed) run
   three times on the model plant (the held loop), each robot's truth the log's: the
   controller's nominal model the URDF's (its robot file), the identified one
   (``nominal_robot_file``), and — the bound nothing identified can beat — the truth itself.

Steps 1–4 are the commands of docs/identification.md, run as a user runs them; the scenario
files of step 5 are written beside them. Prints, per nominal model, the errors over [5, 10] s
(max and RMS of the object's position and orientation error), max ‖e_I‖ after 1 s and the
largest saturation, and writes ``DIR/identified_nominal.json``. Minutes (the MuJoCo drive, the
identified model's generation, the held loop's first compilation). Not a test: nothing here
asserts (tests/test_identified_nominal.py checks a short run).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
sys.path.insert(0, str(PROJECT))

from coopctl.scenario.scenario_file import SCENARIO_DIR, load_scenario  # noqa: E402
from coopctl.sim.description import Scenario  # noqa: E402
from coopctl.sim.setup import setup  # noqa: E402
from coopctl.sim.simulate import simulate  # noqa: E402
from coopctl.studies.identify.toml_text import toml_text  # noqa: E402

TIAGO = PROJECT / "modelgen" / "robots" / "tiago.toml"
SPREAD, SEED = 0.3, 1
METRICS = ("max_position_error_window", "rms_position_error_window", "max_orientation_error_window",
           "rms_orientation_error_window", "max_e_I_after_1s", "max_saturation_fraction")


def command(*args: str) -> float:
    """Run one command of the sequence (its output shown); its wall time [s]."""
    print("$", " ".join(args), flush=True)
    started = time.perf_counter()
    subprocess.run([sys.executable, *args], check=True, cwd=PROJECT)
    return time.perf_counter() - started


def pair_scenario(path: Path, nominal_robot_file: Path | None, models: Path | None, duration: float) -> Path:
    """``tiago_pair`` without its nominal robot inertials, the controller's nominal parameters
    those of ``nominal_robot_file`` (None: the robot file's), written to ``path``."""
    data = tomllib.loads((SCENARIO_DIR / "tiago_pair.toml").read_text(encoding="utf-8"))
    data.pop("nominal_inertials")
    data["name"] = path.stem
    data["robot_file"] = str(TIAGO)
    data["duration"] = duration
    if nominal_robot_file is not None:
        data["nominal_robot_file"] = str(nominal_robot_file)
        data["models"] = [str(models)]
    header = "written by tests/study_identified_nominal.py: tiago_pair, the nominal robot parameters " + \
        (f"of {nominal_robot_file.name}" if nominal_robot_file else "the URDF's")
    path.write_text(toml_text(data, header), encoding="utf-8")
    return path


def with_truth(scenario: Scenario, truth: np.ndarray) -> Scenario:
    """``scenario`` with every robot of its plant the truth (standard parameters)."""
    robots = tuple(replace(r, true_parameters=np.array(truth, dtype=float)) for r in scenario.plant.robots)
    return scenario.with_changes(plant=scenario.plant.with_changes(robots=robots))


def with_nominal(scenario: Scenario, nominal: np.ndarray) -> Scenario:
    """``scenario`` with every robot's nominal parameters ``nominal``."""
    robots = tuple(replace(r, nominal_parameters=np.array(nominal, dtype=float)) for r in scenario.controller.robots)
    return scenario.with_changes(controller=scenario.controller.with_changes(robots=robots))


def tracking(scenario: Scenario) -> dict:
    started = time.perf_counter()
    run = simulate(setup(scenario))
    out = {key: run.metrics[key] for key in METRICS}
    out.update(completed=run.completed, message=run.message, wall_s=time.perf_counter() - started)
    return out


def study(plant: str, duration: float, out: Path, pair_duration: float = 10.0) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    excitation, log, ident, models = (out / "tiago_excitation.toml", out / f"tiago_{plant}", out / "tiago_identified",
                                      out / "models")
    seconds = {
        "excite": command("-m", "coopctl", "excite", str(TIAGO), "--duration", f"{duration:g}", "--out",
                          str(excitation)),
        "drive": command("-m", "coopctl", "drive", str(excitation), "--plant", plant, "--spread", f"{SPREAD:g}",
                         "--seed", str(SEED), "--out", str(log)),
        "identify": command("-m", "coopctl", "identify", str(TIAGO), str(log), "--out", str(ident), "--no-figures"),
    }
    identified = ident / "tiago_identified.toml"
    seconds["generate"] = command("-m", "modelgen", "generate", str(identified), "--out",
                                  str(models / "tiago_identified"))
    with np.load(log / "trajectory.npz") as npz:
        truth = np.array(npz["true_parameters"])
    report = json.loads((ident / "identify.json").read_text(encoding="utf-8"))
    urdf = load_scenario(pair_scenario(out / "tiago_pair_urdf_nominal.toml", None, None, pair_duration))
    mine = load_scenario(pair_scenario(out / "tiago_pair_identified_nominal.toml", identified, models,
                                       pair_duration))
    runs = {"urdf": tracking(with_truth(urdf, truth)),
            "identified": tracking(with_truth(mine, truth)),
            "truth": tracking(with_nominal(with_truth(urdf, truth), truth))}
    return {"plant": plant, "excitation_s": duration, "spread": SPREAD, "seed": SEED, "pair_duration_s": pair_duration,
            "heldout_to_nominal_torque_rms": report["heldout_to_nominal"], "commands_s": seconds, "tiago_pair": runs}


def print_study(r: dict) -> None:
    print(f"\n== tiago_pair on the model plant, both robots TIAGo ±{r['spread']:g} (seed {r['seed']}), "
          f"{r['pair_duration_s']:g} s; identified from {r['excitation_s']:g} s on {r['plant']} ==")
    print(f"  {'nominal model':<12} {'max pos':>9} {'RMS pos':>9} {'max ori':>9} {'RMS ori':>9} {'max |e_I|':>10} "
          f"{'saturation':>10}")
    print(f"  {'':<12} {'[mm]':>9} {'[mm]':>9} {'[deg]':>9} {'[deg]':>9} {'after 1 s':>10}")
    for name, m in r["tiago_pair"].items():
        print(f"  {name:<12} {1e3 * m['max_position_error_window']:9.3f} {1e3 * m['rms_position_error_window']:9.3f} "
              f"{np.degrees(m['max_orientation_error_window']):9.4f} "
              f"{np.degrees(m['rms_orientation_error_window']):9.4f} {m['max_e_I_after_1s']:10.4g} "
              f"{m['max_saturation_fraction']:10.2%}" + ("" if m["completed"] else f"  stopped: {m['message']}"))
    print(f"  held-out torque RMS of the identified model ≤ {max(r['heldout_to_nominal_torque_rms']):.3g} of the "
          f"URDF's; commands {', '.join(f'{k} {v:.0f} s' for k, v in r['commands_s'].items())}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plant", choices=("mujoco", "model"), default="mujoco", help="the plant identified on")
    parser.add_argument("--duration", type=float, default=60.0, help="the excitation's duration [s]")
    parser.add_argument("--out", default=str(PROJECT / "results" / "identified_nominal"), help="the study's folder")
    args = parser.parse_args()
    out = Path(args.out)
    result = study(args.plant, args.duration, out)
    print_study(result)
    (out / "identified_nominal.json").write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
