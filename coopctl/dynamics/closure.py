"""The closed kinematic chain: each gripper at its grasp on the object (MODEL §3, §11).

Inverse kinematics of one robot for a grasp (given its heading, which the closure leaves
free: the platform can sit anywhere around the grasp), and the closure residual of a set of
robot configurations, in a task space: the paper's 4-D pose [x, y, z, β], or the gripper
frame's full pose.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopctl.dynamics.task import PLANAR4, TaskSpace
from coopctl.model.robot import RobotModel


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Into (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle), 2 * np.pi)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The axis times the angle of a rotation matrix (its logarithm), accurate near 0 and π."""
    cos = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    skew = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return skew
    if np.pi - angle < 1e-6:                       # R ≈ 2 a aᵀ − I: the axis from its diagonal
        axis = np.sqrt(np.maximum((np.diag(R) + 1) / 2, 0.0))
        k = int(np.argmax(axis))
        axis = (R[:, k] + np.eye(3)[:, k]) / (2 * axis[k])
        return angle * axis / np.linalg.norm(axis)
    return angle * skew / np.sin(angle)


def gripper_task_pose(rob: RobotModel, task: TaskSpace, q: np.ndarray) -> np.ndarray:
    """The gripper's pose in the task space: [x, y, z, β] (the paper robot's own 4-D pose, or
    the yaw of the gripper frame's x axis), or its 4×4 frame."""
    if task is PLANAR4 and "fk" in rob.functions:
        return rob.fk(q)
    T = rob.gripper_pose(q)
    if task.spatial:
        return T
    return np.array([*T[:3, 3], np.arctan2(T[1, 0], T[0, 0])])


def grasp_task_pose(rob: RobotModel, task: TaskSpace, x_o: np.ndarray, grasp: np.ndarray) -> np.ndarray:
    """The grasp's pose on the object at x_o, as :func:`gripper_task_pose` has the gripper's."""
    if task.spatial:
        return rob.object.object6_grasp_pose(x_o, grasp)
    return rob.object.grasp_pose(x_o, grasp)


def task_error(task: TaskSpace, pose: np.ndarray, target: np.ndarray) -> np.ndarray:
    """pose − target in the task space: position, then yaw wrapped or the rotation vector of
    R Rₜᵀ (metres and radians)."""
    if task.spatial:
        return np.concatenate([pose[:3, 3] - target[:3, 3], rotation_vector(pose[:3, :3] @ target[:3, :3].T)])
    error = pose - target
    error[3] = wrap_angle(error[3])
    return error


def _position(task: TaskSpace, pose: np.ndarray) -> np.ndarray:
    return pose[:3, 3] if task.spatial else pose[:3]


def closure_residual(robots: Sequence[RobotModel], qs: Sequence[np.ndarray], x_o: np.ndarray,
                     grasps: Sequence[np.ndarray], task: TaskSpace = PLANAR4) -> float:
    """max over robots of |gripper pose i − grasp pose i| (metres and radians)."""
    return max(float(np.abs(task_error(task, gripper_task_pose(rob, task, q),
                                       grasp_task_pose(rob, task, x_o, g))).max())
               for rob, q, g in zip(robots, qs, grasps))


def grasp_configuration(rob: RobotModel, target: np.ndarray, heading: float,
                        pitch: float = 1.5 * np.pi, tolerance: float = 1e-13,
                        iterations: int = 50) -> np.ndarray | None:
    """The paper robot: q = [x, y, θ, θ1, θ2] with the given heading θ putting the gripper at
    ``target`` ([x, y, z, β]); Newton's method from the arm pitch ``pitch``. None when it does
    not converge (the grasp height is out of the arm's reach)."""
    q = np.array([0.0, 0.0, heading, target[3] - heading, pitch])
    q[:2] = target[:2] - rob.fk(q)[:2]
    free = [0, 1, 3, 4]
    for _ in range(iterations):
        error = task_error(PLANAR4, rob.fk(q), target)
        if np.abs(error).max() < tolerance:
            return q
        J = rob.fk_jacobian(q)[:, free]
        try:
            step = np.linalg.solve(J, error)
        except np.linalg.LinAlgError:
            return None
        q[free] -= step
    return None


