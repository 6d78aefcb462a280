"""Properties of URDF robots' models (MODEL §9) beyond the Pinocchio oracle: the paper robot
through the URDF path gives the two-link path's kernels; Ṁ¹ − 2C¹ is skew (Ṁ¹ by finite
differences along the motion); the base parameters are minimal (the rank of the stacked
regressors); the manifest records what the URDF says; a changed URDF makes a model stale."""
from __future__ import annotations

import hashlib
import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from conftest import PROJECT, ROBOTS, derivative, generate, random_parameters, random_q, relative_error, run_module
from coopctl.model.robot import load_robot
from test_urdf_oracle import example_robot

URDF_ROBOTS = ("tiago", "ur5_base", "so101_base")
PAPER_AS_URDF = """name = "paper_urdf"
description = "the paper robot from its URDF export"
[urdf]
file = "paper.urdf"
base = "platform"
left_wheel = "wheel_left_joint"
right_wheel = "wheel_right_joint"
gripper = "gripper"
"""


@pytest.fixture(scope="module")
def paper_urdf_model(tmp_path_factory):
    """The paper robot written as URDF and generated through the URDF path."""
    folder = tmp_path_factory.mktemp("paper_urdf")
    result = run_module("modelgen", "urdf", str(ROBOTS / "paper.toml"), "--out", str(folder / "paper.urdf"))
    assert result.returncode == 0, result.stderr
    (folder / "paper_urdf.toml").write_text(PAPER_AS_URDF)
    result = generate(folder / "paper_urdf.toml", folder / "model")
    assert result.returncode == 0, result.stderr
    return folder


def tree_parameters(tree, paper, p: np.ndarray) -> np.ndarray:
    """The paper robot's standard parameters as the URDF model names them (both wheels
    the paper's wheel, mass centre on the axle; no damping)."""
    values = dict(zip(paper.standard_names, p))
    out = []
    for name in tree.standard_names:
        body, param = name.split(".")
        if body.startswith("wheel_") and body.endswith("_joint") or param in ("fv", "Ia"):
            out.append(0.0)
        elif body.startswith("wheel_"):
            out.append(values.get(f"wheel.{param}", 0.0))
        else:
            out.append(values[name])
    return np.array(out)


def test_the_paper_robot_through_the_urdf_path_has_the_same_kernels(paper, paper_urdf_model):
    """Every kernel of the paper robot, derived from its URDF export by the URDF path, equals
    the two-link path's at 100 states with random inertials, no damping and no armature (the
    4-D pose too: β_e to 2π)."""
    tree = load_robot(paper_urdf_model / "model")
    assert tree.coordinates == paper.coordinates
    # the same 14 base parameters, the damping of its four joints and the armature of θ_1
    # (θ_2's adds to link 2's moment about its own axis, a combination already there)
    assert len(tree.base_names) == len(paper.base_names) + 4 + 1
    assert "beta.theta_1.Ia" in tree.base_names and "beta.theta_2.Ia" not in tree.base_names
    rng = np.random.default_rng(161)
    for _ in range(100):
        q, p = random_q(paper, rng), random_parameters(paper, rng)
        pt = tree_parameters(tree, paper, p)
        qdot, zd, zr, zrr = rng.normal(size=5), *rng.normal(size=(3, 4))
        for name, args in (("M", (q, p)), ("C", (q, qdot, p)), ("G", (q, p)), ("kinetic_energy", (q, qdot, p)),
                           ("potential_energy", (q, p)), ("M1", (q, p)), ("C1", (q, zd, p)), ("G1", (q, p))):
            targs = tuple(pt if a is p else a for a in args)
            assert relative_error(getattr(tree, name)(*targs), getattr(paper, name)(*args)) < 1e-12, name
        for name, args in (("A", (q,)), ("B", (q,)), ("H_bar", (q,)), ("H_bar_dot", (q, zd)), ("B1", (q,)),
                           ("J_e", (q,)), ("J_e_dot", (q, zd)), ("gripper_pose", (q,)),
                           ("gripper_jacobian", (q,)), ("gripper_jacobian_dot", (q, zd))):
            assert relative_error(getattr(tree, name)(*args), getattr(paper, name)(*args)) < 1e-12, name
        fk_tree, fk_paper = tree.fk(q), paper.fk(q)
        assert relative_error(fk_tree[:3], fk_paper[:3]) < 1e-12
        assert abs(np.angle(np.exp(1j * (fk_tree[3] - fk_paper[3])))) < 1e-12
        assert relative_error(tree.Y_standard(q, zd, zr, zrr) @ pt, paper.Y_standard(q, zd, zr, zrr) @ p) < 1e-12
        assert relative_error(tree.Y(q, zd, zr, zrr) @ tree.to_base(pt), paper.Y(q, zd, zr, zrr) @ paper.to_base(p)) < 1e-12


