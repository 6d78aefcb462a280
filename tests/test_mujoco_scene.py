"""The MJCF scene against the symbolic model: frames, one robot's dynamics (M¹, C¹, G¹, B¹,
the disturbance mapping), the grasp wrench read-out."""
import mujoco
import numpy as np
import pytest

from conftest import random_inertials, random_q
from coopctl.inertial import parse_inertial
from coopctl.mujoco.closed_loop import sensor_map
from coopctl.mujoco.from_scenario import robot_inertials, scenario_plant, scenario_scene
from coopctl.mujoco.mjcf import RobotSpec, scene_mjcf
from coopctl.mujoco.plant import Disturbances, MujocoPlant, internal_force_reading
from coopctl.scenario import load_scenario
from mujoco_support import rigid_solution


@pytest.fixture(scope="module")
def paper_scenario():
    return load_scenario("paper")


def test_scene_is_deterministic_and_lists_what_mujoco_needed_changed(paper_scenario):
    scene = scenario_scene(paper_scenario)
    assert scene.xml == scenario_scene(paper_scenario).xml
    # the paper's wheels are massless without spin inertia, link 2 is slender (I_xx = 0)
    changed = {c.split(":")[0] for c in scene.changes}
    assert changed == {f"robot[{i}].{what}" for i in range(2)
                       for what in ("wheel.mass", "wheel.inertia", "link2.inertia")}
    for change in scene.changes:
        assert change in scene.xml             # and the file says so
    model = mujoco.MjModel.from_xml_string(scene.xml)
    assert model.nu == 8 and model.neq == 4


def test_initial_configuration_closes_the_grasps(paper_scenario):
    """qpos0 is the scenario's closure: at the written configuration every grasp row is at
    rest (connect points coincide, the yaw tendon has its rest length)."""
    model = mujoco.MjModel.from_xml_string(scenario_scene(paper_scenario).xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    equality = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert equality.sum() == 8
    assert np.abs(data.efc_pos[equality]).max() < 1e-12


def test_frames_agree_with_the_model(paper):
    """At random configurations MuJoCo's gripper site is the model's fk and link 2's axis
    has the model's gripper yaw β_e = θ + θ1."""
    rng = np.random.default_rng(7)
    spec = RobotSpec(geometry=paper.geometry, inertials=robot_inertials(paper, paper.physical_defaults()),
                     q0=[0, 0, 0, 0, 1.5 * np.pi])
    plant = MujocoPlant(scene_mjcf([spec]), 0.001)
    tip = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_SITE, "r0_tip")
    link2 = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "r0_link2")
    for _ in range(50):
        q = random_q(paper, rng)
        plant.reset(q)
        fk = paper.fk(q)
        assert np.allclose(plant.data.site_xpos[tip] - [0, 0, -1e-6], fk[:3], atol=1e-12)
        x_axis = plant.data.xmat[link2].reshape(3, 3)[:, 0]
        assert abs(np.sin(np.arctan2(x_axis[1], x_axis[0]) - fk[3])) < 1e-9
        assert np.allclose(plant.read().q, q[None], atol=1e-12)


def zeta_ddot_from_qacc(plant: MujocoPlant, q: np.ndarray, qacc: np.ndarray) -> np.ndarray:
    """[v̇, ω̇, θ̈1, θ̈2] of a level unicycle platform: v̇ = cos θ ẍ + sin θ ÿ (the lateral
    velocity is zero), ω̇ the body-z angular acceleration."""
    i = plant._qvel_index[0]
    c, s = np.cos(q[2]), np.sin(q[2])
    return np.array([c * qacc[i[0]] + s * qacc[i[1]], qacc[i[5]], qacc[i[6]], qacc[i[7]]])


