"""A set-up scenario's plant as the plain inputs of the scene writer and the MuJoCo plant:
each robot's body tree (its own model's, so teams of different robots work), true standard
parameters, initial configuration (the set-up's closure), grasp and torque limits (the held
loop's: the scenario's, else the URDF's efforts); the object's true inertials and initial pose
— a level object for ``planar4``, a free one with its whole inertia for ``spatial6``, each
grasp where the model's grasp kernel puts it; the wheels' friction (the scenario's ``[plant]
wheel_friction``); the disturbances; the wrist sensors' map from grasp wrenches to the internal
force. The scene alone needs no ``mujoco`` package (``coopctl mjcf`` writes it without); the
plant imports it when it is made."""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from coopctl.dynamics.grasps import ObjectGrasps
from coopctl.dynamics.task import quaternion_rotation
from coopctl.model.body_tree import body_tree
from coopctl.sim.held_loop import efforts
from coopctl.sim.mujoco.mjcf import (FreeObject, PlanarGrasp, RigidGrasp, Scene, SceneObject, SceneOptions,
                                     SceneRobot, scene_mjcf)
from coopctl.sim.setup import Setup


def _object_and_grasps(setup: Setup) -> tuple[SceneObject | FreeObject, list[PlanarGrasp | RigidGrasp]]:
    """The object at t = 0 with its true inertials, and each robot's grasp on it."""
    sc = setup.scenario
    values = sc.plant.object_true.at(0.0)
    grasps = [np.asarray(c.grasp, dtype=float) for c in sc.controller.robots]
    if not sc.controller.task_space.spatial:
        return (SceneObject(mass=values[0], inertia=values[1], x0=sc.plant.x_o0),
                [PlanarGrasp(point=g[:3], yaw=float(g[3])) for g in grasps])
    x_o = np.asarray(sc.plant.x_o0, dtype=float)
    R = np.array(quaternion_rotation(ca.DM(x_o[3:7])))
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, x_o[:3]
    grasp_pose = setup.team.robots[0].symbolic["object6_grasp_pose"]
    relative = [np.linalg.solve(pose, np.array(grasp_pose(x_o, g))) for g in grasps]
    xx, xy, xz, yy, yz, zz = (float(v) for v in values[1:])
    obj = FreeObject(mass=float(values[0]), com=(0.0, 0.0, 0.0),
                     inertia=((xx, xy, xz), (xy, yy, yz), (xz, yz, zz)), position=x_o[:3], rotation=R)
    return obj, [RigidGrasp(point=T[:3, 3], rotation=T[:3, :3]) for T in relative]


def scenario_scene(setup: Setup, options: SceneOptions | None = None) -> Scene:
    """The MJCF scene of a set-up scenario's plant at t = 0: true inertials, the initial
    closure, the object's true values at t = 0, the torque limits, the scenario's wheel
    friction unless ``options`` sets one."""
    sc = setup.scenario
    options = options or SceneOptions()
    if options.friction is None:
        options = replace(options, friction=sc.plant.wheel_friction)
    obj, grasps = _object_and_grasps(setup)
    robots = [SceneRobot(tree=body_tree(rob), parameters=robot.true_parameters, q0=q0, grasp=grasp, effort=effort)
              for rob, robot, q0, grasp, effort in zip(setup.team.robots, sc.plant.robots, setup.q0, grasps,
                                                       efforts(sc, setup.team.robots))]
    return scene_mjcf(robots, obj, options,
                      title=f"the robot files and the scenario {sc.name} ({sc.source.name})")


def scenario_disturbances(setup: Setup):
    """The robots' disturbances as the plant's :class:`~coopctl.sim.mujoco.plant.Disturbances`."""
    from coopctl.sim.mujoco.plant import Disturbances

    d = [r.disturbance for r in setup.scenario.plant.robots]
    return Disturbances(bias=[x.bias for x in d], amplitude=[x.amplitude for x in d],
                        frequency=np.array([x.frequency for x in d]), phase=np.array([x.phase for x in d]))


def sensor_map(setup: Setup) -> ca.Function:
    """x_o → −(WᵀW)⁻¹Wᵀ (n_λ × n_o m): the internal force wrist sensors give from the grasp
    wrenches F_e (world axes, stacked robot by robot), with the team's internal-force basis W
    (MODEL §2, §11; any number of robots and grasps, either task)."""
    task = setup.structure.task
    x_o = ca.SX.sym("x_o", task.pose_size)
    W = ObjectGrasps(task, setup.team.robots[0].symbolic, x_o, setup.structure.grasps).W
    return ca.Function("sensor_map", [x_o], [-ca.solve(ca.mtimes(W.T, W), W.T)], ["x_o"], ["S"])


def scenario_plant(setup: Setup, options: SceneOptions | None = None,
                   with_sensor_map: bool = True):
    """The set-up scenario's :class:`~coopctl.sim.mujoco.plant.MujocoPlant`, reset to its initial
    state, stepped at its dt."""
    from coopctl.sim.mujoco.plant import MujocoPlant

    sc = setup.scenario
    plant = MujocoPlant(scenario_scene(setup, options), sc.dt,
                        tuple(rob.quasi_velocities for rob in setup.team.robots),
                        scenario_disturbances(setup), sensor_map(setup) if with_sensor_map else None)
    plant.reset(setup.q0, sc.plant.x_o0, sc.plant.xdot_o0)
    return plant
