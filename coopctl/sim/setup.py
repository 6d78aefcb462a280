"""The explicit set-up step: a scenario (plain data) → the compiled closed loop, the robots'
initial configurations, the parameter vector and the initial state.

Setting up loads each robot's generated model (building its library on first use), solves
the grasp inverse kinematics of every robot (MODEL §3), finds the coupled base set of the
team and its grasps (MODEL §4) and compiles the closed loop of that structure (cached).
A refusal here — a pose that cannot close the chain, a Γ list that does not match the
coupled base set — names the scenario file and the key, like a refusal on load.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from coopctl.control.structure import controller_structure, load_team
from coopctl.control.description import ControlledRobot
from coopctl.dynamics.closure import (closure_residual, grasp_configuration, grasp_task_pose, task_configuration,
                                      wrap_angle)
from coopctl.dynamics.base_set import middle_posture
from coopctl.dynamics.chain import redundancy
from coopctl.dynamics.task import PLANAR4, TaskSpace
from coopctl.dynamics.team import Team
from coopctl.model.robot import RobotModel
from coopctl.model_format.errors import InputError
from coopctl.sim.closed_loop import ClosedLoopStructure, closed_loop_structure
from coopctl.sim.description import PlantRobot, Scenario
from coopctl.sim.held_loop import HeldPlant, check_held_law, efforts, held_plant

CLOSURE_TOLERANCE = 1e-9
"""How far (m or rad) a given initial configuration may leave its grasp point."""
ARM_HORIZONTAL = 1.5 * np.pi
"""θ2 = 3π/2: link 2 horizontal, J_e best conditioned; the inverse kinematics starts there."""


@dataclass(frozen=True)
class Setup:
    """A scenario made ready to run: its team of compiled models, the robots' initial
    configurations, the compiled closed-loop structure, its parameter vector P and s(0); with
    torque limits, the torque-driven plant of the held loop (:mod:`coopctl.sim.held_loop`)."""

    scenario: Scenario
    team: Team
    q0: tuple[np.ndarray, ...]
    structure: ClosedLoopStructure
    parameters: np.ndarray
    initial_state: np.ndarray
    held: HeldPlant | None = None

    @property
    def theta_hat0(self) -> np.ndarray:
        """ϑ̂(0) on the coupled base set."""
        return self.structure.controller.theta_hat0(self.scenario.controller)

    def for_plant(self, scenario: Scenario) -> Setup:
        """The same set-up for a scenario that differs only in values (true parameters,
        object, gains, disturbances: a sweep's perturbed plant), without redoing the
        inverse kinematics or the structure."""
        return Setup(scenario=scenario, team=self.team, q0=self.q0, structure=self.structure,
                     parameters=self.structure.parameters(scenario.controller, scenario.plant),
                     initial_state=self.structure.initial_state(scenario.controller, scenario.plant, self.q0),
                     held=self.held)


TASK_DIRECTIONS = ("x", "y", "z", "roll (about x)", "pitch (about y)", "yaw (about z)")
"""The gripper's world directions, in the order of the rows of its 6-D Jacobian."""


def _missing_directions(rob: RobotModel, task: TaskSpace, q: np.ndarray) -> list[str]:
    """The task's directions in which the robot's gripper cannot move at q (its Jacobian's
    left null space, named by their leading world axis)."""
    J = rob.gripper_jacobian(q)[list(task.rows), :]
    U, sigma, _ = np.linalg.svd(J)
    rank = int(np.sum(sigma > 1e-9 * max(1.0, sigma.max())))
    names = [TASK_DIRECTIONS[r] for r in task.rows]
    return [names[int(np.argmax(np.abs(U[:, k])))] for k in range(rank, len(names))]


def _initial_configuration(scenario: Scenario, robot: PlantRobot, controlled: ControlledRobot,
                           rob: RobotModel) -> np.ndarray:
    x_o0, task, grasp = scenario.plant.x_o0, scenario.controller.task_space, controlled.grasp
    if robot.q0 is not None:
        residual = closure_residual([rob], [robot.q0], x_o0, [grasp], task)
        if residual > CLOSURE_TOLERANCE:
            raise InputError(scenario.source, f"{robot.key}.q0",
                             f"initial pose does not close the chain: the gripper is "
                             f"{residual:.3g} (m or rad) from its grasp point")
        return robot.q0
    target = grasp_task_pose(rob, task, x_o0, grasp)
    if not (task is PLANAR4 and "fk" in rob.functions):
        posture = controlled.posture if controlled.posture is not None else middle_posture(rob)
        start = np.concatenate([[0.0, 0.0, robot.heading], posture])
        missing = _missing_directions(rob, task, start)
        if missing:
            raise InputError(scenario.source, f"{robot.key}.robot_file",
                             f"{rob.name} cannot realise the object's {task.name} task: its gripper "
                             f"({rob.dims.quasi_velocities} quasi-velocities) has no motion in "
                             f"{', '.join(missing)}")
        q0, residual = task_configuration(rob, task, target, robot.heading, posture)
        if residual > CLOSURE_TOLERANCE:
            grasp_point = target[:3, 3] if task.spatial else target[:3]
            raise InputError(scenario.source, f"{robot.key}.heading",
                             f"initial pose does not close the chain: with heading {robot.heading:g} the "
                             f"gripper gets no nearer than {residual:.3g} (m or rad) to its grasp at "
                             f"{np.round(grasp_point, 4).tolist()} m; the arm reaches about "
                             f"{rob.arm_reach():.3g} m from its first joint")
        return q0
    pitch = robot.pitch if robot.pitch is not None else ARM_HORIZONTAL
    q0 = grasp_configuration(rob, target, robot.heading, pitch)
    if q0 is None or (robot.pitch is not None and abs(wrap_angle(q0[4] - robot.pitch)) > 1e-6):
        raise InputError(scenario.source, f"{robot.key}.{'pitch' if robot.pitch is not None else 'heading'}",
                         f"initial pose does not close the chain: with heading {robot.heading:g} "
                         f"and arm pitch {'' if robot.pitch is not None else 'near '}{pitch:g} the "
                         f"gripper cannot reach the grasp point {np.round(target, 6).tolist()}")
    return q0


def _refuse_joints_at_limits(scenario: Scenario, robot: PlantRobot, rob: RobotModel, q0: np.ndarray) -> None:
    """A redundant robot starting with a joint at (or beyond) its limit is refused: its null
    space's joint-limit barrier (:mod:`coopctl.control.null_space`) is infinite there, so the
    run could not take one step."""
    if redundancy(rob, scenario.controller.task_space) <= 0:
        return
    lower, upper = rob.joint_limits()
    for j, (value, lo, hi) in enumerate(zip(q0[3:], lower, upper)):
        if np.isfinite(lo) and np.isfinite(hi) and not lo < value < hi:
            raise InputError(scenario.source, f"{robot.key}.{'q0' if robot.q0 is not None else 'heading'}",
                             f"the initial pose puts {rob.name}'s joint {rob.coordinates[3 + j]} at {value:g}, "
                             f"on its limit [{lo:g}, {hi:g}], where the null space's joint-limit barrier is "
                             f"infinite: change the heading, the posture or the object's initial pose")


def initial_configurations(scenario: Scenario, team: Team) -> tuple[np.ndarray, ...]:
    """Each robot's q(0): given, or solved from its heading (and a paper arm's pitch, another
    arm's posture) so that its gripper is at its grasp on the object's initial pose (MODEL §3)."""
    q0 = tuple(_initial_configuration(scenario, robot, c, rob)
               for robot, c, rob in zip(scenario.plant.robots, scenario.controller.robots, team.robots))
    for robot, rob, q in zip(scenario.plant.robots, team.robots, q0):
        _refuse_joints_at_limits(scenario, robot, rob, q)
    return q0


def with_initial_postures(scenario: Scenario, q0: Sequence[np.ndarray]) -> Scenario:
    """The scenario with each robot's preferred posture, where it gives none, its initial
    joints: what a redundant robot's null space keeps (MODEL §11)."""
    robots = tuple(c if c.posture is not None else replace(c, posture=np.array(q[3:]))
                   for c, q in zip(scenario.controller.robots, q0))
    return scenario.with_changes(controller=scenario.controller.with_changes(robots=robots))


def setup(scenario: Scenario, compile: bool = True) -> Setup:
    """Load, solve and compile what ``scenario`` needs (see the module docstring); with
    ``compile=False`` every check is made but the closed loop is compiled on first use (what
    ``coopctl check`` asks)."""
    # the closure's refusals (a grasp out of reach, a task the arms cannot realise) come
    # before the structure, whose coupled base set needs arms that realise the task
    team = load_team(scenario.controller)
    q0 = initial_configurations(scenario, team)
    controller = controller_structure(scenario.controller, team)
    scenario = with_initial_postures(scenario, q0)
    structure = closed_loop_structure(controller)
    parameters = structure.parameters(scenario.controller, scenario.plant)   # refuses a Γ of the wrong size
    held = None
    if any(np.isfinite(e).any() for e in efforts(scenario, team.robots)):
        check_held_law(scenario)
        held = held_plant(structure)
    if compile:                                            # compile (or load) before any run
        held.compiled if held is not None else structure.compiled
    return Setup(scenario=scenario, team=team, q0=q0, structure=structure, parameters=parameters,
                 initial_state=structure.initial_state(scenario.controller, scenario.plant, q0), held=held)
