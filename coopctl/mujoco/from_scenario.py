"""A scenario's plant as the plain inputs of the scene writer and the MuJoCo plant: each
robot's geometry, true inertials (from its standard parameters), q0 and grasp; the object's
true mass, yaw inertia and initial pose; the disturbances."""
from __future__ import annotations

import numpy as np

from coopctl.inertial import inertial_from_standard
from coopctl.mujoco.mjcf import ObjectSpec, RobotSpec, Scene, SceneOptions, scene_mjcf
from coopctl.mujoco.plant import Disturbances, MujocoPlant


def robot_inertials(rob, standard_parameters: np.ndarray) -> dict:
    """Per body (platform, wheel, link1, link2) the inertial of the standard parameters."""
    values = dict(zip(rob.physical_names, np.asarray(standard_parameters, dtype=float)))
    return {body: inertial_from_standard({p: values[f"{body}.{p}"] for p in params})
            for body, params in rob.body_parameter_names.items()}


def scenario_scene(scenario, options: SceneOptions | None = None) -> Scene:
    """The MJCF scene of a scenario's plant at t = 0 (true inertials, initial closure)."""
    rob = scenario.robot
    robots = [RobotSpec(geometry=rob.geometry, inertials=robot_inertials(rob, r.true_parameters),
                        q0=r.q0, grasp=r.grasp) for r in scenario.robots]
    m_o, I_o = scenario.object_true.at(0.0)
    return scene_mjcf(robots, ObjectSpec(mass=m_o, inertia=I_o, x0=scenario.x_o0), options)


def scenario_disturbances(scenario) -> Disturbances:
    d = [r.disturbance for r in scenario.robots]
    return Disturbances(bias=np.array([x.bias for x in d]), amplitude=np.array([x.amplitude for x in d]),
                        frequency=np.array([x.frequency for x in d]), phase=np.array([x.phase for x in d]))


def scenario_plant(scenario, options: SceneOptions | None = None,
                   internal_force_map: np.ndarray | None = None) -> MujocoPlant:
    """The scenario's plant in MuJoCo, reset to its initial state, stepped at its dt."""
    plant = MujocoPlant(scenario_scene(scenario, options), scenario.dt,
                        scenario.robot.quasi_velocities, scenario_disturbances(scenario),
                        internal_force_map)
    plant.reset(np.array([r.q0 for r in scenario.robots]), scenario.x_o0, scenario.xdot_o0)
    return plant