def test_single_robot_response_to_torques_is_the_models(paper):
    """One robot without grasp at random states, inertials, torques and disturbances:
    MuJoCo's rigid constraint solution (its M, bias forces, contact Jacobians) gives the
    model's ζ̈ = M¹⁻¹(B¹τ − C¹ζ̇ − G¹ − H̄ᵀd)."""
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 12:
        inertials = {body: parse_inertial(table, None, body)
                     for body, table in random_inertials(rng).items()}
        p = paper.physical_from_inertials({b: {"mass": i.mass, "com": list(i.com), "inertia": [list(r) for r in i.inertia]}
                                           for b, i in inertials.items()})
        q = random_q(paper, rng)
        spec = RobotSpec(geometry=paper.geometry, inertials=inertials, q0=q)
        scene = scene_mjcf([spec])
        if scene.changes:                 # the model must see exactly MuJoCo's inertials
            continue
        d = rng.normal(size=5)
        plant = MujocoPlant(scene, 0.001, disturbances=Disturbances(d[None], np.zeros((1, 5)),
                                                                      np.ones(1), np.zeros(1)))
        zeta_dot = rng.normal(size=4)
        tau = rng.normal(scale=5.0, size=4)
        plant.reset(q, zeta_dot=zeta_dot[None])
        plant.data.ctrl[:] = tau
        plant.apply_disturbances(0.0)
        qacc, _ = rigid_solution(plant)
        model = np.linalg.solve(paper.M1(q, p), paper.B1(q) @ tau - paper.C1(q, zeta_dot, p) @ zeta_dot
                                - paper.G1(q, p) - paper.H_bar(q).T @ d)
        mujoco_zeta_ddot = zeta_ddot_from_qacc(plant, q, qacc)
        assert np.allclose(mujoco_zeta_ddot, model, rtol=1e-6, atol=1e-6 * np.abs(model).max())
        checked += 1


def test_grasp_wrench_readout_is_the_constraint_force_on_the_robots(paper_scenario):
    """F_e read from the grasp rows, applied at the tip through MuJoCo's own site Jacobian
    (force) and link 2's angular Jacobian about the vertical (τ_β), is the generalized force
    the grasp rows exert on each robot's dofs; λ_I from the plant is −(WᵀW)⁻¹WᵀF_e."""
    S0 = sensor_map(paper_scenario)
    plant = scenario_plant(paper_scenario, None, S0)
    rng = np.random.default_rng(3)
    mdl, d = plant.model, plant.data
    for k in range(60):
        plant.step(rng.normal(scale=20.0, size=(2, 4)))
        if k % 20 != 19:
            continue
        # the forces of the last substep were computed with the positions before it: redo them
        # at the current state, then read
        mujoco.mj_forward(mdl, d)
        F_e = plant.read().F_e.copy()
        J = np.asarray(d.efc_J).reshape(d.nefc, mdl.nv)[:8]
        generalized = J.T @ d.efc_force[:8]
        for i in range(2):
            jacp, jacr = np.zeros((3, mdl.nv)), np.zeros((3, mdl.nv))
            site = mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_SITE, f"r{i}_tip")
            mujoco.mj_jacSite(mdl, d, jacp, jacr, site)
            dofs = np.flatnonzero(mdl.dof_bodyid > 0)
            robot = [j for j in dofs if mdl.body_rootid[mdl.dof_bodyid[j]]
                     == mdl.body_rootid[mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_BODY, f"r{i}_platform")]]
            # what F_e leaves out by design: the yaw tendon's moment about horizontal axes,
            # non-zero only while the platform tilts (by micro-radians here)
            A, B = (d.site_xpos[mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_SITE, n)]
                    for n in (f"r{i}_yaw", f"object_yaw{i}"))
            pull = d.efc_force[4 * i + 3] * (A - B) / np.linalg.norm(A - B)
            horizontal = np.cross(A - d.site_xpos[site], pull)[:2]
            expected = (jacp[:, robot].T @ F_e[i, :3] + jacr[2, robot] * F_e[i, 3]
                        + jacr[:2, robot].T @ horizontal)
            assert np.abs(horizontal).max() < 1e-4 * np.abs(F_e[i]).max()
            assert np.allclose(generalized[robot], expected, atol=1e-8 * max(1.0, np.abs(expected).max()))
        W = paper_scenario.robot.object.W(plant.read().x_o, np.array([0.5, 0.5]))
        assert np.allclose(plant.read().lambda_I, internal_force_reading(F_e, W), atol=1e-9)
