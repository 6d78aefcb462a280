"""The grasped scene against the coupled model: the model run's torques applied open loop,
and MuJoCo's rigid constraint solution at the model run's states (the paper's team, a team
of different robots, three robots)."""
import numpy as np
import pytest

from coopctl.mujoco.from_scenario import scenario_plant
from coopctl.mujoco.plant import RESET_PENETRATION
from coopctl.scenario import load_scenario
from coopctl.setup import setup
from coopctl.simulate import simulate
from mujoco_support import rigid_solution, three_robot_scenario

# Inertials MuJoCo accepts in place of the robot files' zero masses and moments (wheels of
# 1 g with a spin inertia of 1e-4, link 2 with an I_xx of 1e-4): with these the model and the
# scene carry exactly the same bodies.
ADMISSIBLE = {
    "wheel": {"mass": 0.001, "com": [0, 0, 0], "inertia": [[6, 0, 0], [0, 1e-4, 0], [0, 0, 6]]},
    "link2": {"mass": 1.0, "com": [0.3, 0, 0], "inertia": [[1e-4, 0, 0], [0, 1, 0], [0, 0, 1]]},
}


@pytest.fixture(scope="module")
def paper_run():
    prepared = setup(load_scenario("paper", {"duration": 0.5, "metrics": {"window": [0.0, 0.5]}}))
    return prepared, simulate(prepared)


def test_open_loop_torques_reproduce_the_model_run(paper_run):
    """The model run's torques, held over each step, drive MuJoCo's scene (disturbances and
    object as in the scenario) along the model's q and x_o for 0.5 s, to the contact and grasp
    compliance."""
    prepared, res = paper_run
    assert res.completed
    plant = scenario_plant(prepared)
    tau = res.outputs["tau"]                         # (steps, 4, m)
    worst_q = worst_x = 0.0
    for k in range(len(res.t) - 1):
        plant.step(tau[k].T)
        meas = plant.read()
        worst_q = max(worst_q, np.abs(meas.q - res.states["q"][k + 1].T).max())
        worst_x = max(worst_x, np.abs(meas.x_o - res.states["x_o"][k + 1]).max())
    assert plant.unstable is None
    assert worst_q <= 4e-3 and worst_x <= 4e-3, (worst_q, worst_x)
    # and it is a real test: without the torques the chain collapses far beyond that
    plant = scenario_plant(prepared)
    for k in range(len(res.t) - 1):
        plant.step(np.zeros((2, 4)))
    assert np.abs(plant.read().x_o - res.states["x_o"][-1]).max() > 100 * 4e-3


def _team(name: str, folder):
    overrides = {"duration": 0.3, "metrics": {"window": [0.0, 0.3]}, "true_inertials": ADMISSIBLE}
    if name == "three robots":
        return load_scenario(three_robot_scenario(folder), overrides)
    return load_scenario(name, overrides)


@pytest.mark.parametrize("team", ["paper", "mixed_team", "three robots"])
def test_rigid_constraint_solution_is_the_models(team, tmp_path):
    """At states of a model run, MuJoCo's rigid solution with the run's torques has the model's
    object acceleration ẍ_o and internal force λ_I (the wrist sensors' reading of the grasp
    rows' forces), when both carry the same inertials."""
    prepared = setup(_team(team, tmp_path))
    sc = prepared.scenario
    res = simulate(prepared)
    assert res.completed, res.message
    plant = scenario_plant(prepared)
    assert plant.scene.changes == ()
    d = plant.data
    rows = 4 * sc.m
    for k in (0, 37, 150, 299):
        q = res.states["q"][k].T
        # the reset presses the platforms into the ground by RESET_PENETRATION (contacts at
        # zero distance are inactive): the object goes down with them, so the chain closes
        x_o = res.states["x_o"][k] - [0, 0, RESET_PENETRATION, 0]
        plant.reset(q, x_o, res.states["xdot_o"][k], res.outputs["zeta_dot"][k].T)
        d.ctrl[:] = res.outputs["tau"][k].T.ravel()
        plant.apply_disturbances(res.t[k])
        plant.set_object_inertials(*sc.object_true.at(res.t[k]))
        qacc, forces = rigid_solution(plant)
        xddot_o = qacc[plant._object_v]
        # the grasp rows' rigid forces in place of MuJoCo's soft ones, read like a sensor
        d.efc_force[:rows] = forces[:rows]
        lambda_I = plant.read().lambda_I
        model_xddot, model_lambda = res.outputs["xddot_o"][k], res.outputs["lambda_I"][k]
        # to 1e-5: the contacts sit RESET_PENETRATION = 1 µm deep, which moves their points
        assert np.allclose(xddot_o, model_xddot, rtol=0, atol=1e-5 * max(1.0, np.abs(model_xddot).max()))
        # λ_I = λ_I⁰ + U_b is a small difference of large generalized forces (they nearly
        # cancel in the robots' equations): compare it on the scale of the inputs U = B¹τ
        U = max(np.abs(rob.B1(q_i) @ t_i).max()
                for rob, q_i, t_i in zip(prepared.team.robots, q, res.outputs["tau"][k].T))
        assert np.allclose(lambda_I, model_lambda, rtol=0, atol=1e-5 * U), U