def _urdf_state(rob, rng) -> np.ndarray:
    """A random q: joints within their limits (and [−π, π])."""
    joints = rob.manifest["tree"]["joints"]
    angles = [rng.uniform(max(-np.pi, -np.inf if j["lower"] is None else j["lower"]),
                          min(np.pi, np.inf if j["upper"] is None else j["upper"]))
              for j in (joints[name] for name in rob.coordinates[3:])]
    return np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi, 1), angles])


@pytest.mark.parametrize("name", URDF_ROBOTS)
def test_reduced_coriolis_is_skew_with_the_inertia_rate(name):
    """Ṁ¹ − 2C¹ skew-symmetric at 100 states, Ṁ¹ by Richardson differences along q̇ = H̄ζ̇
    (their error, ~1e-9 of the entries, sets the bound); M¹ symmetric positive definite."""
    rob = load_robot(name)
    rng = np.random.default_rng(162)
    p = rob.standard_defaults()
    for _ in range(100):
        q = _urdf_state(rob, rng)
        zeta_dot = rng.normal(size=rob.dims.quasi_velocities)
        M1 = rob.M1(q, p)
        assert np.allclose(M1, M1.T, rtol=0, atol=1e-12 * np.abs(M1).max())
        assert np.linalg.eigvalsh(M1).min() > 0
        N = derivative(lambda x: rob.M1(x, p), q, rob.H_bar(q) @ zeta_dot) - 2 * rob.C1(q, zeta_dot, p)
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(N).max())


@pytest.mark.parametrize("name", URDF_ROBOTS)
def test_the_base_parameters_are_minimal(name):
    """The base regressor stacked over 60 fresh random states has full column rank, and the
    standard one no higher rank: the base set is identifiable and nothing is left out. Rank
    to 1e-10 of the largest singular value (columns scaled to unit norm): so101.urdf writes
    its joint frames to 5 digits (rpy 1.5708), and two of its base parameters are
    identifiable only through those 1e-5 rad misalignments (singular values 4e-8 and 3e-9,
    MODEL §9); beyond the base set the standard regressor's next one is 5e-13."""
    rob = load_robot(name)
    rng = np.random.default_rng(163)
    n = rob.dims.quasi_velocities
    base, standard = [], []
    for _ in range(60):
        q, rates = _urdf_state(rob, rng), rng.normal(size=(3, n))
        base.append(rob.Y(q, *rates))
        standard.append(rob.Y_standard(q, *rates))

    def rank(stacked):
        stacked = np.vstack(stacked)
        norms = np.linalg.norm(stacked, axis=0)
        acting = norms > 1e-12 * norms.max()           # parameters that never act are zero columns
        columns = stacked[:, acting] / norms[acting]
        singular = np.linalg.svd(columns, compute_uv=False)
        return int((singular > 1e-10 * singular[0]).sum())
    assert rank(base) == rob.dims.base
    assert rank(standard) == rob.dims.base


