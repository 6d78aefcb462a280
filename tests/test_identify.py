"""Identification of one robot from its logs (coopctl.studies.identify, issue 20), measured
against a truth it did not write: TIAGo's inertials perturbed by ±30 % drive an optimised
excitation on the one-robot model plant, and the identified base parameters, held-out torques,
consistent fit and written robot file are compared with that truth; bad logs are refused
with exit status 2, naming the file and the cause."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

from conftest import ROBOTS, generate, run_cli
from coopctl.model.body_tree import body_tree
from coopctl.model.robot import load_robot
from coopctl.model_format.inertial import check_physical
from coopctl.sim.one_robot import OneRobotPlant
from coopctl.studies.identify import consistent
from coopctl.studies.identify.drive import drive, tracking_law, true_parameters
from coopctl.studies.identify.excitation import (TORQUE_SHARE, VELOCITY_SHARE, Excitation, Limits, excitation_text,
                                                 optimise, read_excitation)
from coopctl.studies.identify.identification import identify
from coopctl.studies.identify.logs import RobotLog, csv_columns, read_log

TIAGO = ROBOTS / "tiago.toml"


@pytest.fixture(scope="module")
def tiago():
    return load_robot("tiago")


@pytest.fixture(scope="module")
def truth(tiago):
    return true_parameters(tiago, 0.3, 1)


@pytest.fixture(scope="module")
def excitations(tiago):
    """Two excitations of TIAGo (20 s to fit, 10 s to hold out), optimised briefly."""
    fit, _ = optimise(tiago, iterations=60, seed=0, duration=20.0)
    held, _ = optimise(tiago, iterations=0, seed=5, duration=10.0)
    return fit, held


@pytest.fixture(scope="module")
def model_logs(tiago, truth, excitations):
    return tuple(drive(tiago, exc, "model", truth) for exc in excitations)


@pytest.fixture(scope="module")
def identified(tiago, model_logs):
    """Noise-free logs at a cut-off of 25 Hz: the tracking error's modes (ω_n = 10 rad/s) lie
    where a 10 Hz filter's passband is still 1 − 4e-7."""
    return identify(tiago, [model_logs[0]], [model_logs[1]], cutoff=25.0)


def test_the_excitation_keeps_the_limits_and_the_nominal_torques_within_the_efforts(tiago, excitations):
    """Sampled at 1 kHz over a period, the optimised excitation keeps every joint inside its
    range, its rate within VELOCITY_SHARE of its limit, the wheels' rates within theirs, and
    the robot file's torques along it within TORQUE_SHARE of the efforts (recomputed here from
    M¹, h¹ and B¹, not from the regressor the optimiser used)."""
    exc = excitations[0]
    lim, p = tiago.limits, tiago.standard_defaults()
    t = np.arange(0.0, exc.period, 1e-3)
    q, rates, accelerations = exc.desired(t)
    assert np.all(q[:, 3:] >= lim.lower) and np.all(q[:, 3:] <= lim.upper)
    assert np.all(np.abs(rates[:, 2:]) <= VELOCITY_SHARE * lim.velocity + 1e-12)
    wheels = rates[:, :2] @ body_tree(tiago).wheel_rates().T
    assert np.abs(wheels).max() <= VELOCITY_SHARE * lim.wheel_speed
    tau = np.array([np.linalg.solve(tiago.B1(qk), tiago.M1(qk, p) @ ak + tiago.h1(qk, rk, p))
                    for qk, rk, ak in zip(q[::10], rates[::10], accelerations[::10])])
    assert np.all(np.abs(tau) <= TORQUE_SHARE * lim.effort * 1.01)
    assert np.abs(rates).max(axis=0).min() > 0                 # every quasi-velocity moves


