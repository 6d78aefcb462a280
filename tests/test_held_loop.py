"""The held loop (torque limits): the torque-driven model plant against the continuous loop's
own plant at the continuous law's torques; the loop against the continuous loop when nothing
saturates; saturation applied, recorded and summarised; the refusal of a force gain the
sampled loop cannot follow."""
from __future__ import annotations

import json
import re

import casadi as ca
import numpy as np
import pytest

from conftest import PROJECT, relative_error, run_module, scenario_text, write_scenario
from coopctl.model_format.errors import InputError
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.held_loop import held_plant
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate

TIAGO_PAIR = PROJECT / "coopctl" / "scenario" / "shipped" / "tiago_pair.toml"
PAPER_EFFORT = "effort = [{0}, {0}, {1}, {1}]\n"


def paper_with_efforts(folder, wheel: float, arm: float, K_f: float = 0.5, duration: float = 1.0):
    """The paper scenario with torque limits on both robots (which makes it a held loop), K_f
    inside the sampled force loop's range, a short run."""
    effort = PAPER_EFFORT.format(wheel, arm)
    text = scenario_text(("K_f = 5000.0", f"K_f = {K_f!r}"), ("duration = 10.0", f"duration = {duration!r}"),
                         ("window = [5.0, 10.0]", f"window = [{duration / 2!r}, {duration!r}]"))
    text = re.sub(r"(?m)^(heading = .*\n)", lambda match: match.group(1) + effort, text)
    assert text.count("effort = ") == 2
    return write_scenario(folder, text, "limited")


def _continuous_point(structure, s, u, P, t=0.37):
    """The continuous loop's torques, ẍ_o, λ_I (and the redundant robots' ν̇) at a state."""
    y = structure.output_layout.unpack(np.array(structure.outputs_function(t, s, u, P)).T)
    rates = structure.state_layout.unpack(np.array(structure.rhs_state(t, s, u, P)).T)
    tau = np.concatenate([np.ravel(v) for v in y["tau"][0]])
    nu_dot = rates.get("zeta_dot")
    return tau, y["xddot_o"][0], y["lambda_I"][0], None if nu_dot is None else np.concatenate(
        [np.ravel(v) for v in nu_dot[0]])


@pytest.mark.parametrize("scenario", ["paper", "tiago_pair"])
def test_torque_driven_plant_is_the_continuous_loops_plant(tmp_path, scenario):
    """At a state with velocities, the torque-driven plant under the continuous law's torques
    gives the continuous loop's ẍ_o, its λ_I (the exactly closed force loop's) and a redundant
    robot's ν̇, to round-off: the plant driven by τ and the plant the law's U drives are one
    model (paper (10), MODEL §11). Symbolic functions, evaluated without compiling."""
    if scenario == "paper":
        path = paper_with_efforts(tmp_path, 1e6, 1e6)
    else:
        path = TIAGO_PAIR
    su = setup(load_scenario(path), compile=False)
    st, held = su.structure, held_plant(su.structure)
    rng = np.random.default_rng(11)
    s = su.initial_state.copy()
    lay = st.state_layout
    s[lay.slice("xdot_o")] = rng.normal(scale=0.2, size=st.task.size)
    if "zeta_dot" in lay.blocks:
        for i, redundant in enumerate(st.redundant):
            if redundant:
                # ν consistent with the object's twist plus a null-space part: ζ̇ = L ẋ_o + N w
                s[lay.robot_slice("zeta_dot", i)] = st.initial_rates(s[lay.slice("x_o")], s[lay.slice("xdot_o")],
                                                                     [s[lay.robot_slice("q", j)] for j in range(st.m)])[i]
    s[lay.slice("theta_hat")] *= 1 + 0.2 * rng.uniform(-1, 1, lay.slice("theta_hat").stop - lay.slice("theta_hat").start)
    u = np.atleast_2d(su.scenario.plant.object_true.at(np.array([0.0])))[0]
    tau, xddot_o, lambda_I, nu_dot = _continuous_point(st, s, u, su.parameters)
    x = s[:held.state_layout.size]
    sym = {name: ca.SX.sym(name, n) for name, n in (("t", 1), ("x", x.size), ("tau", tau.size),
                                                    ("u", u.size), ("P", su.parameters.size))}
    rate = ca.Function("rate", list(sym.values()), list(held.rate(*sym.values())))
    x_dot, sensors = (np.array(v).ravel() for v in rate(0.37, x, tau, u, su.parameters))
    z, xl = held.sensor_layout, held.state_layout
    assert relative_error(x_dot[xl.slice("xdot_o")], xddot_o) < 1e-9
    assert relative_error(sensors[z.slice("xddot_o")], xddot_o) < 1e-9
    assert relative_error(sensors[z.slice("lambda_I")], lambda_I) < 1e-8
    if nu_dot is not None:
        assert relative_error(x_dot[xl.slice("zeta_dot")], nu_dot) < 1e-8
    # and it is driven by τ: other torques, another motion
    x_dot_other, _ = (np.array(v).ravel() for v in rate(0.37, x, tau * 0.9, u, su.parameters))
    assert relative_error(x_dot_other[xl.slice("xdot_o")], xddot_o) > 1e-4