def test_the_manifest_records_what_the_urdf_gives():
    """TIAGo's manifest: the URDF's name and hash, joint limits, efforts, damping, the wheels,
    the collision primitives, the symmetrised wheels, no 4-D pose (MODEL §9)."""
    manifest = json.loads((PROJECT / "generated" / "tiago" / "manifest.json").read_text())
    urdf = example_robot("robots/tiago_description/robots/tiago_no_hand.urdf")
    assert manifest["urdf_files"] == {"tiago_no_hand.urdf": hashlib.sha256(urdf.read_bytes()).hexdigest()}
    joints = manifest["tree"]["joints"]
    assert joints["torso_lift_joint"] == {"type": "prismatic", "lower": 0.0, "upper": 0.35, "effort": 2000.0,
                                              "velocity": 0.07, "damping": 1000.0, "friction": 0.0,
                                              "armature": 0.0}
    assert joints["arm_1_joint"]["armature"] == 0.1 and joints["arm_7_joint"]["armature"] == 0.02
    assert joints["arm_1_joint"]["effort"] == 39.0 and joints["wheel_left_joint"]["effort"] == 6.0
    assert manifest["tree"]["wheels"]["radius"] == 0.0985
    assert manifest["tree"]["locked"] == {"head_1_joint": 0.0, "head_2_joint": 0.0}
    wheel = manifest["tree"]["collisions"]["wheel_left_link"][0]
    assert (wheel["type"], wheel["radius"], wheel["length"]) == ("cylinder", 0.0985, 0.04)
    assert any("wheel_left_link: made axisymmetric" in note for note in manifest["tree"]["notes"])
    assert manifest["torques"][:2] == ["wheel_left_joint", "wheel_right_joint"]
    defaults = dict(zip(manifest["parameters"]["names"], manifest["parameters"]["defaults"]))
    assert defaults["torso_lift_joint.fv"] == 1000.0 and defaults["arm_1_joint.fv"] == 1.0
    assert defaults["arm_1_joint.Ia"] == 0.1 and defaults["torso_lift_joint.Ia"] == 0.0
    assert manifest["gripper"]["paper_pose"] is None and f"{manifest['robot']}_fk" not in manifest["functions"]


def test_a_changed_urdf_makes_the_model_stale(paper_urdf_model, tmp_path):
    """The manifest records the URDF's hash: editing the URDF makes `modelgen generate`
    regenerate, and the regenerated model has the edit."""
    folder = tmp_path / "copy"
    shutil.copytree(paper_urdf_model, folder)
    robot_file = folder / "paper_urdf.toml"
    assert "up to date" in generate(robot_file, folder / "model").stdout
    urdf = folder / "paper.urdf"
    start = urdf.read_text().index('<link name="link2">')
    text = urdf.read_text()
    urdf.write_text(text[:start] + text[start:].replace('<mass value="1.0"/>', '<mass value="2.0"/>', 1))
    result = generate(robot_file, folder / "model")
    assert result.returncode == 0 and "a URDF file it was generated from changed" in result.stdout
    defaults = dict(zip(*(json.loads((folder / "model" / "manifest.json").read_text())["parameters"][k]
                          for k in ("names", "defaults"))))
    assert defaults["link2.m"] == 2.0


BASE_URDF = """<robot name="base">
  <link name="platform"><inertial><origin xyz="-0.05 0 0.25"/><mass value="40.0"/>
    <inertia ixx="1.2" ixy="0" ixz="0.05" iyy="1.6" iyz="0" izz="2.0"/></inertial></link>
  <link name="wheel_left"><inertial><mass value="1.5"/>
    <inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.0045"/></inertial></link>
  <link name="wheel_right"><inertial><mass value="1.5"/>
    <inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.0045"/></inertial></link>
  <joint name="wheel_left_joint" type="continuous"><parent link="platform"/><child link="wheel_left"/>
    <origin xyz="0 0.3 0.1"/><axis xyz="0 1 0"/></joint>
  <joint name="wheel_right_joint" type="continuous"><parent link="platform"/><child link="wheel_right"/>
    <origin xyz="0 -0.3 0.1"/><axis xyz="0 1 0"/></joint>
</robot>
"""


def arm_on_base_urdf(folder: Path) -> Path:
    """The robot file ``on_base``, ur5_base's [arm] on BASE_URDF, written into ``folder``."""
    (folder / "base.urdf").write_text(BASE_URDF)
    arm = (ROBOTS / "ur5_base.toml").read_text().split("[arm]")[1]
    robot_file = folder / "on_base.toml"
    robot_file.write_text('name = "on_base"\n[urdf]\nfile = "base.urdf"\nbase = "platform"\n'
                          'left_wheel = "wheel_left_joint"\nright_wheel = "wheel_right_joint"\n'
                          'wheel_radius = 0.1\n[arm]' + arm)
    return robot_file