@pytest.mark.slow
def test_on_mujoco_the_base_parameters_and_held_out_torques_are_the_truths(tiago, truth, excitations):
    """Against a truth coopctl did not write: the excitation driven on MuJoCo (TIAGo from its
    URDF, inertials ±30 %; RK4, soft contacts, 1 kHz held torques) for 20 s, held out on another
    10 s. Of the base parameters whose relative standard deviation is ≤ 5 % (54), all but at
    most three are within 2 % of the truth; those (measured: arm_5's products Ixz, Iyz and
    arm_7's Izz, all below 2e-5 kg m², off by 2.6–7.5 %) within 10 %; the held-out torque
    RMS is ≤ 10 % of the nominal model's on every actuator (measured ≤ 1.4 %)."""
    pytest.importorskip("mujoco")
    logs = [drive(tiago, exc, "mujoco", truth) for exc in excitations]
    result = identify(tiago, [logs[0]], [logs[1]])
    true_base = tiago.to_base(truth)
    sure = (result.wls.relative_std <= 0.05) & (true_base != 0)
    error = np.abs(result.wls.estimate - true_base) / np.where(true_base != 0, np.abs(true_base), 1.0)
    assert sure.sum() >= 50
    off = sure & (error > 0.02)
    assert off.sum() <= 3 and np.all(np.abs(true_base[off]) < 2e-5), dict(zip(np.array(result.base_names)[off],
                                                                               error[off]))
    assert error[sure].max() < 0.1
    assert np.all(result.heldout_rms <= 0.1 * result.nominal_rms), result.heldout_rms / result.nominal_rms


def test_the_excitation_file_gives_back_the_trajectory(tmp_path, tiago, excitations):
    exc = excitations[1]
    out = tmp_path / "exc.toml"
    from coopctl.studies.identify.excitation import quality

    out.write_text(excitation_text(exc, quality(tiago, exc, tiago.to_base(tiago.standard_defaults())), TIAGO, out,
                                   5, 0))
    again, robot_file = read_excitation(out)
    assert robot_file == TIAGO.resolve()
    t = np.linspace(0, 25, 77)
    for a, b in zip(exc.desired(t), again.desired(t)):
        assert np.array_equal(a, b)


def test_the_model_plant_conserves_the_energy_of_a_free_robot_without_damping():
    """The paper robot (no damping) coasting under τ = 0 keeps T + V to RK4's error: 1e-9 of
    its kinetic energy over 2 s at 1 ms (an oracle the plant does not use)."""
    import casadi as ca

    rob = load_robot("paper")
    p = rob.standard_defaults()
    q0, zeta0 = np.array([0.0, 0.0, 0.3, 0.4, 4.0]), np.array([0.5, -0.8, 1.2, 0.7])
    zero = ca.Function("zero", [ca.MX.sym("t"), ca.MX.sym("q", 5), ca.MX.sym("z", 4)], [ca.DM.zeros(4)])
    run = OneRobotPlant(rob, p).run(q0, zeta0, zero, 1e-3, 2000)

    def energy(q, zeta_dot):
        qdot = rob.H_bar(q) @ zeta_dot
        return float(rob.kinetic_energy(q, qdot, p)[0] + rob.potential_energy(q, p)[0])

    start = energy(run.q[0], run.zeta_dot[0])
    kinetic = float(rob.kinetic_energy(q0, rob.H_bar(q0) @ zeta0, p)[0])
    drift = max(abs(energy(q, z) - start) for q, z in zip(run.q[::100], run.zeta_dot[::100]))
    assert drift < 1e-9 * kinetic
    assert np.abs(run.q[-1] - q0).max() > 0.5                  # it did move


def test_noise_free_model_plant_logs_give_the_truths_base_parameters_to_1e_6(tiago, truth, identified):
    """Every base parameter the log determines to a relative standard deviation of 1e-7 (52 of
    67 here, within 5.5e-7; the rest are the wrist's products of inertia down to 1e-9 kg m²,
    whose errors the plant's RK4 step sets — 56 times smaller at a quarter of the step — and the
    parameters the truth has at 0) is the truth's to 1e-6, and the held-out torques are the
    truth's: their residual's RMS is below 1e-6 of the nominal model's on every actuator."""
    true_base = tiago.to_base(truth)
    wls = identified.wls
    sure = wls.relative_std <= 1e-7
    assert sure.sum() >= 48
    error = np.abs(wls.estimate - true_base)[sure] / np.abs(true_base[sure])
    assert error.max() < 1e-6, dict(zip(np.array(identified.base_names)[sure], error))
    assert np.all(identified.heldout_rms_wls <= 1e-6 * identified.nominal_rms)
    assert np.all(identified.nominal_rms > 0)
    assert identified.wls.condition_number < 30


