"""Bad scenario files are refused with the file and the key, without a traceback; a run
that goes singular stops with the time and the cause and keeps what it computed."""
import json
import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import PROJECT, ROBOTS, run_cli, run_module, scenario_text, write_scenario
from coopctl.model_format.errors import InputError, InputErrors
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup

CASES = {
    "unknown key": ((("dt = 0.001", "dt = 0.001\nintegrator = 'euler'"),), "integrator", "unknown key"),
    "unknown controller key": ((("K_o = 8.0", "K_o = 8.0\nK_d = 1.0"),), "controller.K_d", "unknown key"),
    "wrong shape of a gain": ((("K_p = 40.0", "K_p = [40.0, 40.0, 40.0]"),), "controller.K_p", "shape"),
    "gain not positive definite": ((("K_o = 8.0", "K_o = [[8.0, 9.0, 0, 0], [9.0, 8.0, 0, 0], [0, 0, 8.0, 0], [0, 0, 0, 8.0]]"),),
                                   "controller.K_o", "positive definite"),
    "wrong length of λ_Id": ((("lambda_Id = [5.0, 0.0, 0.0, 0.0]", "lambda_Id = [5.0, 0.0, 0.0]"),),
                             "controller.lambda_Id", "expected 4 numbers"),
    "missing robot file": (((str(PROJECT / "modelgen" / "robots" / "paper.toml"), "/nonexistent/robot.toml"),),
                           "robot_file", "does not exist"),
    "kappa paper with three robots": ((("[controller]", "[[robot]]\ngrasp = [0.0, 0.4, 0.0, -1.5707963267948966]\nheading = 0.0\n\n[controller]"),
                                       ("lambda_Id = [5.0, 0.0, 0.0, 0.0]", "lambda_Id = [5.0, 0, 0, 0, 0, 0, 0, 0]")),
                                      "controller.kappa", "only fits a planar4 object and m = 2"),
    "pose that does not close the chain": ((("heading = 1.5707963267948966     # θ_1(0) = π/2",
                                             "q0 = [-1.0, -0.3, 1.5707963267948966, -1.5707963267948966, 4.71238898038469] #"),),
                                           "robot[0].q0", "does not close the chain"),
    "grasp out of reach": ((("x0 = [0.0, 0.0, 1.0, 0.0]", "x0 = [0.0, 0.0, 2.5, 0.0]"),), "robot[0].heading",
                           "does not close the chain"),
    "negative dt": ((("dt = 0.001", "dt = -0.001"),), "dt", "positive"),
    "schedule off the step grid": ((("mass = 1.0                       # true m_o\ninertia = 1.0                    # true I_o about the vertical",
                                     "schedule = { period = 0.0015, mass = [1.0, 2.0], inertia = [1.0, 2.0] }"),),
                                   "object.schedule.period", "step boundaries"),
    "bad inertial": ((("link2 = { mass = 2.0", "link2 = { mass = -2.0"),), "nominal_inertials.link2.mass", "non-negative"),
    "unknown body": ((("link2 = { mass = 2.0", "arm = { mass = 2.0"),), "nominal_inertials.arm", "unknown body"),
    "wrong kappa": ((('kappa = "paper"', 'kappa = "big"'),), "controller.kappa", "expected one of"),
    "empty name": ((('name = "paper"', 'name = ""'),), "name", "identifier"),
    "name that leaves results/": ((('name = "paper"', 'name = "../x"'),), "name", "identifier"),
    "name two levels up": ((('name = "paper"', 'name = "../../y"'),), "name", "identifier"),
    "long name": ((('name = "paper"', f'name = "{"a" * 300}"'),), "name", "at most 64"),
    "tiny dt": ((("dt = 0.001", "dt = 1e-300"),), "dt", "below"),
    "duration off the step grid": ((("duration = 10.0", "duration = 10.0005"),), "duration",
                                   "whole number of steps"),
    "robot file is a folder": (((str(PROJECT / "modelgen" / "robots" / "paper.toml"), str(PROJECT / "modelgen" / "robots")),),
                               "robot_file", "is a folder"),
    "force gain too large": ((("K_f = 5000.0", "K_f = 1e300"),), "controller.K_f", "cannot be solved accurately"),
    "force loop ill-conditioned": ((("K_f = 5000.0", "K_f = [1e-9, 1e-9, 1e-9, 1e9]"),), "controller.K_f",
                                   "cannot be solved accurately"),
    "coinciding grasps": ((("grasp = [0.5, 0.0, 0.0, 3.141592653589793]", "grasp = [-0.5, 0.0, 0.0, 3.141592653589793]"),),
                          "robot[1].grasp", "same point"),
    "window after the run": ((("duration = 10.0", "duration = 4.0"),), "metrics.window", "starts after the run ends"),
    "window ending after the run": ((("window = [5.0, 10.0]", "window = [5.0, 12.0]"),), "metrics.window",
                                    "ends after the run ends at 10 s"),
    "heading and q0 both": ((("heading = 1.5707963267948966     # θ_1(0) = π/2",
                              "q0 = [-0.5, -0.3, 1.5707963267948966, 0.0, 4.71238898038469]\nheading = 1.0 #"),),
                            "robot[0].heading", "not both"),
    "parameter of another family": ((('type = "paper"', 'type = "line"\nspeed = 2.0'),), "desired.speed",
                                    'belongs to type = "paper" (the type here is "line")'),
    "wheels without friction": ((("wheel_friction = 1000.0", "wheel_friction = 0.0"),), "plant.wheel_friction",
                                "must be positive"),
    "unknown plant key": ((("wheel_friction = 1000.0", "wheel_friction = 1000.0\nsupports = 4"),), "plant.supports",
                          "unknown key"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_refused_with_file_and_key(case, tmp_path):
    """Refused on load, or — for what needs the compiled kernels (inverse kinematics, the
    coupled base set) — by the set-up step, before any run."""
    edits, key, reason = CASES[case]
    path = write_scenario(tmp_path, scenario_text(*edits))
    with pytest.raises(InputError) as error:
        setup(load_scenario(path))
    message = str(error.value)
    assert str(path) in message and f"[{key}]" in message and reason in message, message


def test_a_scenario_is_plain_data_loaded_without_compiling(monkeypatch):
    """Loading validates and reads manifests only: with every compiler call failing it
    still loads, and the result pickles (it can be shipped to worker processes)."""
    import pickle
    import coopctl.model_format.build as build

    def no_compiling(*args, **kwargs):
        raise AssertionError("load_scenario compiled something")
    monkeypatch.setattr(build, "compile_library", no_compiling)
    monkeypatch.setattr(build, "load_functions", no_compiling)
    scenario = load_scenario("paper")
    copy = pickle.loads(pickle.dumps(scenario))
    assert copy.name == scenario.name and np.array_equal(copy.controller.robots[1].grasp, scenario.controller.robots[1].grasp)
    assert all(spec.q0 is None and spec.heading is not None for spec in scenario.plant.robots)


def test_syntax_error_names_the_line(tmp_path):
    path = write_scenario(tmp_path, scenario_text(("[controller]", "[controller")))
    with pytest.raises(InputError, match="line"):
        load_scenario(path)


@pytest.mark.parametrize("case", ["wrong shape of a gain", "missing robot file"])
def test_command_line_prints_no_traceback(case, tmp_path):
    edits, key, reason = CASES[case]
    path = write_scenario(tmp_path, scenario_text(*edits))
    result = subprocess.run([sys.executable, "-m", "coopctl", "run", str(path), "--out", str(tmp_path / "out")],
                            capture_output=True, text=True, cwd=PROJECT)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and f"[{key}]" in result.stderr and str(path) in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_run_that_goes_singular_stops_and_keeps_its_results(tmp_path):
    """The desired motion lifts the object out of the arms' reach: θ2 → π, J_e singular."""
    text = scenario_text(('type = "paper"', 'type = "line"\nvelocity = [0.0, 0.0, 0.3, 0.0]'),
                         ("duration = 10.0", "duration = 3.0"), ("window = [5.0, 10.0]", "window = [1.0, 3.0]"))
    path = write_scenario(tmp_path, text)
    out = tmp_path / "out"
    result = subprocess.run([sys.executable, "-m", "coopctl", "run", str(path), "--out", str(out)],
                            capture_output=True, text=True, cwd=PROJECT)
    assert result.returncode == 3, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    assert "stopped at t =" in result.stderr and "cond(J_e)" in result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is False and "cond(J_e)" in summary["message"]
    with np.load(out / "trajectory.npz") as npz:
        t, cond = npz["t"], npz["cond_J_e"]
        assert 0.5 < t[-1] < 3.0 and len(t) == int(round(t[-1] / 0.001)) + 1
        assert np.all(np.isfinite(npz["x_o"])) and cond.max() <= 1e6
    assert (out / "fig2_internal_force.png").exists()


def test_a_scenario_name_is_not_hidden_by_a_folder_of_that_name(tmp_path, monkeypatch):
    """`coopctl run paper` from a folder that holds results/…/paper or a folder `paper`
    (an earlier run's --out) still means the shipped scenario; a folder given as a path is
    refused."""
    (tmp_path / "paper").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_scenario("paper").name == "paper"
    with pytest.raises(InputError, match="is a folder"):
        load_scenario(tmp_path / "paper")
    with pytest.raises(InputError, match="does not exist"):
        load_scenario("missing/paper.toml")


# ---- all errors at once, "did you mean" -------------------------------------------------

MANY = (("duration = 10.0", "duraton = 10.0"), ("K_o = 8.0", "K_o = -8.0"), ("Gamma = 0.5", "Gama = 0.5"),
        ("mass = 1.0  ", "mass = 'heavy'"), ("grasp = [0.5, 0.0, 0.0, 3.141592653589793]", "grasp = [0.5, 0.0]"),
        ('kappa = "paper"', 'kappa = "big"'))
"""Six independent errors in five tables: each must be reported, with its own key."""


def test_every_error_of_a_file_is_reported_at_once(tmp_path):
    path = write_scenario(tmp_path, scenario_text(*MANY))
    with pytest.raises(InputErrors) as refused:
        load_scenario(path)
    lines = str(refused.value).splitlines()
    expected = {"[duraton]": "unknown key duraton; did you mean duration?",
                "[controller.K_o]": "positive definite",
                "[controller.Gama]": "unknown key Gama; did you mean Gamma?",
                "[object.mass]": "expected a finite number, got 'heavy'",
                "[robot[1].grasp]": "expected 4 numbers, got 2",
                "[controller.kappa]": "expected one of paper, off, model, got 'big'"}
    assert len(lines) == len(expected) == len(refused.value.errors), lines
    for key, reason in expected.items():
        assert sum(line.startswith(f"{path}: {key}: ") and reason in line for line in lines) == 1, (key, lines)
    assert not any("missing key" in line for line in lines)        # duraton is not also "missing duration"
    assert isinstance(refused.value, InputError) and refused.value.key == "duraton"


def test_the_command_line_prints_one_line_per_error(tmp_path, capsys):
    path = write_scenario(tmp_path, scenario_text(*MANY))
    status, out, err = run_cli(capsys, "run", str(path), "--out", str(tmp_path / "out"))
    lines = err.splitlines()
    assert status == 2 and out == "" and len(lines) == len(MANY), err
    assert all(line.startswith(f"error: {path}: [") for line in lines) and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_at_most_twenty_errors_are_listed(tmp_path):
    text = scenario_text(("dt = 0.001", "dt = 0.001\n" + "\n".join(f"extra_{i} = {i}" for i in range(25))))
    path = write_scenario(tmp_path, text)
    with pytest.raises(InputErrors) as refused:
        load_scenario(path)
    lines = str(refused.value).splitlines()
    assert len(refused.value.errors) == 20 and refused.value.more == 5
    assert lines[:20] == [f"{path}: [extra_{i}]: unknown key extra_{i}" for i in range(20)]
    assert lines[20:] == ["… and 5 more errors"]


@pytest.mark.parametrize("edit, key, reason", [
    (("duration = 10.0", "duraton = 10.0"), "duraton", "unknown key duraton; did you mean duration?"),
    (("Gamma = 0.5", "Gama = 0.5"), "controller.Gama", "unknown key Gama; did you mean Gamma?"),
    (("Gamma = 0.5", "gamma = 0.5"), "controller.gamma", "unknown key gamma; did you mean Gamma?"),
    (("[metrics]", "[metric]"), "metric", "unknown key metric; did you mean metrics?"),
    (("[desired]", "[desire]"), "desire", "unknown key desire; did you mean desired?"),
    (("frequency = 1.0 }   # d_1", "frequncy = 1.0 }   # d_1"), "robot[0].disturbance.frequncy",
     "unknown key frequncy; did you mean frequency?"),
    (("K_o = 8.0", "K_o = 8.0\nwobble = 1.0"), "controller.wobble", "unknown key wobble"),
])
def test_a_misspelt_key_is_named_with_what_it_may_mean(edit, key, reason, tmp_path):
    path = write_scenario(tmp_path, scenario_text(edit))
    with pytest.raises(InputErrors) as refused:
        load_scenario(path)
    assert [(e.key, e.reason) for e in refused.value.errors] == [(key, reason)], str(refused.value)


def test_a_sweep_file_reports_its_errors_at_once(tmp_path, capsys):
    path = write_scenario(tmp_path, 'scenario = "paper"\nruns_per_point = 0\nsed = 1\n[axes]\nK_x = [1.0]\n'
                                    'Gamma = [-1.0]\n', "grid")
    status, _, err = run_cli(capsys, "check", str(path))
    assert status == 2 and err.splitlines() == [
        f"error: {path}: [sed]: unknown key sed; did you mean seed?",
        f"error: {path}: [runs_per_point]: must be at least 1, got 0",
        f"error: {path}: [axes.K_x]: unknown axis K_x; did you mean K_p?",
        f"error: {path}: [axes.Gamma]: values must be at least 0, got -1"], err


VALUES = {
    "duration": "1.0", "robot_file": f'"{ROBOTS / "paper.toml"}"',
    "desired.type": '"hold"', "desired.x0": "[0.0, 0.0, 1.0, 0.0]",
    "object.mass": "1.0", "object.inertia": "1.0", "object.nominal_mass": "1.0", "object.nominal_inertia": "1.0",
    "robot.grasp": ["[-0.5, 0.0, 0.0, 0.0]", "[0.5, 0.0, 0.0, 3.141592653589793]"],
    "robot.heading": ["1.5707963267948966", "1.5707963267948966"],
    "controller.K_p": "40.0", "controller.K_o": "8.0", "controller.K_f": "5000.0",
    "controller.lambda_Id": "[5.0, 0.0, 0.0, 0.0]",
}
"""What a new user would write for each key a refusal asks for (and nothing else)."""


def _what_was_asked(error: InputError) -> dict[str, list[str]]:
    """The keys a refusal asks for, by table: the key itself, or a table's "it needs" list."""
    table, _, name = error.key.rpartition(".")
    if "needs" not in error.reason:
        return {table: [name]}
    needed = error.reason.split("needs ", 1)[1].rstrip(")")
    return {error.key: [re.sub(r" \(.*", "", k) for k in needed.split(", ")]}


def test_a_minimal_scenario_takes_two_tries(tmp_path):
    """Written from an empty file by adding just what each refusal asks for, a scenario loads
    on the second try: the first refusal names every key a scenario needs."""
    tables: dict[str, dict[str, str]] = {"": {}}
    tries = 0
    while True:
        text = "\n".join(f"{k} = {v}" for k, v in tables[""].items())
        for table, keys in tables.items():
            if table == "robot":
                text += "".join("\n[[robot]]\n" + "\n".join(f"{k} = {VALUES[f'robot.{k}'][i]}" for k in keys)
                                for i in range(2))
            elif table:
                text += f"\n[{table}]\n" + "\n".join(f"{k} = {VALUES[f'{table}.{k}']}" for k in keys)
        path = write_scenario(tmp_path, text + "\n", "minimal")
        tries += 1
        try:
            scenario = load_scenario(path)
            break
        except InputErrors as refused:
            assert tries == 1, str(refused)
            for error in refused.errors:
                for table, keys in _what_was_asked(error).items():
                    tables.setdefault(table, {}).update({k: VALUES[k if not table else f"{table}.{k}"]
                                                         for k in keys if table != "robot"})
                    if table == "robot":
                        tables["robot"] = dict.fromkeys(keys, "")
    assert tries == 2 and scenario.m == 2 and scenario.duration == 1.0


# ---- the metrics window and a shorter --duration ----------------------------------------

def test_a_file_window_that_a_shorter_duration_leaves_becomes_its_second_half(tmp_path, capsys):
    out = tmp_path / "out"
    status, _, err = run_cli(capsys, "run", "paper", "--duration", "2", "--no-figures", "--out", str(out))
    assert status == 0, err
    notices = [line for line in err.splitlines() if line.startswith("coopctl: ")]
    assert notices == [f"coopctl: {load_scenario('paper').source}: [metrics.window] [5, 10] s does not fit the "
                       "run of 2 s (--duration); the metrics window is its second half, [1, 2] s"], err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["window_s"] == [1.0, 2.0] and summary["duration_s"] == 2.0
    assert summary["max_e_o_window"] == summary["max_e_o_last_half"]    # the same records, counted alike


@pytest.mark.parametrize("duration, window", [(7.0, (3.5, 7.0)), (10.0, (5.0, 10.0)), (12.0, (5.0, 10.0))])
def test_only_a_file_window_that_no_longer_fits_is_replaced(duration, window):
    """[5, 10] s within a run of 10 or 12 s is kept; past the end of a 7 s run it is not."""
    assert load_scenario("paper", {"duration": duration}, {"duration": "--duration"}).window == window


@pytest.mark.parametrize("window, when", [(["1", "3"], "ends"), (["2.5", "3"], "starts")])
def test_an_explicit_window_that_does_not_fit_is_refused(window, when, tmp_path, capsys):
    status, _, err = run_cli(capsys, "run", "paper", "--duration", "2", "--window", *window, "--out", str(tmp_path / "o"))
    assert status == 2 and err.startswith("error: option --window: ") and f"{when} after the run ends at 2 s" in err, err
    assert not (tmp_path / "o").exists()


# ---- coopctl check ------------------------------------------------------------------------

def test_check_validates_a_scenario_without_compiling_or_running(tmp_path):
    """With an empty cache, `check` says ok (of a team of two models, of the integral law)
    and compiles no closed loop; a pose that only the set-up step can test is refused by it
    too."""
    from coopctl.model_format.build import cache_dir

    setup(load_scenario("mixed_team"), compile=False)           # the robots' kernels built, in our cache
    cache = tmp_path / "cache"
    shutil.copytree(cache_dir() / "kernels", cache / "kernels")   # only those: no closed loop
    for name in ("mixed_team", "paper_measured_forces"):
        started = time.monotonic()
        result = run_module("coopctl", "check", name, env={"COOPCTL_CACHE": str(cache)})
        assert result.returncode == 0 and result.stderr == "", result.stderr
        assert result.stdout.startswith(f"ok: scenario {name} (") and result.stdout.count("\n") == 1, result.stdout
        assert time.monotonic() - started < 30
    assert not (cache / "closed_loops").exists() or not any((cache / "closed_loops").iterdir())
    edits, key, reason = CASES["grasp out of reach"]
    path = write_scenario(tmp_path, scenario_text(*edits))
    refused = run_module("coopctl", "check", str(path), env={"COOPCTL_CACHE": str(cache)})
    assert refused.returncode == 2 and refused.stdout == "" and f"[{key}]" in refused.stderr and reason in refused.stderr


def test_check_validates_a_sweep_file_and_its_scenario(tmp_path, capsys):
    good = write_scenario(tmp_path, 'scenario = "paper"\nruns_per_point = 3\n[axes]\nK_p = [1.0, 2.0]\n'
                                    'Gamma = [0.0, 0.5, 1.0]\n', "grid")
    status, out, err = run_cli(capsys, "check", str(good))
    assert status == 0 and err == "" and out.startswith("ok: sweep file grid (") and "6 points × 3 runs" in out, out + err
    scenario = write_scenario(tmp_path, scenario_text(("adaptive = true", "adaptive = false")), "fixed")
    bad = write_scenario(tmp_path, 'scenario = "fixed.toml"\nruns_per_point = 3\n[axes]\nGamma = [0.5]\n', "grid")
    status, out, err = run_cli(capsys, "check", str(bad))
    assert status == 2 and out == "" and f"{bad}: [axes.Gamma]: the runs are non-adaptive" in err, err
    assert scenario.exists()


# ---- -q, -v, --version --------------------------------------------------------------------

@pytest.mark.parametrize("options, notice", [([], True), (["-q"], False), (["--quiet"], False), (["-v"], True)])
def test_quiet_hides_notices_and_verbose_adds_debug_messages(options, notice, tmp_path, capsys):
    for before in (True, False):                  # `coopctl -q run …` and `coopctl run … -q`
        args = ["run", "paper", "--duration", "0.4", "--no-figures", "--out", str(tmp_path / f"o{before}")]
        status, _, err = run_cli(capsys, *(options + args if before else args + options))
        assert status == 0, err
        assert ("does not fit the run of 0.4 s" in err) == notice, err
        assert ("coopctl: read scenario paper from" in err) == (options == ["-v"]), err


def test_compare_says_the_notice_once(tmp_path, capsys):
    """Both runs of a comparison load the scenario; its window notice is said once."""
    status, _, err = run_cli(capsys, "compare", "paper", "--duration", "0.4", "--no-figures", "--out", str(tmp_path))
    assert status == 0 and err.count("does not fit the run of 0.4 s") == 1, err
    summaries = [json.loads(p.read_text()) for p in tmp_path.glob("*/summary.json")]
    assert len(summaries) == 2 and all(s["window_s"] == [0.2, 0.4] for s in summaries)


def test_quiet_and_verbose_do_not_go_together(capsys):
    status, _, err = run_cli(capsys, "check", "paper", "-q", "-v")
    assert status == 2 and "not allowed with argument" in err


def test_version_is_printed_without_loading_the_numerics():
    from importlib.metadata import version

    result = run_module("coopctl", "--version")
    assert result.returncode == 0 and result.stdout == f"coopctl {version('coopctl')}\n"
    probe = ("import sys\nfrom coopctl.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass\n"
             "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'casadi', 'matplotlib', 'mujoco', 'tqdm'}))")
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=PROJECT,
                            env={**os.environ})
    assert loaded.stdout.splitlines()[-1] == "[]", loaded.stdout + loaded.stderr
