"""The model plant's required wheel friction (MODEL §10), recorded at every step: on the
continuous loop it is the traction of the motion the torque-driven plant makes under the
law's torques, whose Newton–Euler closes (the residual); on the held loop the record of
step k is the traction under the torques held up to t_k; summary.json reports each robot's
largest, and a run that needs more than the scenario's wheel_friction says so in one line."""
from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from conftest import PROJECT, relative_error, run_cli, scenario_text, write_scenario
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.held_loop import held_plant
from coopctl.sim.setup import setup
from coopctl.sim.simulate import run_monitor, simulate
from coopctl.symbolic.kernel import Kernel
from test_held_loop import TIAGO_PAIR, _continuous_point, paper_with_efforts


def _moving_state(su, rng):
    """The set-up's initial state with the object moving and the estimate 20 % off."""
    st = su.structure
    s, lay = su.initial_state.copy(), st.state_layout
    s[lay.slice("xdot_o")] = rng.normal(scale=0.2, size=st.task.size)
    if "zeta_dot" in lay.blocks:
        rates = st.initial_rates(s[lay.slice("x_o")], s[lay.slice("xdot_o")],
                                 [s[lay.robot_slice("q", j)] for j in range(st.m)])
        for i, redundant in enumerate(st.redundant):
            if redundant:
                s[lay.robot_slice("zeta_dot", i)] = rates[i]
    theta = lay.slice("theta_hat")
    s[theta] *= 1 + 0.2 * rng.uniform(-1, 1, theta.stop - theta.start)
    return s


@pytest.mark.parametrize("scenario", ["paper", "tiago_pair"])
def test_continuous_loops_required_friction_is_the_traction_of_its_motion(scenario):
    """At a moving state, the continuous loop's recorded required μ (from its own ζ̈ and
    gripper wrenches) equals that of the torque-driven plant under the law's torques (its
    ζ̈ and the object's wrench on each gripper from another path through the dynamics), and
    the ground wrench's forward force and yaw moment are the wheel tractions' (residual ~ 0):
    τ, ζ̈, the wrench and the disturbance are one consistent motion. Symbolic, not compiled."""
    su = setup(load_scenario("paper" if scenario == "paper" else TIAGO_PAIR), compile=False)
    st, held = su.structure, held_plant(su.structure)
    s = _moving_state(su, np.random.default_rng(5))
    u = np.atleast_2d(su.scenario.plant.object_true.at(np.array([0.0])))[0]
    t = 0.37
    y = st.output_layout.unpack(np.array(st.outputs_function(t, s, u, su.parameters)).T)
    recorded = np.ravel(y["required_friction"][0])
    tau = _continuous_point(st, s, u, su.parameters, t)[0]
    x = s[:held.state_layout.size]
    sym = {name: ca.SX.sym(name, n) for name, n in (("t", 1), ("x", x.size), ("tau", tau.size),
                                                    ("u", u.size), ("P", su.parameters.size))}
    sensors = ca.Function("sensors", list(sym.values()), [held.rate(*sym.values())[1]])(t, x, tau, u, su.parameters)
    z = ca.SX.sym("z", held.sensor_layout.size)
    traction = ca.Function("traction", [sym["t"], sym["x"], z, sym["tau"], sym["P"]],
                           list(held.traction(sym["t"], sym["x"], z, sym["tau"], sym["P"])))
    mu, residual = (np.array(v).ravel() for v in traction(t, x, sensors, tau, su.parameters))
    weight = 9.81 * sum(value for rob, r in zip(su.team.robots, su.scenario.plant.robots)
                        for name, value in zip(rob.standard_names, r.true_parameters) if name.endswith(".m"))
    assert np.all(np.isfinite(recorded)) and np.all(recorded > 0)
    assert relative_error(recorded, mu) < 1e-8
    assert np.abs(residual).max() < 1e-9 * weight
    # the torques matter: others ask for other traction, and their motion is not the law's
    other = np.array(traction(t, x, sensors, tau * 0.9, su.parameters)[0]).ravel()
    assert relative_error(other, mu) > 1e-4