@pytest.mark.skipif(not consistent.available(), reason="the extra coopctl[identify] (cvxpy) is not installed")
def test_the_consistent_fit_is_physical_and_keeps_what_the_data_determine(tiago, truth, identified):
    """The LMI's standard parameters are physical (every body passes the robot file's own check,
    the joints' armature and damping are ≥ 0) and their base parameters are the weighted
    estimate's where it is determined to 1e-7 (the truth is physical, so the data need no
    compromise there)."""
    fit = identified.consistent
    assert fit is not None and fit.status in ("optimal", "optimal_inaccurate")
    for body, inertial in tiago.inertials(fit.standard).items():
        if not body.endswith("_joint"):
            check_physical(inertial, "fit", body)
    joints = [k for k, n in enumerate(tiago.standard_names) if n.endswith((".Ia", ".fv"))]
    assert np.all(fit.standard[joints] >= 0)
    sure = identified.wls.relative_std <= 1e-7
    assert np.allclose(fit.base[sure], identified.wls.estimate[sure], rtol=1e-5, atol=0)
    assert np.allclose(tiago.to_base(fit.standard), fit.base)


def test_the_csv_layout_gives_the_npz_logs_estimate(tmp_path, tiago, model_logs):
    """The same log written in the CSV layout (joint positions, wheel and joint velocities,
    efforts, columns shuffled, an extra column ignored) is read back to the npz's q[3:], ζ̇, τ
    (v and ω through the wheels' rolling rates)."""
    log = model_logs[1]
    columns = csv_columns(tiago)
    wheel_rates = log.zeta_dot[:, :2] @ body_tree(tiago).wheel_rates().T
    table = {"t": log.t[:, None], "position": log.q[:, 3:], "velocity": np.hstack([wheel_rates, log.zeta_dot[:, 2:]]),
             "effort": log.tau}
    names = [name for group in ("time", "position", "velocity", "effort") for name in columns[group]]
    values = np.hstack([table[g] for g in ("t", "position", "velocity", "effort")])
    order = np.random.default_rng(0).permutation(len(names))
    path = tmp_path / "log.csv"
    header = ",".join([names[k] for k in order] + ["temperature"])
    np.savetxt(path, np.hstack([values[:, order], np.ones((values.shape[0], 1))]), delimiter=",",
               header=header, comments="", fmt="%.17g")
    again = read_log(path, tiago)
    assert np.array_equal(again.t, log.t) and np.array_equal(again.q[:, 3:], log.q[:, 3:])
    assert np.allclose(again.zeta_dot, log.zeta_dot, rtol=0, atol=1e-12) and np.array_equal(again.tau, log.tau)


def _write(path, arrays):
    np.savez(path, **arrays)
    return str(path)


@pytest.fixture(scope="module")
def short_log(tiago, model_logs):
    """3 s of the held-out log, as npz arrays."""
    return model_logs[1].rows(0, 3001).arrays(tiago.name)


@pytest.mark.parametrize("change, key, words", [
    (lambda a: a.pop("tau"), "tau", "missing array"),
    (lambda a: a.update(q=a["q"][:-5]), "q", "has 2996 samples, but t has 3001"),
    (lambda a: a["zeta_dot"].__setitem__((1200, 3), np.nan), "zeta_dot", "sample 1200 (of 3001) is not finite"),
    (lambda a: a.update(q=a["q"][:, :5]), "q", "a log of another robot"),
    (lambda a: a.update(robot=np.array("paper")), "robot", "a log of robot 'paper', not of 'tiago'"),
    (lambda a: a["t"].__setitem__(slice(1000, None), a["t"][1000:] + 0.5), "t", "not uniformly sampled"),
])
def test_bad_npz_logs_are_refused_naming_file_array_and_cause(tmp_path, capsys, short_log, change, key, words):
    arrays = {k: np.array(v, copy=True) for k, v in short_log.items()}
    change(arrays)
    path = _write(tmp_path / "bad.npz", arrays)
    status, out, err = run_cli(capsys, "identify", str(TIAGO), path, "--out", str(tmp_path / "out"))
    assert status == 2, (out, err)
    assert f"{path}: [{key}]" in err and words in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_csv_without_a_column_is_refused_naming_it(tmp_path, capsys, tiago):
    columns = csv_columns(tiago)
    names = [n for g in ("time", "position", "velocity", "effort") for n in columns[g] if n != "arm_3_joint.effort"]
    path = tmp_path / "log.csv"
    np.savetxt(path, np.zeros((10, len(names))), delimiter=",", header=",".join(names), comments="")
    status, _, err = run_cli(capsys, "identify", str(TIAGO), str(path), "--out", str(tmp_path / "out"))
    assert status == 2 and f"{path}: [arm_3_joint.effort]: missing column" in err