def test_held_loop_follows_the_continuous_loop_when_nothing_saturates(tmp_path):
    """With limits no torque reaches, the sampled loop (torques held over dt) stays within the
    zero-order hold's O(dt) of the continuous loop over a second of the paper scenario, and
    records no saturation."""
    held = simulate(load_scenario(paper_with_efforts(tmp_path, 1e6, 1e6)))
    text = scenario_text(("K_f = 5000.0", "K_f = 0.5"), ("duration = 10.0", "duration = 1.0"),
                         ("window = [5.0, 10.0]", "window = [0.5, 1.0]"))
    continuous = simulate(load_scenario(write_scenario(tmp_path, text, "free")))
    assert held.completed and continuous.completed
    assert held.plant.get("sampling") == "held" and "sampling" not in continuous.plant
    gap = np.abs(held.states["x_o"] - continuous.states["x_o"]).max()
    assert gap < 2e-3, gap
    assert gap > 0                                    # it is another loop, not the same one
    # the sampled force loop converges by the factor K_f = 0.5 a period from its first guess
    # (λ_I = λ_Id), then lags the exactly closed loop by about the change of λ_I⁰ + F over a period
    late = held.t >= 0.5
    assert np.abs(held.outputs["lambda_I"][late] - continuous.outputs["lambda_I"][late]).max() < 1.0
    assert held.metrics["max_saturation_fraction"] == 0.0
    assert np.array_equal(held.outputs["tau"], held.outputs["tau_command"])


def test_saturation_is_applied_recorded_and_summarised(tmp_path):
    """Limits below what the paper's motion asks: every applied torque within its limit, equal
    to the command clipped, the saturated flag where the command exceeds it, and the fraction
    of steps per actuator in summary.json."""
    out = tmp_path / "out"
    path = paper_with_efforts(tmp_path, 3.0, 30.0)
    done = run_module("coopctl", "run", str(path), "--out", str(out), "--no-figures")
    assert done.returncode == 0, done.stderr
    data = np.load(out / "trajectory.npz")
    tau, command, saturated = data["tau"], data["tau_command"], data["saturated"]
    effort = np.array([3.0, 3.0, 30.0, 30.0])
    assert np.all(np.abs(tau) <= effort + 1e-12)
    assert np.array_equal(tau, np.clip(command, -effort, effort))
    assert np.array_equal(saturated > 0.5, np.abs(command) > effort)
    summary = json.loads((out / "summary.json").read_text())
    metrics = summary.get("metrics", summary)
    fractions = np.array(metrics["saturation_fraction"])
    assert fractions.shape == (2, 4)
    assert 0 < metrics["max_saturation_fraction"] == fractions.max() <= 1
    # every step counts (the records kept are every step here), the last record's command included
    assert np.allclose(fractions, (saturated > 0.5).mean(axis=0), atol=1.5 / len(saturated))


def test_unlimited_run_reports_no_saturation(tmp_path):
    """The paper scenario (no limits: the continuous loop) has the summary key too, 0."""
    text = scenario_text(("duration = 10.0", "duration = 0.2"), ("window = [5.0, 10.0]", "window = [0.1, 0.2]"))
    result = simulate(load_scenario(write_scenario(tmp_path, text, "short")))
    assert result.metrics["max_saturation_fraction"] == 0.0


def test_paper_force_law_with_a_gain_the_sampled_loop_cannot_follow_is_refused(tmp_path):
    """K_f ≥ 1 with torque limits: e_I ← λ_I⁰ + F − K_f e_I diverges; refused naming
    controller.K_f, before anything is compiled."""
    path = paper_with_efforts(tmp_path, 3.0, 30.0, K_f=5000.0)
    with pytest.raises(InputError) as error:
        setup(load_scenario(path), compile=False)
    assert "controller.K_f" in str(error.value) and "eigenvalue" in str(error.value)
    done = run_module("coopctl", "check", str(path))
    assert done.returncode == 2 and "controller.K_f" in done.stderr and "Traceback" not in done.stderr


def test_held_loop_sweep_is_byte_identical_for_any_number_of_threads(tmp_path):
    """Groups of held-loop runs (torque limits that saturate) shared out to 1 and 2 threads, and
    to 2 threads again, give the same sweep table byte for byte."""
    from coopctl.studies.sweep import perturbed_scenarios, run_batch, sweep_table
    base = setup(load_scenario(paper_with_efforts(tmp_path, 3.0, 30.0, duration=0.3)))
    plants = perturbed_scenarios(base, 5, 0.3, seed=7)
    tables = [sweep_table(run_batch(base, plants, threads, group=2)) for threads in (1, 2, 2)]
    assert tables[0] == tables[1] == tables[2]
    assert len(tables[0].splitlines()) == 6 and tables[0].count(",1,") == 5     # all five completed