def test_held_loop_records_the_traction_under_the_torques_held(tmp_path):
    """A held loop's record k holds the traction at x_k under τ_{k−1}, the torques its sensors
    there saw (τ_0's at t = 0): recomputed from the records by the compiled sensors and
    traction, and summary.json's required_wheel_friction is each robot's largest record."""
    sc = load_scenario(paper_with_efforts(tmp_path, 5.0, 40.0, duration=0.2))
    su = setup(sc)
    result = simulate(su)
    held, st = su.held, su.structure
    sensors, traction = Kernel(held.compiled["held_sensors"]), Kernel(held.compiled["held_traction"])
    lay, m = st.state_layout, st.m
    states = np.array([np.concatenate([np.ravel(result.states[b][k]) for b in held.state_layout.blocks])
                       for k in range(result.t.size)])
    tau = np.array([np.concatenate([np.ravel(v) for v in result.outputs["tau"][k]]) for k in range(result.t.size)])
    recorded = np.array(result.outputs["required_friction"])
    u = np.atleast_2d(sc.plant.object_true.at(np.array([0.0])))[0]
    compared = 0
    for k in (1, 2, 57, result.t.size - 1):
        z = sensors(states[k], result.t[k], tau[k - 1], u, su.parameters)
        mu, residual = traction(result.t[k], states[k], z, tau[k - 1], su.parameters)
        lifts = np.isinf(mu)                   # a wheel its statics unload: μ = ∞, recorded as such
        assert np.array_equal(np.isinf(recorded[k]), lifts), k
        assert not (~lifts).any() or relative_error(recorded[k][~lifts], mu[~lifts]) < 1e-9, k
        compared += int((~lifts).sum())
        assert np.abs(residual).max() < 1e-8
    assert compared >= 6
    largest = recorded.max(axis=0)
    assert result.metrics["required_wheel_friction"] == [None if np.isinf(v) else pytest.approx(v, rel=1e-15)
                                                         for v in largest]
    assert len(result.metrics["required_wheel_friction"]) == m


def test_a_run_that_needs_more_friction_than_the_tyres_give_says_so(tmp_path, capsys):
    """The paper scenario needs μ ≈ 9 at its start (MODEL §10): at the scenario's μ = 1000 the
    summary says nothing; at μ = 1 one line names each robot's need; summary.json has both."""
    quiet = write_scenario(tmp_path, scenario_text(("duration = 10.0", "duration = 0.5"),
                                                   ("window = [5.0, 10.0]", "window = [0.25, 0.5]")), "ample")
    tight = write_scenario(tmp_path, scenario_text(("duration = 10.0", "duration = 0.5"),
                                                   ("window = [5.0, 10.0]", "window = [0.25, 0.5]"),
                                                   ("wheel_friction = 1000.0", "wheel_friction = 1.0")), "tight")
    for path, mu in ((quiet, 1000.0), (tight, 1.0)):
        status, out, err = run_cli(capsys, "run", str(path), "--no-figures", "--out", str(tmp_path / path.stem))
        assert status == 0, err
        summary = json.loads((tmp_path / path.stem / "summary.json").read_text())
        need = summary["required_wheel_friction"]
        assert summary["wheel_friction"] == mu and len(need) == 2 and min(need) > 1.0
        lines = [line for line in out.splitlines() if "more traction than" in line]
        if mu > max(need):
            assert lines == []
        else:
            assert len(lines) == 1 and "μ = 1 " in lines[0]
            assert all(f"robot {i + 1} μ {v:.3g}" in lines[0] for i, v in enumerate(need))


def test_a_wheel_that_would_lift_is_reported_not_taken_for_divergence():
    """μ = ∞ (a wheel the statics unload) in the required friction is a record like any other;
    ∞ or NaN anywhere else, and NaN there, stop the run as non-finite."""
    su = setup(load_scenario("paper"), compile=False)
    monitor = run_monitor(su)
    lay = su.structure.output_layout
    states = np.tile(su.initial_state, (1, 3, 1))
    outputs = np.zeros((1, 3, lay.size))
    outputs[..., lay.slice("cond_J_e")] = 1.0
    outputs[0, 1, lay.slice("required_friction")] = np.inf
    assert monitor.first_problems(states, outputs) == [None]
    for column, value in ((lay.slice("required_friction").start, np.nan), (lay.slice("kappa").start, np.inf)):
        bad = outputs.copy()
        bad[0, 2, column] = value
        (problem,) = monitor.first_problems(states, bad)
        assert problem is not None and problem[0] == 2 and "non-finite" in problem[1]