def test_a_log_that_excites_too_little_is_refused_naming_the_directions(tmp_path, capsys, tiago, short_log):
    """A robot held still in one posture (gravity and nothing else) leaves most base parameters
    unexcited; the refusal says how many directions and names their parameters."""
    arrays = {k: np.array(v, copy=True) for k, v in short_log.items()}
    arrays["q"][:] = arrays["q"][0]
    arrays["zeta_dot"][:] = 0.0
    p = tiago.standard_defaults()
    arrays["tau"][:] = np.linalg.solve(tiago.B1(arrays["q"][0]), tiago.G1(arrays["q"][0], p))
    path = _write(tmp_path / "still.npz", arrays)
    status, _, err = run_cli(capsys, "identify", str(TIAGO), path, "--out", str(tmp_path / "out"))
    assert status == 2 and path in err
    assert "do not excite" in err and "beta." in err and "coopctl excite" in err


def test_identify_writes_its_report_and_a_robot_file_beside_never_over_the_users(tmp_path, capsys, model_logs, tiago):
    logs = []
    for k, log in enumerate(model_logs):
        logs.append(_write(tmp_path / f"log{k}.npz", log.arrays(tiago.name)))
    out = tmp_path / "ident"
    status, printed, err = run_cli(capsys, "identify", str(TIAGO), logs[0], "--heldout", logs[1], "--out", str(out),
                                   "--cutoff", "25")
    assert status == 0, err
    report = __import__("json").loads((out / "identify.json").read_text())
    for key in ("base_names", "base_estimate", "base_relative_std", "condition_number", "heldout_torque_rms",
                "nominal_torque_rms"):
        assert key in report
    assert len(report["heldout_torque_rms"]) == len(report["actuators"]) == tiago.dims.quasi_velocities
    assert (out / "heldout_torques.png").stat().st_size > 10_000
    written = tomllib.loads((out / "tiago_identified.toml").read_text())
    assert written["name"] == "tiago_identified" and written["urdf"]["file"] == "tiago_identified.urdf"
    assert (out / "tiago_identified.urdf").read_text().count("<inertial>") == len(tiago.manifest["tree"]["bodies"])
    status, _, err = run_cli(capsys, "identify", str(TIAGO), logs[0], "--out", str(tmp_path))
    assert status == 2 and "was not written by coopctl" in err


def test_a_two_link_robot_file_regenerated_from_the_identified_one_has_the_identified_base_parameters(tmp_path,
                                                                                                     capsys):
    """The paper robot, perturbed ±30 %, driven on the model plant: the robot file identify
    writes is a robot file modelgen generates, and its model's base parameters are the
    identified ones (the round trip through inertials, the TOML and the generator)."""
    rob = load_robot("paper")
    exc, _ = optimise(rob, iterations=20, seed=1, duration=12.0)
    truth = true_parameters(rob, 0.3, 2)
    log = drive(rob, exc, "model", truth)
    path = _write(tmp_path / "paper.npz", log.arrays(rob.name))
    status, _, err = run_cli(capsys, "identify", str(ROBOTS / "paper.toml"), path, "--out", str(tmp_path / "id"),
                             "--cutoff", "25", "--no-figures")
    assert status == 0, err
    result = generate(tmp_path / "id" / "paper_identified.toml", tmp_path / "model")
    assert result.returncode == 0, result.stderr
    regenerated = load_robot(tmp_path / "model")
    report = __import__("json").loads((tmp_path / "id" / "identify.json").read_text())
    identified = np.array(report["base_consistent"] or report["base_estimate"])
    assert np.allclose(regenerated.to_base(regenerated.standard_defaults()), identified, rtol=1e-9, atol=1e-12)
    assert np.allclose(identified, rob.to_base(truth), rtol=1e-5)


