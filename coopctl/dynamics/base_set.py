"""The coupled base set (MODEL §4, §11): the full coupled parameter set of a team and its grasp
geometry reduced to its identifiable combinations from 𝒴 at random states that close the
chain.
"""
from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from coopctl.dynamics.chain import CoupledKinematics, redundancy
from coopctl.dynamics.closure import grasp_configuration, grasp_task_pose, task_configuration, wrap_angle
from coopctl.dynamics.regressor import coupled_regressor
from coopctl.dynamics.task import PLANAR4, TaskSpace
from coopctl.dynamics.team import Team
from coopctl.model_format.identifiability import BaseParameters, find_base_parameters


def random_object_pose(task: TaskSpace, rng: np.random.Generator, height: float) -> np.ndarray:
    """An object pose at ``height``: random position and yaw, and for ``spatial6`` a tilt of up
    to 0.3 rad about a random horizontal axis."""
    x, y = rng.uniform(-2, 2, 2)
    yaw = rng.uniform(-np.pi, np.pi)
    if not task.spatial:
        return np.array([x, y, height, yaw])
    tilt, axis = rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi)
    qz = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    qt = np.array([np.cos(tilt / 2), np.sin(tilt / 2) * np.cos(axis), np.sin(tilt / 2) * np.sin(axis), 0.0])
    w1, v1, w2, v2 = qt[0], qt[1:], qz[0], qz[1:]
    return np.array([x, y, height, w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2))])


def middle_posture(rob) -> np.ndarray:
    """The middle of each joint's range (0 where it has none)."""
    lower, upper = rob.joint_limits()
    bounded = np.isfinite(lower) & np.isfinite(upper)
    middle = np.zeros(len(lower))
    middle[bounded] = (lower[bounded] + upper[bounded]) / 2      # −∞ + ∞ would warn
    return middle


def facing_heading(rob, task: TaskSpace, target: np.ndarray, posture: np.ndarray) -> float:
    """The platform heading that turns the gripper, at ``posture``, to the yaw of its target
    (the yaw of the frames' x axes): where the inverse kinematics of an arm starts."""
    gripper = rob.gripper_pose(np.concatenate([[0.0, 0.0, 0.0], posture]))
    target_yaw = np.arctan2(target[1, 0], target[0, 0]) if task.spatial else target[3]
    return float(wrap_angle(target_yaw - np.arctan2(gripper[1, 0], gripper[0, 0])))


def random_coupled_state(team: Team, grasps: Sequence[np.ndarray], rng: np.random.Generator,
                         task: TaskSpace = PLANAR4) -> tuple[np.ndarray, list[np.ndarray]]:
    """A random object pose and robot configurations that close the chain: for the paper's
    arms random headings (|sin θ| ≥ 0.3 for its quasi-velocities) and pitches away from their
    J_e singularity; other arms at headings facing their grasps, from the middle of their joint
    ranges, at the height the first arm's gripper has there."""
    first = team.robots[0]
    paper = task is PLANAR4 and "fk" in first.functions
    while True:
        pitch = 1.5 * np.pi + rng.uniform(-1.0, 1.0)
        if paper:
            height = first.fk(np.array([0, 0, 0, 0, pitch]))[2] - grasps[0][2]
        else:
            height = first.gripper_pose(np.concatenate([[0.0, 0.0, 0.0], middle_posture(first)]))[2, 3] - grasps[0][2]
        x_o = random_object_pose(task, rng, height)
        qs = []
        for rob, g in zip(team.robots, grasps):
            target = grasp_task_pose(rob, task, x_o, g)
            if paper:
                heading = rng.uniform(-np.pi, np.pi)
                if rob.quasi_velocities == "paper":
                    heading = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, np.pi - 0.3)
                q = grasp_configuration(rob, target, heading, pitch)
                if q is None or abs(np.sin(q[4])) < 0.2:
                    break
            else:
                posture = middle_posture(rob)
                heading = facing_heading(rob, task, target, posture) + rng.uniform(-0.2, 0.2)
                q, residual = task_configuration(rob, task, target, heading, posture, free_heading=True)
                if residual > 1e-10:
                    break
            qs.append(q)
        if len(qs) == len(grasps):
            return x_o, qs


def coupled_base_parameters(team: Team, grasps: Sequence[np.ndarray], task: TaskSpace = PLANAR4,
                            samples: int = 40, seed: int = 20260102) -> BaseParameters:
    """The coupled base set of MODEL §4 for this team, task space and grasp geometry: the full
    coupled parameter set reduced by the rank-revealing method of
    :mod:`coopctl.model_format.identifiability`, applied to 𝒴 (with the null-space rows of
    redundant robots, MODEL §11) at random states that close the chain and random reference
    and secondary motions."""
    n = task.size
    x_o = ca.SX.sym("x_o", task.pose_size)
    xdot_o, xdot_or, xddot_or = (ca.SX.sym(name, n) for name in ("xd", "xdr", "xddr"))
    qs = tuple(ca.SX.sym(f"q{i}", rob.dims.coordinates) for i, rob in enumerate(team.robots))
    nus = tuple(ca.SX.sym(f"nu{i}", rob.dims.quasi_velocities) if redundancy(rob, task) > 0 else None
                for i, rob in enumerate(team.robots))
    secondary = tuple((ca.SX.sym(f"z{i}", nu.shape[0]), ca.SX.sym(f"zd{i}", nu.shape[0])) if nu is not None else None
                      for i, nu in enumerate(nus))
    kin = CoupledKinematics(team, task, tuple(grasps), x_o, xdot_o, qs, nus)
    extra = [v for nu, sec in zip(nus, secondary) if nu is not None for v in (nu, *sec)]
    Y = ca.Function("coupled_regressor", [x_o, xdot_o, ca.vertcat(*qs), xdot_or, xddot_or, ca.vertcat(*extra)],
                    [coupled_regressor(kin, xdot_or, xddot_or, secondary)])
    n_extra = sum(v.shape[0] for v in extra)

    def sample(rng: np.random.Generator) -> np.ndarray:
        pose, q = random_coupled_state(team, grasps, rng, task)
        return np.array(Y(pose, rng.normal(size=n), np.concatenate(q), rng.normal(size=n),
                          rng.normal(size=n), rng.normal(size=n_extra)))

    return find_base_parameters(sample, team.parameter_names(task.object_parameters), samples, seed, prefix="")
