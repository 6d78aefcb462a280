"""The shipped teams of real robots (tiago_pair, ur5_pair, tiago_ur5): they set up — the grasps
closed, the joints inside their ranges, the torque limits of their URDFs on the held loop —;
their sweeps perturb every standard parameter; and tiago_pair runs, is recorded and plotted."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import PROJECT, run_module
from coopctl.dynamics.closure import closure_residual
from coopctl.model.robot import JOINT_PARAMETERS
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.studies.sweep import PlantSpec, perturbed_plant

SHIPPED = PROJECT / "coopctl" / "scenario" / "shipped"
REAL_TEAMS = ("tiago_pair", "ur5_pair", "tiago_ur5")


@pytest.fixture(scope="module", params=REAL_TEAMS)
def prepared(request):
    return setup(load_scenario(SHIPPED / f"{request.param}.toml"), compile=False)


def test_real_team_sets_up_on_the_held_loop(prepared):
    """spatial6, every gripper at its grasp to 1e-9, every joint strictly inside its URDF range,
    the held loop (the URDFs' efforts are finite) and the nominal model 30 % off the plant's."""
    sc, team = prepared.scenario, prepared.team
    assert sc.controller.task == "spatial6" and prepared.held is not None
    residual = closure_residual(team.robots, prepared.q0, sc.plant.x_o0, [r.grasp for r in sc.controller.robots],
                                sc.controller.task_space)
    assert residual < 1e-9
    for rob, q in zip(team.robots, prepared.q0):
        lower, upper = rob.joint_limits()
        assert np.all(q[3:] > lower) and np.all(q[3:] < upper), rob.name
        assert np.isfinite(rob.limits.effort[2:]).all()
    for rob, controlled, plant in zip(team.robots, sc.controller.robots, sc.plant.robots):
        masses = [i for i, n in enumerate(rob.standard_names) if n.endswith(".m") and plant.true_parameters[i] > 0]
        ratios = np.asarray(controlled.nominal_parameters)[masses] / np.asarray(plant.true_parameters)[masses]
        assert sorted(set(np.round(ratios, 3))) == [0.7, 1.3], rob.name


def test_sweep_draws_perturb_every_standard_parameter_of_a_urdf_robot():
    """A sweep's plant of TIAGo: every body's inertial parameters and every joint's armature and
    friction moved, each by no more than the spread (an inertia entry scales with its body's
    factors, so the bound is on the factor products of mass, centre and inertia)."""
    prepared = setup(load_scenario(SHIPPED / "tiago_pair.toml"), compile=False)
    rob = prepared.team.robots[0]
    spread = 0.3
    plant = perturbed_plant(prepared, PlantSpec((), spread, seed=3, draw=0))
    before, after = prepared.scenario.plant.robots[0].true_parameters, plant.plant.robots[0].true_parameters
    names = rob.standard_names
    joint = [i for i, n in enumerate(names) if n.rpartition(".")[2] in JOINT_PARAMETERS]
    assert joint and all(after[i] != before[i] and abs(after[i] / before[i] - 1) <= spread for i in joint
                         if before[i] != 0)
    masses = [i for i, n in enumerate(names) if n.endswith(".m")]
    assert all(abs(after[i] / before[i] - 1) <= spread for i in masses) and np.all(after[masses] != before[masses])
    obj_before, obj_after = prepared.scenario.plant.object_true.values[0], plant.plant.object_true.values[0]
    assert len(obj_after) == 7 and obj_after[0] != obj_before[0]
    inertia_factor = np.array(obj_after[1:])[np.array(obj_before[1:]) != 0] / np.array(obj_before[1:])[
        np.array(obj_before[1:]) != 0]
    assert np.allclose(inertia_factor, inertia_factor[0])      # the tensor scaled as one


def test_tiago_pair_runs_records_and_plots(tmp_path):
    """A short tiago_pair run on the held loop (compiled once here): completed, its torques within
    the URDF's efforts, saturation per actuator in summary.json, the figures named by the joints."""
    out = tmp_path / "tiago"
    done = run_module("coopctl", "run", "tiago_pair", "--duration", "0.3", "--no-figures", "--out", str(out))
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    metrics = summary.get("metrics", summary)
    assert summary["completed"] and np.shape(metrics["saturation_fraction"]) == (2, 10)
    assert metrics["max_closure_residual"] < 1e-8
    data = np.load(out / "trajectory.npz")
    effort = load_scenario(SHIPPED / "tiago_pair.toml")
    rob_effort = setup(effort, compile=False).team.robots[0].limits.effort
    assert np.all(np.abs(data["tau"]) <= rob_effort + 1e-12)
    assert list(data["q_names"][0][3:5]) == ["torso_lift_joint", "arm_1_joint"]
    plotted = run_module("coopctl", "plot", str(out))
    assert plotted.returncode == 0, plotted.stderr
    assert (out / "fig4_joint_torques_robot1.png").stat().st_size > 10_000


def test_c_export_of_a_team_of_mixed_sizes_is_refused(tmp_path):
    """The C API's per-robot arrays are rows of one width: tiago_ur5 (11 and 9 coordinates) is
    refused naming both robots' sizes, before anything is written."""
    out = tmp_path / "c"
    done = run_module("coopctl", "export-controller", "tiago_ur5", "--out", str(out))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "tiago (11, 10), ur5_base (9, 8)" in done.stderr and not out.exists()