def test_the_tracking_law_keeps_a_plant_30_percent_off_on_the_excitation_and_within_its_limits(tiago, excitations,
                                                                                              model_logs):
    """Computed torque on the nominal model drives a plant whose inertials are 30 % off: its
    joints stay within 0.1 rad (or m) of the excitation (the gravity error over a stiffness of
    ω_n² M¹; measured 0.06), the heading within 0.01 rad, every joint inside its URDF range and
    no torque beyond the efforts."""
    exc, log = excitations[0], model_logs[0]
    q_d, _, _ = exc.desired(log.t)
    lim = tiago.limits
    assert np.abs(log.q[:, 3:] - q_d[:, 3:]).max() < 0.1
    assert np.abs(log.q[:, 2] - q_d[:, 2]).max() < 1e-2
    assert np.all(log.q[:, 3:] >= lim.lower) and np.all(log.q[:, 3:] <= lim.upper)
    assert np.all(np.abs(log.tau) <= lim.effort)
    assert tracking_law(tiago, exc).name() == "tracking_law"


def test_drive_and_excite_on_the_command_line(tmp_path, capsys):
    """``coopctl excite`` writes an excitation file and refuses to replace a file it did not
    write; ``coopctl drive`` writes its log as trajectory.npz with the plant's truth."""
    exc = tmp_path / "exc.toml"
    status, out, err = run_cli(capsys, "excite", str(ROBOTS / "paper.toml"), "--duration", "2", "--iterations", "5",
                               "--out", str(exc))
    assert status == 0, err
    status, out, err = run_cli(capsys, "drive", str(exc), "--spread", "0.2", "--seed", "3", "--out",
                               str(tmp_path / "run"))
    assert status == 0, err
    with np.load(tmp_path / "run" / "trajectory.npz") as npz:
        assert npz["q"].shape == (2001, 5) and str(npz["plant"]) == "model"
        truth = npz["true_parameters"]
    rob = load_robot("paper")
    assert np.array_equal(truth, true_parameters(rob, 0.2, 3)) and not np.array_equal(truth, rob.standard_defaults())
    user = tmp_path / "mine.toml"
    user.write_text("# my notes\n")
    status, _, err = run_cli(capsys, "excite", str(ROBOTS / "paper.toml"), "--out", str(user))
    assert status == 2 and "not replaced" in err and user.read_text() == "# my notes\n"


def test_limits_scale_an_excitation_into_range(tiago):
    """Coefficients far beyond the limits are scaled into them (and offsets clipped)."""
    lim = Limits.of(tiago)
    nz = tiago.dims.quasi_velocities
    wild = Excitation("tiago", 10.0, np.full((nz, 3), 5.0), np.full((nz, 3), -5.0), np.full(nz - 2, 10.0))
    tame = lim.feasible(wild)
    q, rates, _ = tame.desired(np.linspace(0, 10, 2001))
    assert np.all(q[:, 3:] <= lim.upper + 1e-12) and np.all(q[:, 3:] >= lim.lower - 1e-12)
    assert np.all(np.abs(rates[:, 2:]) <= VELOCITY_SHARE * lim.velocity + 1e-12)


def test_a_log_shorter_than_the_filters_edges_is_refused(tmp_path, capsys, short_log):
    arrays = {k: (v[:500] if k != "robot" else v) for k, v in short_log.items()}
    path = _write(tmp_path / "short.npz", arrays)
    status, _, err = run_cli(capsys, "identify", str(TIAGO), path, "--out", str(tmp_path / "o"))
    assert status == 2 and f"{path}: [t]" in err and "filter's edges" in err


def test_robot_log_rows_keep_every_array(model_logs):
    log = model_logs[1]
    part = log.rows(10, 20)
    assert isinstance(part, RobotLog) and part.t.size == 10 and np.array_equal(part.tau, log.tau[10:20])