def _task_columns(rob: RobotModel, task: TaskSpace, q: np.ndarray, moved: list[int]) -> np.ndarray:
    """∂(gripper task pose)/∂q over the coordinates ``moved``: x, y (the gripper moves with the
    platform), the heading (ζ̇'s ω turns the platform about the axle midpoint: ∂/∂θ at fixed
    x, y), the joints (their own rates)."""
    J_zeta = rob.gripper_jacobian(q)[list(task.rows), :]
    columns = np.zeros((task.size, len(q)))
    columns[0, 0] = columns[1, 1] = 1.0
    columns[:, 2:] = J_zeta[:, 1:]
    return columns[:, moved]


JOINT_MARGIN = 0.05
"""The share of a joint's range that the grasp's inverse kinematics keeps from each limit."""


def task_configuration(rob: RobotModel, task: TaskSpace, target: np.ndarray, heading: float,
                       posture: np.ndarray, tolerance: float = 1e-12, iterations: int = 400,
                       free_heading: bool = False) -> tuple[np.ndarray, float]:
    """(q, residual): a configuration with the platform at ``heading`` (from there, with
    ``free_heading``) and the joints from ``posture`` that puts the gripper at ``target``, and
    the largest remaining task error (the chain closes when it is below ``tolerance``).

    Levenberg–Marquardt on the platform's position (and heading) and the joints, each step
    kept only if it lowers the error; a joint that a step would push through its limit is held
    at the limit and left out of that step (an active set), so that the others finish the
    task. Then steps in the task's null space toward the posture, each followed by Newton
    steps back onto the task. The joints stay :data:`JOINT_MARGIN` of their range inside their
    limits, where the null-space law's barrier (MODEL §11) pulls no harder than the posture."""
    lower, upper = rob.joint_limits()
    span = np.where(np.isfinite(upper - lower), upper - lower, 0.0)
    lower, upper = lower + JOINT_MARGIN * span, upper - JOINT_MARGIN * span
    q = np.concatenate([[0.0, 0.0, heading], np.clip(posture, lower, upper)])
    q[:2] = _position(task, target)[:2] - _position(task, gripper_task_pose(rob, task, q))[:2]
    coordinates = [0, 1, 2, *range(3, len(q))] if free_heading else [0, 1, *range(3, len(q))]

    def error_at(x: np.ndarray) -> np.ndarray:
        return task_error(task, gripper_task_pose(rob, task, x), target)

    def solve(q: np.ndarray, error: np.ndarray, budget: int) -> tuple[np.ndarray, np.ndarray]:
        cost, mu = float(error @ error), 1e-3
        for _ in range(budget):
            if np.abs(error).max() < tolerance:
                break
            J_all = _task_columns(rob, task, q, coordinates)
            for _ in range(12):
                free = list(range(len(coordinates)))
                step = np.zeros(len(coordinates))
                for _ in range(len(coordinates)):
                    J = J_all[:, free]
                    normal = J.T @ J
                    step[:] = 0.0
                    step[free] = -np.linalg.solve(normal + mu * np.diag(np.diag(normal)) + 1e-12 * np.eye(len(free)),
                                                  J.T @ error)
                    trial = q.copy()
                    trial[coordinates] += step
                    blocked = [k for k in free if coordinates[k] >= 3 and
                               not lower[coordinates[k] - 3] <= trial[coordinates[k]] <= upper[coordinates[k] - 3]]
                    if not blocked:
                        break
                    free = [k for k in free if k not in blocked]
                trial[3:] = np.clip(trial[3:], lower, upper)
                trial_error = error_at(trial)
                trial_cost = float(trial_error @ trial_error)
                if trial_cost < cost:
                    q, error, cost, mu = trial, trial_error, trial_cost, max(mu / 3, 1e-12)
                    break
                mu *= 10
            else:
                break                              # no step lowers the error: a local minimum
        return q, error

    q, error = solve(q, error_at(q), iterations)
    for _ in range(20 if np.abs(error).max() < tolerance else 0):
        J = _task_columns(rob, task, q, coordinates)
        pull = np.zeros(len(q))
        pull[3:] = posture - q[3:]
        pull = pull[coordinates]
        toward = 0.5 * (pull - np.linalg.pinv(J) @ (J @ pull))
        if np.abs(toward).max() < 1e-9:
            break
        trial = q.copy()
        trial[coordinates] += toward
        trial[3:] = np.clip(trial[3:], lower, upper)
        trial, trial_error = solve(trial, error_at(trial), 20)
        if np.abs(trial_error).max() >= tolerance:
            break
        q, error = trial, trial_error
    return q, float(np.abs(error).max())