def test_an_arm_on_a_base_urdf_is_the_arm_on_the_same_platform_in_toml(tmp_path):
    """ur5_base's platform written as a base URDF, the UR5 mounted on it with [arm]: the same
    rigid tree (bodies, placements, axes, parameters, wheels, gripper) as ur5_base.toml."""
    from modelgen.robot_file import load_robot_file
    robot_file = arm_on_base_urdf(tmp_path)
    ours, theirs = load_robot_file(robot_file).tree, load_robot_file(ROBOTS / "ur5_base.toml").tree
    assert [(b.name, b.kind, b.parent, b.parameter_names) for b in ours.bodies] == \
        [(b.name, b.kind, b.parent, b.parameter_names) for b in theirs.bodies]
    for a, b in zip(ours.bodies, theirs.bodies):
        assert np.allclose(a.placement.rotation, b.placement.rotation, atol=1e-15)
        assert np.allclose(a.placement.translation, b.placement.translation, atol=1e-15)
        assert np.array_equal(a.axis, b.axis)
        assert all(abs(a.parameters[k] - b.parameters[k]) < 1e-14 for k in a.parameters)
    assert ours.parameter_names() == theirs.parameter_names()
    assert (ours.wheels.radius, ours.wheels.half_axle, ours.gripper) == (theirs.wheels.radius, theirs.wheels.half_axle,
                                                                        theirs.gripper)


@pytest.mark.parametrize("name", ["tiago", "ur5_base"])
def test_the_urdf_export_is_the_model(name):
    """`python -m modelgen urdf` of a URDF robot, read by Pinocchio with a planar root, gives
    the model's M¹, G¹ at the URDF's own inertials and the robot file's armature (the wheels made axisymmetric aside:
    TIAGo's differ from them by their 1e-8 products); for TIAGo also Pinocchio's M of the
    original file."""
    import pinocchio as pin
    from pinocchio_oracle import RollingRobot
    rob = load_robot(name)
    text = run_module("modelgen", "urdf", str(ROBOTS / f"{name}.toml")).stdout
    model = pin.buildModelFromXML(text, pin.JointModelPlanar())
    locked = [model.getJointId(j) for j in rob.manifest["tree"]["locked"]]
    if locked:
        model = pin.buildReducedModel(model, locked, pin.neutral(model))
    # a URDF holds no armature: Pinocchio's is set from the robot file, read here
    spec = tomllib.loads((ROBOTS / f"{name}.toml").read_text())
    given = spec["urdf"]["armature"] if name == "tiago" else dict.fromkeys(rob.coordinates[3:], spec["arm"]["armature"])
    for joint, value in given.items():
        model.armature[model.joints[model.getJointId(joint)].idx_v] = value
    wheels = (rob.manifest["tree"]["wheels"]["left"], rob.manifest["tree"]["wheels"]["right"])
    exported = RollingRobot(model, rob.coordinates[3:], wheels, rob.geometry["r"])
    rng = np.random.default_rng(164)
    p = rob.standard_defaults()
    tolerance = 1e-7 if name == "tiago" else 1e-12
    for _ in range(20):
        q = _urdf_state(rob, rng)
        qp = exported.configuration(q, np.zeros(2))
        K = exported.quasi_velocity_map()
        assert relative_error(rob.M1(q, p), K.T @ exported.inertia(qp) @ K) < tolerance
        g = pin.computeGeneralizedGravity(exported.model, exported.data, qp)
        assert relative_error(rob.G1(q, p), K.T @ g) < tolerance
    if name == "tiago":
        original = pin.buildModelFromUrdf(str(example_robot("robots/tiago_description/robots/tiago_no_hand.urdf")),
                                          pin.JointModelPlanar())
        copy = pin.buildModelFromXML(text, pin.JointModelPlanar())
        qp = pin.randomConfiguration(original, -np.ones(original.nq), np.ones(original.nq))
        assert relative_error(pin.crba(copy, copy.createData(), qp), pin.crba(original, original.createData(), qp)) < 1e-14