def test_without_cvxpy_least_squares_still_identifies_and_says_what_to_install(tmp_path, capsys, monkeypatch,
                                                                               model_logs, tiago):
    """The LMI is an optional extra: without it identify writes the weighted estimate, says
    how to get the consistent fit, and the robot file (when the least change of the robot
    file's parameters is physical) or why there is none."""
    monkeypatch.setattr(consistent, "available", lambda: False)
    path = _write(tmp_path / "log.npz", model_logs[0].arrays(tiago.name))
    status, _, err = run_cli(capsys, "identify", str(TIAGO), path, "--out", str(tmp_path / "id"), "--no-figures")
    assert status == 0, err
    assert "coopctl[identify]" in err
    report = __import__("json").loads((tmp_path / "id" / "identify.json").read_text())
    assert report["base_consistent"] is None and report["consistent"] is None
    assert "coopctl[identify]" in report["consistent_note"]
    assert report["robot_file_written"] or report["robot_file_not_written"]
    assert not (tmp_path / "id" / "heldout_torques.png").exists()


def test_a_urdf_robot_file_regenerated_from_the_identified_one_has_the_identified_base_parameters(tmp_path, capsys,
                                                                                                 monkeypatch):
    """The paper robot written as a URDF and generated through the URDF path, perturbed ±30 %
    and driven on the model plant: identify writes a [urdf] robot file and a copy of the URDF
    with the identified inertials (on each body's own link; merged links carry none) and
    damping, and modelgen generates from them a model whose base parameters are the identified
    ones (TIAGo's, regenerated the same way outside the suite: to 4e-15)."""
    from test_urdf_model import PAPER_AS_URDF
    from conftest import run_module

    folder = tmp_path / "robot"
    folder.mkdir()
    result = run_module("modelgen", "urdf", str(ROBOTS / "paper.toml"), "--out", str(folder / "paper.urdf"))
    assert result.returncode == 0, result.stderr
    (folder / "paper_urdf.toml").write_text(PAPER_AS_URDF)
    assert generate(folder / "paper_urdf.toml", tmp_path / "models" / "paper_urdf").returncode == 0
    monkeypatch.setenv("COOPCTL_MODELS", str(tmp_path / "models"))
    rob = load_robot("paper_urdf")
    exc, _ = optimise(rob, iterations=20, seed=1, duration=12.0)
    truth = true_parameters(rob, 0.3, 2)
    path = _write(tmp_path / "log.npz", drive(rob, exc, "model", truth).arrays(rob.name))
    status, _, err = run_cli(capsys, "identify", str(folder / "paper_urdf.toml"), path, "--out", str(tmp_path / "id"),
                             "--cutoff", "25", "--no-figures")
    assert status == 0, err
    written = tomllib.loads((tmp_path / "id" / "paper_urdf_identified.toml").read_text())
    assert written["urdf"]["file"] == "paper_urdf_identified.urdf"
    assert generate(tmp_path / "id" / "paper_urdf_identified.toml", tmp_path / "again").returncode == 0
    regenerated = load_robot(tmp_path / "again")
    report = __import__("json").loads((tmp_path / "id" / "identify.json").read_text())
    identified = np.array(report["base_consistent"] or report["base_estimate"])
    assert regenerated.base_names == rob.base_names
    assert np.allclose(regenerated.to_base(regenerated.standard_defaults()), identified, rtol=1e-9, atol=1e-12)


def test_an_arm_robot_file_regenerated_from_the_identified_one_has_the_identified_parameters(tmp_path, capsys):
    """An [arm] robot file on its own platform (the UR5 on the file's platform), perturbed ±30 %
    and driven on the model plant: identify writes a robot file of the same form — [platform],
    one [wheel] table, the arm's URDF copied with the identified inertials and damping, the
    armature in [arm] — and modelgen reads it back to the identified standard parameters: the
    two wheels one (the form ties them), the wheel joints' damping the robot file's."""
    robot = "ur5_base"
    rob = load_robot(robot)
    exc, _ = optimise(rob, iterations=20, seed=1, duration=12.0)
    truth = true_parameters(rob, 0.3, 2)
    path = _write(tmp_path / "log.npz", drive(rob, exc, "model", truth).arrays(rob.name))
    out = tmp_path / "id"
    status, _, err = run_cli(capsys, "identify", str(ROBOTS / f"{robot}.toml"), path, "--out", str(out), "--cutoff",
                             "25", "--no-figures")
    assert status == 0, err
    written = tomllib.loads((out / f"{robot}_identified.toml").read_text())
    assert written["arm"]["file"] == f"{robot}_identified_arm.urdf" and "urdf" not in written
    assert {"platform", "wheel", "geometry"} <= set(written) and written["arm"]["mount"]["parent"] == "platform"
    assert generate(out / f"{robot}_identified.toml", tmp_path / "again").returncode == 0
    regenerated = load_robot(tmp_path / "again")
    report = __import__("json").loads((out / "identify.json").read_text())
    standard = np.array((report["consistent"] or {}).get("standard_estimate") or [])
    assert regenerated.standard_names == rob.standard_names and standard.size == rob.dims.standard
    assert np.allclose(regenerated.standard_defaults(), standard, rtol=1e-9, atol=1e-12)
    names = rob.standard_names
    for p in rob.body_parameter_names["wheel_left"]:
        assert standard[names.index(f"wheel_left.{p}")] == standard[names.index(f"wheel_right.{p}")]
    assert np.allclose(regenerated.to_base(regenerated.standard_defaults()), report["base_consistent"], rtol=1e-9,
                       atol=1e-12)


def test_parameters_an_arm_robot_files_platform_cannot_state_are_refused_naming_them():
    """Two different wheels, or damped wheel joints, have no [wheel] table of their own: no file
    is written, and the refusal names the parameters."""
    from coopctl.model_format.errors import InputError
    from coopctl.studies.identify.robot_file import identified_files

    rob = load_robot("ur5_base")
    names = rob.standard_names
    for name, factor in (("wheel_right.m", 1.1), ("wheel_left_joint.fv", None)):
        standard = rob.standard_defaults()
        k = names.index(name)
        standard[k] = standard[k] * factor if factor else 0.5
        with pytest.raises(InputError) as refused:
            identified_files(ROBOTS / "ur5_base.toml", rob, standard, "test")
        assert "[wheel]" in str(refused.value) and name in str(refused.value)
    assert set(identified_files(ROBOTS / "ur5_base.toml", rob, rob.standard_defaults(), "test")) == {
        "ur5_base_identified.toml", "ur5_base_identified_arm.urdf"}


def test_an_arm_on_a_urdf_base_is_written_with_both_urdfs_and_read_back_to_its_parameters(tmp_path, monkeypatch):
    """The UR5 mounted with [arm] on a base URDF: the identified files are the robot file and
    copies of both URDFs (each body's inertial on its own link, in its file), and modelgen reads
    them back to the standard parameters they were written with (a physical draw ±30 % of the
    robot file's: bodies, both wheels apart, armature)."""
    from test_urdf_model import arm_on_base_urdf
    from coopctl.studies.identify.robot_file import identified_files
    from coopctl.studies.sweep import perturbed_parameters

    folder = tmp_path / "robot"
    folder.mkdir()
    robot_file = arm_on_base_urdf(folder)
    assert generate(robot_file, tmp_path / "models" / "on_base").returncode == 0
    monkeypatch.setenv("COOPCTL_MODELS", str(tmp_path / "models"))
    rob = load_robot("on_base")
    standard = perturbed_parameters(rob, rob.standard_defaults(), np.random.default_rng(4), 0.3)
    files = identified_files(robot_file, rob, standard, "test")
    assert set(files) == {"on_base_identified.toml", "on_base_identified.urdf", "on_base_identified_arm.urdf"}
    out = tmp_path / "id"
    out.mkdir()
    for name, content in files.items():
        (out / name).write_bytes(content)
    assert generate(out / "on_base_identified.toml", tmp_path / "again").returncode == 0
    regenerated = load_robot(tmp_path / "again")
    assert regenerated.standard_names == rob.standard_names
    assert np.allclose(regenerated.standard_defaults(), standard, rtol=1e-9, atol=1e-12)
